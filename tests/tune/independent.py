"""Closed loops on the pendulum without pyco: what the tuning tests hold `pyco tune` against.

None of pyco's master, blocks or metrics is involved: fmpy's own FMU2Slave (or scipy on the ODE of
modelica/Pendulum.mo in tests/reference.py), a control law given as a plain function, the issue's PID formula
typed from its text, numpy's trapezoid for the objectives.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Callable

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
PENDULUM = ROOT / "fmus" / "Pendulum.fmu"

Law = Callable[[float, float, float], float]  # (r, phi, omega) -> tau, called once per step, in order


def pid_law(kp: float, ki: float, kd: float, h: float, lo: float, hi: float) -> Law:
    """Issue 10's PID: ``u = kp e + ki I + kd (e - e_prev)/h`` clipped, ``e_{-1} = e_0``, the integrator
    held while ``u`` is clipped and ``e`` pushes further into the limit."""
    state = {"integral": 0.0, "e_prev": None}

    def law(r, phi, omega):
        e = r - phi
        de = 0.0 if state["e_prev"] is None else (e - state["e_prev"]) / h
        raw = kp * e + ki * state["integral"] + kd * de
        u = min(max(raw, lo), hi)
        if not ((raw > hi and e > 0) or (raw < lo and e < 0)):
            state["integral"] += h * e
        state["e_prev"] = e
        return u

    return law


def objectives(e: np.ndarray, u: np.ndarray, h: float) -> dict:
    """iae, effort and ise by numpy's trapezoid on the grid ``k h``."""
    t = np.arange(len(e)) * h
    return {"iae": float(np.trapezoid(np.abs(e), t)), "effort": float(np.trapezoid(np.abs(u), t)),
            "ise": float(np.trapezoid(e ** 2, t))}


def fmpy_run(params: dict, law: Law, r_value: float, stop: float, h: float, fmu: Path = PENDULUM) -> dict:
    """The pendulum FMU through fmpy's FMU2Slave under ``law``; its objectives."""
    import fmpy
    from fmpy.fmi2 import FMU2Slave

    md = fmpy.read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzip = fmpy.extract(str(fmu))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="independent")
    slave.instantiate()
    try:
        slave.setupExperiment(startTime=0.0)
        slave.setReal([vr[k] for k in params], list(params.values()))
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        n = round(stop / h)
        e, u = np.zeros(n + 1), np.zeros(n + 1)
        for k in range(n + 1):
            phi, omega = slave.getReal([vr["phi"], vr["omega"]])
            e[k], u[k] = r_value - phi, law(r_value, phi, omega)
            if k < n:
                slave.setReal([vr["tau"]], [u[k]])
                slave.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
    finally:
        slave.terminate()
        slave.freeInstance()
        shutil.rmtree(unzip, ignore_errors=True)
    return objectives(e, u, h)


def scipy_run(params: dict, law: Law, r_value: float, stop: float, h: float) -> dict:
    """modelica/Pendulum.mo's ODE (tests/reference.py's ``pendulum_rhs``) solved by scipy, the law's
    output held over each step; its objectives."""
    from scipy.integrate import solve_ivp

    from reference import PENDULUM_PARAMS, pendulum_rhs

    p = {**PENDULUM_PARAMS, **{k: v for k, v in params.items() if k in PENDULUM_PARAMS}}
    x = np.array([params.get("phi0", 0.5), params.get("omega0", 0.0)])
    n = round(stop / h)
    e, u = np.zeros(n + 1), np.zeros(n + 1)
    for k in range(n + 1):
        e[k], u[k] = r_value - x[0], law(r_value, x[0], x[1])
        if k < n:
            rhs = lambda _t, z, tau=u[k]: pendulum_rhs(z, tau, p)  # noqa: E731
            x = solve_ivp(rhs, (k * h, (k + 1) * h), x, rtol=1e-12, atol=1e-13, method="DOP853").y[:, -1]
    return objectives(e, u, h)
