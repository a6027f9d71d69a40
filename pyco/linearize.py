"""A, B, C, D of a plant FMU at an operating point, from its Model Exchange interface.

For ``dx/dt = f(x, u)``, ``y = g(x, u)`` at an operating point ``(x0, u0)``::

    A = df/dx   B = df/du   C = dg/dx   D = dg/du

over the FMU's continuous states (in the order of ``ModelStructure/Derivatives``), its Real inputs
and its Real outputs. The columns come from ``fmi2GetDirectionalDerivative`` when the FMU
provides it, else from central differences ``(F(z + d) - F(z - d)) / 2d`` with ``d = 1e-6 *
max(1, |z|)`` (truncation error of order ``d^2``). Directional derivatives are checked against
the differences, and an FMU whose own derivatives contradict what it evaluates (beyond 1e-5,
scaled) gets the differences instead, with the disagreement named in ``method``. The operating point is where the FMU
initialises with the given parameters and inputs, optionally moved on by simulating to a later
time with the inputs held. It is an equilibrium when every ``|dx/dt|`` there is at most
``1e-8 * max(1, |x|)``.

Co-simulation gives no access to ``f``: an FMU without Model Exchange is refused. The FMI calls
(FMI 2.0 Model Exchange through fmpy's ``FMU2Model``) are kept here, isolated, until the FMI layer
(:mod:`pyco.fmi`) has its own Model Exchange API; they should move onto it then.
"""

from __future__ import annotations

import ctypes
import shutil
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np

__all__ = ["LinearModel", "LinearizeError", "linearize", "format_model", "EQUILIBRIUM_TOLERANCE"]

EQUILIBRIUM_TOLERANCE = 1e-8  # |dx/dt| <= this * max(1, |x|) for every state
_REL_STEP = 1e-6  # central-difference step, relative to max(1, |z|)


class LinearizeError(ValueError):
    """The FMU cannot be linearised (no Model Exchange interface, unknown names, ...)."""


@dataclass(frozen=True)
class LinearModel:
    """The continuous-time linearisation of an FMU at one operating point.

    Attributes
    ----------
    A, B, C, D:
        ``df/dx``, ``df/du``, ``dg/dx``, ``dg/du``.
    states, inputs, outputs:
        FMU variable names of the states (their ``der()`` are the rows of A and B), inputs and
        outputs, in the order of the rows and columns.
    x0, u0, y0, dx0:
        States, inputs, outputs and state derivatives at the operating point.
    time:
        Time of the operating point.
    method:
        How the matrices were computed: ``"directional derivatives ..."`` or ``"central
        differences ..."`` (with the reason when directional derivatives were rejected).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    x0: np.ndarray
    u0: np.ndarray
    y0: np.ndarray
    dx0: np.ndarray
    time: float
    method: str

    @property
    def poles(self) -> np.ndarray:
        """Eigenvalues of A, sorted by real part then imaginary part."""
        ev = np.linalg.eigvals(self.A) if len(self.states) else np.array([], complex)
        return ev[np.lexsort((ev.imag, ev.real))]

    @property
    def equilibrium(self) -> bool:
        """Whether every ``|dx/dt|`` at the point is within :data:`EQUILIBRIUM_TOLERANCE` of 0 (scaled)."""
        scale = np.maximum(1.0, np.abs(self.x0))
        return bool(np.all(np.abs(self.dx0) <= EQUILIBRIUM_TOLERANCE * scale))

    @property
    def stable(self) -> bool:
        """Whether every pole has a negative real part."""
        return bool(np.all(self.poles.real < 0))

    def as_dict(self) -> dict:
        """Plain lists and numbers (for JSON)."""
        def mat(m):
            return [[float(v) for v in row] for row in np.atleast_2d(m)] if m.size else [[] for _ in range(m.shape[0])]

        return {
            "time": self.time, "method": self.method,
            "states": list(self.states), "inputs": list(self.inputs), "outputs": list(self.outputs),
            "A": mat(self.A), "B": mat(self.B), "C": mat(self.C), "D": mat(self.D),
            "x0": self.x0.tolist(), "u0": self.u0.tolist(), "y0": self.y0.tolist(), "dx0": self.dx0.tolist(),
            "poles": [{"re": float(p.real), "im": float(p.imag)} for p in self.poles],
            "equilibrium": self.equilibrium, "stable": self.stable,
        }


def _model_description(path: Path):
    import fmpy

    if not path.exists():
        raise LinearizeError(f"{path}: no such file")
    if not zipfile.is_zipfile(path):
        raise LinearizeError(f"{path} is not an FMU: it is not a zip archive")
    try:
        md = fmpy.read_model_description(str(path), validate=False)
    except Exception as exc:  # fmpy raises plain Exceptions for malformed XML
        raise LinearizeError(f"{path}: cannot read modelDescription.xml: {exc}") from exc
    if not md.fmiVersion.startswith("2."):
        raise LinearizeError(f"{path} is an FMI {md.fmiVersion} FMU; linearize reads FMI 2.0 Model Exchange FMUs")
    if md.modelExchange is None:
        raise LinearizeError(
            f"{path.name} has no Model Exchange interface (Co-Simulation only), so its equations cannot be "
            "evaluated at a chosen state: re-export it with a Model Exchange interface (pyco.export writes both; "
            "OpenModelica: fmuType=\"me_cs\")")
    return md


class _ModelExchange:
    """One FMI 2.0 ME instance through fmpy (to move onto pyco.fmi's ME API once it has one)."""

    def __init__(self, path: Path, md, unzip: str):
        from fmpy.fmi2 import FMU2Model

        self.md = md
        self.fmu = FMU2Model(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.modelExchange.modelIdentifier,
                             instanceName="pyco-linearize")
        self.fmu.instantiate()
        self.nx = len(md.derivatives)
        self._x = (ctypes.c_double * max(self.nx, 1))()
        self._dx = (ctypes.c_double * max(self.nx, 1))()

    def initialise(self, t0: float, values: Mapping[int, float]) -> None:
        self.fmu.setupExperiment(startTime=t0)
        if values:
            self.fmu.setReal(list(values), list(values.values()))
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self._event_iteration()
        self.fmu.enterContinuousTimeMode()
        self.fmu.setTime(t0)

    def _event_iteration(self) -> None:
        for _ in range(1000):
            needed, terminate, *_ = self.fmu.newDiscreteStates()
            if terminate:
                raise LinearizeError("the FMU asked to terminate during its event iteration")
            if not needed:
                return
        raise LinearizeError("the FMU's event iteration did not converge in 1000 rounds")

    def states(self) -> np.ndarray:
        if not self.nx:
            return np.zeros(0)
        self.fmu.getContinuousStates(self._x, self.nx)
        return np.array(self._x[: self.nx])

    def set_states(self, x: np.ndarray) -> None:
        if self.nx:
            for i, v in enumerate(x):
                self._x[i] = float(v)
            self.fmu.setContinuousStates(self._x, self.nx)

    def derivatives(self) -> np.ndarray:
        if not self.nx:
            return np.zeros(0)
        self.fmu.getDerivatives(self._dx, self.nx)
        return np.array(self._dx[: self.nx])

    def free(self) -> None:
        try:
            self.fmu.terminate()
        except Exception:  # an instance in error state may refuse; it is freed anyway
            pass
        self.fmu.freeInstance()


def linearize(fmu: str | Path, parameters: Mapping[str, float] | None = None, inputs: Mapping[str, float] | None = None,
              at_time: float | None = None, states: Mapping[str, float] | None = None,
              method: str = "auto") -> LinearModel:
    """Linearise an FMI 2.0 FMU with a Model Exchange interface at an operating point.

    Parameters
    ----------
    fmu:
        The ``.fmu`` file.
    parameters:
        Start values set before initialisation, by FMU variable name (parameters, and the
        parameters that set initial states).
    inputs:
        Input values at the operating point, by FMU variable name (others: their start values).
    at_time:
        Linearise at this time: the model is simulated there from its start (fmpy's Model
        Exchange solver, inputs held) and linearised at the state reached. Default: the start.
    states:
        State values to linearise at, by state name, replacing the ones reached.
    method:
        ``"auto"`` (directional derivatives where the FMU provides them and they agree with
        central differences, else the differences), ``"directional"`` (the FMU's directional
        derivatives, unchecked) or ``"differences"``.
    """
    import fmpy

    path = Path(fmu)
    md = _model_description(path)
    if method not in ("auto", "directional", "differences"):
        raise LinearizeError(f"method must be auto, directional or differences, got {method!r}")
    provides = bool(md.modelExchange.providesDirectionalDerivative)
    if method == "directional" and not provides:
        raise LinearizeError(f"{path.name} does not provide directional derivatives; use central differences")
    use_dd = provides and method != "differences"
    by_name = {v.name: v for v in md.modelVariables}
    parameters, inputs, states = dict(parameters or {}), dict(inputs or {}), dict(states or {})
    in_vars = [v for v in md.modelVariables if v.causality == "input" and v.type == "Real"]
    out_vars = [v.variable for v in md.outputs if v.variable.type == "Real"]
    state_vars = [d.variable.derivative for d in md.derivatives]
    der_vars = [d.variable for d in md.derivatives]
    settable = [v.name for v in md.modelVariables if v.causality in ("parameter", "input")
                or (v.variability != "constant" and v.initial in ("exact", "approx") and v.causality != "independent")]
    bad = [n for n in parameters if n not in by_name or n not in settable]
    if bad:
        raise LinearizeError(f"{path.name} has no settable variable named {', '.join(map(repr, bad))}. "
                             f"It has: {', '.join(sorted(settable))}")
    in_names = [v.name for v in in_vars]
    bad = [n for n in inputs if n not in in_names]
    if bad:
        raise LinearizeError(f"{path.name} has no input named {', '.join(map(repr, bad))}. "
                             f"Its inputs: {', '.join(in_names) or 'none'}")
    st_names = [v.name for v in state_vars]
    bad = [n for n in states if n not in st_names]
    if bad:
        raise LinearizeError(f"{path.name} has no state named {', '.join(map(repr, bad))}. "
                             f"Its states: {', '.join(st_names) or 'none'}")
    de = md.defaultExperiment
    t0 = float(de.startTime) if de is not None and de.startTime is not None else 0.0
    u0 = np.array([float(inputs.get(v.name, v.start if v.start is not None else 0.0)) for v in in_vars])

    unzip = tempfile.mkdtemp(prefix="pyco-linearize-")
    try:
        fmpy.extract(str(path), unzipdir=unzip)
        x_reached = None
        t_op = t0
        if at_time is not None and at_time > t0:
            # let fmpy's ME solver (with event handling) carry the model to the operating time
            res = fmpy.simulate_fmu(unzip, fmi_type="ModelExchange", start_time=t0, stop_time=float(at_time),
                                    start_values={**parameters, **{v.name: float(u) for v, u in zip(in_vars, u0)}},
                                    output=st_names, relative_tolerance=1e-10, output_interval=float(at_time) - t0,
                                    model_description=md)
            x_reached = np.array([float(res[n][-1]) for n in st_names])
            t_op = float(at_time)
        elif at_time is not None and at_time < t0:
            raise LinearizeError(f"--at-time {at_time} is before the model's start time {t0}")
        me = _ModelExchange(path, md, unzip)
        try:
            start = {by_name[n].valueReference: float(v) for n, v in parameters.items()}
            start.update({v.valueReference: float(u) for v, u in zip(in_vars, u0)})
            me.initialise(t0, start)
            if t_op != t0:
                me.fmu.setTime(t_op)
            x0 = me.states() if x_reached is None else x_reached
            for n, v in states.items():
                x0[st_names.index(n)] = float(v)
            me.set_states(x0)
            in_vr = [v.valueReference for v in in_vars]
            out_vr = [v.valueReference for v in out_vars]
            st_vr = [v.valueReference for v in state_vars]
            der_vr = [v.valueReference for v in der_vars]

            def evaluate(x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
                me.set_states(x)
                if in_vr:
                    me.fmu.setReal(in_vr, [float(v) for v in u])
                dx = me.derivatives()
                y = np.array(me.fmu.getReal(out_vr)) if out_vr else np.zeros(0)
                return dx, y

            dx0, y0 = evaluate(x0, u0)
            nx, nu, ny = len(st_vr), len(in_vr), len(out_vr)
            # central differences always: the ground truth a directional derivative is checked against
            fd = _differences(evaluate, x0, u0, ny)
            how = "central differences"
            if use_dd:
                dd = _directional(me, der_vr + out_vr, st_vr + in_vr, nx, nu, ny)
                me.set_states(x0)
                if in_vr:
                    me.fmu.setReal(in_vr, [float(v) for v in u0])
                scale = max(1.0, float(np.max(np.abs(np.concatenate([dx0, y0])))) if nx + ny else 1.0)
                bad = _disagreement(dd, fd, scale, st_names, in_names, [v.name for v in out_vars])
                if method == "directional" or bad is None:
                    A, B, C, D = dd
                    how = "directional derivatives" + ("" if method == "directional" else
                                                       " (agreeing with central differences)")
                else:
                    # the FMU's own derivatives contradict its equations: trust what it evaluates
                    A, B, C, D = fd
                    how = f"central differences (the FMU's directional derivatives disagree with them: {bad})"
            else:
                A, B, C, D = fd
        finally:
            me.free()
    except LinearizeError:
        raise
    except Exception as exc:  # fmpy raises plain Exceptions for failing FMI calls
        raise LinearizeError(f"{path.name}: an FMI call failed while linearising: {exc}") from exc
    finally:
        shutil.rmtree(unzip, ignore_errors=True)
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B)) and np.all(np.isfinite(C)) and np.all(np.isfinite(D))):
        raise LinearizeError(f"{path.name}: the linearisation is not finite at this operating point")
    return LinearModel(A=A, B=B, C=C, D=D, states=tuple(st_names), inputs=tuple(in_names),
                       outputs=tuple(v.name for v in out_vars), x0=np.asarray(x0, float), u0=u0, y0=y0, dx0=dx0,
                       time=t_op, method=how)


def _differences(evaluate, x0: np.ndarray, u0: np.ndarray, ny: int):
    """A, B, C, D by central differences ``(F(z + d) - F(z - d)) / 2d``, ``d = 1e-6 max(1, |z|)``."""
    nx, nu = len(x0), len(u0)
    A, B, C, D = np.zeros((nx, nx)), np.zeros((nx, nu)), np.zeros((ny, nx)), np.zeros((ny, nu))
    z0 = np.concatenate([x0, u0])
    for j in range(nx + nu):
        d = _REL_STEP * max(1.0, abs(z0[j]))
        zp, zm = z0.copy(), z0.copy()
        zp[j] += d
        zm[j] -= d
        fp, gp = evaluate(zp[:nx], zp[nx:])
        fm, gm = evaluate(zm[:nx], zm[nx:])
        width = zp[j] - zm[j]  # the step actually taken, after rounding
        if j < nx:
            A[:, j], C[:, j] = (fp - fm) / width, (gp - gm) / width
        else:
            B[:, j - nx], D[:, j - nx] = (fp - fm) / width, (gp - gm) / width
    evaluate(x0, u0)  # leave the instance at the operating point
    return A, B, C, D


def _directional(me: _ModelExchange, unknown: list[int], known: list[int], nx: int, nu: int, ny: int):
    """A, B, C, D column by column from ``fmi2GetDirectionalDerivative`` (seed 1 on one known)."""
    A, B, C, D = np.zeros((nx, nx)), np.zeros((nx, nu)), np.zeros((ny, nx)), np.zeros((ny, nu))
    for j, vr in enumerate(known):
        col = np.array(me.fmu.getDirectionalDerivative(unknown, [vr], [1.0]))
        if j < nx:
            A[:, j], C[:, j] = col[:nx], col[nx:]
        else:
            B[:, j - nx], D[:, j - nx] = col[:nx], col[nx:]
    return A, B, C, D


def _disagreement(dd, fd, scale: float, states, inputs, outputs) -> str | None:
    """The worst entry where directional derivatives and differences differ beyond 1e-5 (scaled), or None."""
    rows = {"A": [f"der({s})" for s in states], "B": [f"der({s})" for s in states], "C": outputs, "D": outputs}
    cols = {"A": states, "B": inputs, "C": states, "D": inputs}
    worst, where = 0.0, None
    for name, a, b in zip("ABCD", dd, fd):
        if not a.size:
            continue
        err = np.abs(a - b) / (1e-5 * np.maximum(scale, np.maximum(np.abs(a), np.abs(b))))
        i, j = np.unravel_index(int(np.argmax(err)), err.shape)
        if err[i, j] > 1 and err[i, j] > worst:
            worst = err[i, j]
            where = f"{name}[{rows[name][i]}, {cols[name][j]}] = {a[i, j]:.6g} against {b[i, j]:.6g}"
    return where


def format_model(model: LinearModel) -> str:
    """A plain-text report: the matrices with their row and column names, poles, equilibrium."""

    def table(m: np.ndarray, rows, cols) -> list[str]:
        if not len(rows) or not len(cols):
            return ["  (empty)"]
        w = max(12, *(len(c) + 1 for c in cols))
        rw = max(len(r) for r in rows) + 2
        out = [" " * rw + "".join(c.rjust(w) for c in cols)]
        for r, row in zip(rows, m):
            out.append(r.ljust(rw) + "".join(f"{v:{w}.6g}" for v in row))
        return out

    ders = [f"der({s})" for s in model.states]
    lines = [f"operating point at t = {model.time:g} ({model.method})"]
    lines += [f"  {n} = {v:.10g}" for n, v in zip(model.states, model.x0)]
    lines += [f"  {n} = {v:.10g} (input)" for n, v in zip(model.inputs, model.u0)]
    eq = "yes" if model.equilibrium else f"no (max |dx/dt| = {np.max(np.abs(model.dx0)) if len(model.dx0) else 0:.3g})"
    lines.append(f"equilibrium: {eq}")
    lines += ["", "A = d der(x) / dx"] + table(model.A, ders, model.states)
    lines += ["", "B = d der(x) / du"] + table(model.B, ders, model.inputs)
    lines += ["", "C = dy / dx"] + table(model.C, model.outputs, model.states)
    lines += ["", "D = dy / du"] + table(model.D, model.outputs, model.inputs)

    def pole(p: complex) -> str:
        return f"{p.real:.6g}" if abs(p.imag) < 1e-12 * max(1.0, abs(p)) else f"{p.real:.6g} {'-' if p.imag < 0 else '+'} {abs(p.imag):.6g}j"

    lines += ["", "poles: " + (", ".join(pole(p) for p in model.poles) or "none")
              + (" (stable)" if model.stable else " (not stable)")]
    return "\n".join(lines)

