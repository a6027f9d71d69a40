"""Adaptive robust sliding mode on top of feedback linearisation (ARSMC-FBL, Sections 4-5).

With ``sigma = z4 + 3 lam z3 + 3 lam^2 z2 + lam^3 z1`` and ``Lam = 3 lam z4 + 3 lam^2 z3 + lam^3 z2``,
three readings of the paper's equations are selectable by name (``ERRATA.md``):

``"errata"`` (default; the reading that is stable for the paper's points B and C)
    ``u = (v - alpha)/beta - (Lam + K sat(sigma/phi))/beta``  (Eq. 50 with alpha cancelled once),
    ``K' = gamma1 sigma sat(sigma/phi)``, ``phi' = gamma2 K dsat (sigma/phi)^2`` (Eqs. 60-61, b cancelled).
    The sign of phi' is the printed one, *not* the one the paper's own derivation (gradient descent
    on sigma sigma', Eqs. 55-59) gives for this control law: phi only grows, so the effective gain
    K/phi falls over a run. A documented deviation (``docs/dfjm.md``): it is the stable one.
``"gradient"``
    The same control law and K', with the sign Eqs. 55-59 give for it:
    ``phi' = -gamma2 K dsat (sigma/phi)^2``; the boundary layer narrows while ``|sigma| < phi``
    and phi is held at its floor ``phi_min`` once it reaches it.
``"eq49+65"`` (literal)
    ``u = u_FBL + u_eq + K sat(sigma/phi)`` with ``u_eq = -(alpha + Lam)/beta`` and K in volts,
    ``K' = -gamma1 sigma beta sat``, ``phi' = gamma2 K beta dsat (sigma/phi)^2`` (Eqs. 60-61 as printed).
``"eq50-double-alpha"`` (literal)
    ``u = u_FBL - (alpha + Lam + K sat)/beta`` (Eq. 65 + Eq. 50: alpha counted twice), Eqs. 60-61 as printed.

K and phi are the block's states (``K(0) = K0``, ``phi(0) = phi0``); phi is kept at or above
``phi_min`` so the boundary layer never closes or turns negative.
"""

from __future__ import annotations

from typing import Sequence

from ..blocks.base import Block
from .fbl import STATE_ROLES, ModelKnowledge
from .lie import linearise, ops_for
from .model import PlantModel

__all__ = ["ARSMCController", "READINGS", "DESIGN_VARIABLES", "ONLINE_COEFFICIENTS"]

READINGS = ("errata", "gradient", "eq49+65", "eq50-double-alpha")
# the paper's design vector, in its order (Section 7)
DESIGN_VARIABLES = ("k1", "k2", "k3", "k4", "gamma1", "gamma2", "lam", "K0", "phi0")
# what an online controller reads each step (K0 and phi0 only start the states)
ONLINE_COEFFICIENTS = ("k1", "k2", "k3", "k4", "lam", "gamma1", "gamma2")


class ARSMCController(ModelKnowledge, Block):
    """ARSMC-FBL controller of the DFJM.

    Parameters
    ----------
    k1, k2, k3, k4:
        FBL gains (Eq. 37).
    lam:
        Slope of the sliding surface (Eq. 39).
    K0, phi0:
        Initial switching gain and boundary-layer width.
    gamma1, gamma2:
        Adaptation rates of K and phi (Eqs. 60-61).
    reading:
        One of :data:`READINGS` (default ``"errata"``).
    phi_min:
        Floor of the boundary-layer width (positive).
    expose_states:
        Also output ``K`` and ``phi`` as signals, so they are recorded (Figs. 16-17).
    online:
        Read ``k1..k4, lam, gamma1, gamma2`` as input signals each step (from an estimator block)
        instead of the constructor's values; K and phi carry on undisturbed when they change (K0
        and phi0 set only the initial state).
    model, measured:
        What the controller believes about the plant, and which constants it reads from the plant
        instead (as :class:`~pyco.dfjm.fbl.FBLController`; default: Table 1, nothing measured).

    Inputs: state roles, measured parameters, then the online coefficients (if ``online``).
    Outputs: ``u`` (V), ``v_cmd = beta * u``, ``sigma``. States: ``K``, ``phi``.
    """

    states = ("K", "phi")

    def __init__(self, k1, k2, k3, k4, lam, K0, phi0, gamma1, gamma2, reading: str = "errata",
                 phi_min: float = 1e-9, output: str = "u", online: bool = False, expose_states: bool = False,
                 model: PlantModel | None = None, measured: Sequence[str] = ()):
        if reading not in READINGS:
            raise ValueError(f"unknown ARSMC reading {reading!r}; choose one of {', '.join(READINGS)}")
        if not phi0 > 0:
            raise ValueError(f"phi0 must be positive, got {phi0}")
        if not phi_min > 0:
            raise ValueError(f"phi_min must be positive (it keeps the boundary layer open), got {phi_min}")
        self.k = (float(k1), float(k2), float(k3), float(k4))
        self.lam, self.K0, self.phi0 = float(lam), float(K0), float(phi0)
        self.gamma1, self.gamma2 = float(gamma1), float(gamma2)
        self.reading = reading
        self.phi_min = float(phi_min)
        self.online = bool(online)
        self._init_model(model, measured)
        # a slice, not an int: stacking turns numbers into arrays
        self._online_at = slice(len(STATE_ROLES) + len(self.measured), None)
        self.inputs = STATE_ROLES + self.measured + (ONLINE_COEFFICIENTS if self.online else ())
        self.expose_states = bool(expose_states)
        self.outputs = (output, "v_cmd", "sigma") + (("K", "phi") if self.expose_states else ())
        self.recorded = self.outputs[1:]  # the command in y'''' units and the diagnostics: read by no plant input
        self._last = None
        # the sliding surface's coefficients, once (arrays when stacked into a batch)
        self._c1, self._c2, self._c3 = 3 * self.lam, 3 * self.lam ** 2, self.lam ** 3

    @classmethod
    def from_vector(cls, x, **kw) -> "ARSMCController":
        """From the paper's design vector ``[k1, k2, k3, k4, gamma1, gamma2, lam, K0, phi0]``."""
        d = dict(zip(DESIGN_VARIABLES, map(float, x)))
        return cls(d["k1"], d["k2"], d["k3"], d["k4"], d["lam"], d["K0"], d["phi0"], d["gamma1"], d["gamma2"], **kw)

    def initial_state(self):
        return [self.K0, self.phi0]

    def _outputs(self, t, x, u):
        ops = ops_for(u[0])
        lin = linearise(*u[:4], *self._believed(u), ops=ops)
        K, phi = x
        if self.online:
            k1, k2, k3, k4, lam, g1, g2 = u[self._online_at]
            c1, c2, c3 = 3 * lam, 3 * lam ** 2, lam ** 3
            self._gammas = (g1, g2)
        else:
            c1, c2, c3 = self._c1, self._c2, self._c3
            k1, k2, k3, k4 = self.k
        big_lam = c1 * lin.z4 + c2 * lin.z3 + c3 * lin.z2
        sigma = lin.z4 + c1 * lin.z3 + c2 * lin.z2 + c3 * lin.z1
        ratio = sigma / phi
        sat = ops.clip(ratio, -1.0, 1.0)
        v = -(k1 * lin.z1 + k2 * lin.z2 + k3 * lin.z3 + k4 * lin.z4)
        beta = lin.beta
        u_fbl = (v - lin.alpha) / beta
        if self.reading in ("errata", "gradient"):
            volts = u_fbl - (big_lam + K * sat) / beta
        elif self.reading == "eq49+65":
            volts = u_fbl - (lin.alpha + big_lam) / beta + K * sat
        else:  # eq50-double-alpha
            volts = u_fbl - (lin.alpha + big_lam + K * sat) / beta
        self._last = (sigma, sat, ratio, beta)
        if self.expose_states:
            return (volts, beta * volts, sigma, K, phi)
        return (volts, beta * volts, sigma)

    def _derivatives(self, t, x, u):
        sigma, sat, ratio, beta = self._last
        K = x[0]
        dsat = (ratio > -1.0) * (ratio < 1.0) if not isinstance(ratio, float) else (1.0 if -1.0 < ratio < 1.0 else 0.0)
        g1, g2 = self._gammas if self.online else (self.gamma1, self.gamma2)
        if self.reading == "errata":
            return (g1 * sigma * sat, g2 * K * dsat * ratio * ratio)
        if self.reading == "gradient":
            return (g1 * sigma * sat, -g2 * K * dsat * ratio * ratio)
        return (-g1 * sigma * beta * sat, g2 * K * beta * dsat * ratio * ratio)

    def _constrain(self, x):
        if isinstance(x[1], float):
            if x[1] < self.phi_min:
                x[1] = self.phi_min
        else:
            import numpy as np

            x[1] = np.maximum(x[1], self.phi_min)
        return x
