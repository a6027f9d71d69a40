"""The DFJM closed loop in continuous time: no sampling, the reference the sampled runs converge to.

Plant (Eq. 9 with the true parameters), the controller's law and its adaptive states (K, phi)
integrated together by one stiff-capable scipy solver, so the sampling step can be judged against
a loop that has none. The controller is the same block the co-simulation runs (its ``_outputs`` and
``_derivatives`` evaluated at the solver's states); the plant is Eq. 9 written here in Python.
A test compares this with the sampled FMU loop and with the loop typed in again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.integrate import solve_ivp

from ..blocks.base import Block
from .model import NOMINAL, PlantModel

__all__ = ["ContinuousRun", "plant_rhs", "continuous_run"]

X0 = (-math.pi / 180, 0.0, 0.0, 0.0)


def plant_rhs(x, u: float, p: PlantModel, d: float = 0.0) -> list[float]:
    """Eq. 9: x = (theta, alpha, theta_dot, alpha_dot), u the armature voltage, d on the link."""
    x1, x2, x3, x4 = x
    return [x3, x4, p.K_s / p.J_eq * x2 - p.N2 * x3 + p.N3 * u,
            p.N1 * x2 + p.N2 * x3 + p.m * p.g * p.h / p.J_l * math.sin(x1 + x2) - p.N3 * u + d]


@dataclass(frozen=True)
class ContinuousRun:
    """A continuous-time run on a uniform grid: ``data`` (time, states, u, v_cmd) and solver info."""

    data: pd.DataFrame
    success: bool
    message: str


def continuous_run(controller: Block | None, plant: PlantModel = NOMINAL, stop_time: float = 15.0,
                   grid: float = 1e-3, method: str = "LSODA", rtol: float = 1e-9, atol: float = 1e-12,
                   max_step: float = 1e-3, x0=X0, phi_floor: float | None = None) -> ContinuousRun:
    """Integrate plant + ``controller`` (a DFJM controller block that measures nothing; None: u = 0).

    ``phi_floor``: for a controller with a ``phi`` state, keep it at the floor (its ``phi_min``
    by default) by freezing its decrease there, as the sampled loop's clamp does.
    """
    if controller is not None and getattr(controller, "measured", ()):
        raise ValueError("continuous_run takes a controller that measures nothing (its model is fixed)")
    states = tuple(controller.states) if controller is not None else ()
    floor = phi_floor if phi_floor is not None else getattr(controller, "phi_min", None)
    i_phi = states.index("phi") if "phi" in states else None

    def law(t, y):
        x, z = [float(v) for v in y[:4]], [float(v) for v in y[4:]]
        if i_phi is not None:
            z[i_phi] = max(z[i_phi], floor)
        if controller is None:
            return 0.0, 0.0, []
        out = controller._outputs(t, z, x)
        dz = list(controller._derivatives(t, z, x)) if states else []
        if i_phi is not None and z[i_phi] <= floor and dz[i_phi] < 0:
            dz[i_phi] = 0.0
        return out[0], out[1], dz

    def rhs(t, y):
        u, _, dz = law(t, y)
        return [*plant_rhs(y[:4], u, plant), *dz]

    z0 = list(controller.initial_state()) if controller is not None else []
    t = np.linspace(0.0, stop_time, int(round(stop_time / grid)) + 1)
    sol = solve_ivp(rhs, (0.0, stop_time), [*x0, *z0], method=method, rtol=rtol, atol=atol, t_eval=t,
                    max_step=max_step)
    rows = [law(tk, sol.y[:, k]) for k, tk in enumerate(sol.t)]
    data = pd.DataFrame({"time": sol.t, "theta": sol.y[0], "alpha": sol.y[1], "theta_dot": sol.y[2],
                         "alpha_dot": sol.y[3], "u": [r[0] for r in rows], "v_cmd": [r[1] for r in rows]})
    for j, name in enumerate(states):
        data[name] = sol.y[4 + j]
    return ContinuousRun(data, bool(sol.success), str(sol.message))
