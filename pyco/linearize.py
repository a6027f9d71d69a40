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

Co-simulation gives no access to ``f``: an FMU without Model Exchange is refused. FMI 2.0 and 3.0
Model Exchange FMUs are evaluated through the FMI layer's Model Exchange API
(:class:`pyco.modelexchange.MEInstance`: ``states``, ``set_states``, ``derivatives``,
``set_inputs_now``, ``directional_derivative``); this module makes no FMI call of its own.
"""

from __future__ import annotations

import math

from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np

__all__ = ["LinearModel", "LinearizeError", "LinearizeFailed", "linearize", "format_model", "EQUILIBRIUM_TOLERANCE"]

EQUILIBRIUM_TOLERANCE = 1e-8  # |dx/dt| <= this * max(1, |x|) for every state
_REL_STEP = 1e-6  # central-difference step, relative to max(1, |z|)


class LinearizeError(ValueError):
    """The FMU cannot be linearised (no Model Exchange interface, unknown names, ...)."""


class LinearizeFailed(RuntimeError):
    """The FMU failed while being simulated to the operating point or evaluated there (an FMI call
    returned an error, the FMU ended the simulation): a failed run, not bad input."""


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


def _open(path: Path):
    """The plant through the FMI layer's Model Exchange API, its FMU checked (refusals as LinearizeError)."""
    from .fmi import FMUFormatError, MissingInterfaceError
    from .plant import Plant

    try:
        return Plant(path, fmu_names=True, interface="me")
    except MissingInterfaceError:
        raise LinearizeError(
            f"{path.name} has no Model Exchange interface (Co-Simulation only), so its equations cannot be "
            "evaluated at a chosen state: re-export it with a Model Exchange interface (pyco.export writes both; "
            "OpenModelica: fmuType=\"me_cs\")") from None
    except FMUFormatError as exc:
        raise LinearizeError(str(exc)) from None


def linearize(fmu: str | Path, parameters: Mapping[str, float] | None = None, inputs: Mapping[str, float] | None = None,
              at_time: float | None = None, states: Mapping[str, float] | None = None,
              method: str = "auto") -> LinearModel:
    """Linearise an FMU (FMI 2.0 or 3.0) with a Model Exchange interface at an operating point.

    The FMU is run through the FMI layer (:class:`pyco.modelexchange.MEInstance`); the columns
    of B and D are its continuous Real (Float32/64) inputs, the rows of C and D its Real outputs.

    Parameters
    ----------
    fmu:
        The ``.fmu`` file.
    parameters:
        Start values set before initialisation, by FMU variable name (parameters, and the
        parameters that set initial states), checked against their type and declared range.
    inputs:
        Input values at the operating point, by FMU variable name (others: their start values);
        set in initialization mode, so discrete inputs may be given too (they get no column).
    at_time:
        Linearise at this time: the model is integrated there from its start (pyco's Model
        Exchange integrator, CVode at relative tolerance 1e-10, events handled, inputs held) and
        linearised at the state reached. Default: the start.
    states:
        State values to linearise at, by state name, replacing the ones reached.
    method:
        ``"auto"`` (directional derivatives where the FMU provides them and they agree with
        central differences, else the differences), ``"directional"`` (the FMU's directional
        derivatives, unchecked) or ``"differences"``.
    """
    from .fmi import FMUError
    from .master import RunSettings, SettingsError, start_instance
    from .variables import RANGE_ADVICE, VariableValueError

    path = Path(fmu)
    if not path.exists():
        raise LinearizeError(f"{path}: no such file")
    if method not in ("auto", "directional", "differences"):
        raise LinearizeError(f"method must be auto, directional or differences, got {method!r}")
    parameters, inputs, states = dict(parameters or {}), dict(inputs or {}), dict(states or {})
    plant = _open(path)
    try:
        fmu_ = plant.fmu
        md = fmu_.model_description
        me = plant.instance
        provides = me.provides_directional_derivatives
        if method == "directional" and not provides:
            raise LinearizeError(f"{path.name} does not provide directional derivatives; use central differences")
        use_dd = provides and method != "differences"
        by_name = fmu_.variables
        settable = [v.name for v in by_name.values() if v.settable_at_start]
        bad = [n for n in parameters if n not in settable]
        if bad:
            raise LinearizeError(f"{path.name} has no settable variable named {', '.join(map(repr, bad))}. "
                                 f"It has: {', '.join(sorted(settable))}")
        all_inputs = [v for v in by_name.values() if v.causality == "input"]
        in_vars = [v for v in all_inputs if v.kind == "float" and v.variability == "continuous"]
        out_vars = [by_name[o.variable.name] for o in md.outputs if by_name[o.variable.name].kind == "float"]
        state_vars = [by_name[d.variable.derivative.name] for d in md.derivatives]
        der_vars = [by_name[d.variable.name] for d in md.derivatives]
        in_names = [v.name for v in all_inputs]
        bad = [n for n in inputs if n not in in_names]
        if bad:
            raise LinearizeError(f"{path.name} has no input named {', '.join(map(repr, bad))}. "
                                 f"Its inputs: {', '.join(in_names) or 'none'}")
        st_names = [v.name for v in state_vars]
        bad = [n for n in states if n not in st_names]
        if bad:
            raise LinearizeError(f"{path.name} has no state named {', '.join(map(repr, bad))}. "
                                 f"Its states: {', '.join(st_names) or 'none'}")
        t0 = fmu_.experiment().start or 0.0
        if at_time is not None and not math.isfinite(at_time):
            raise LinearizeError(f"--at-time must be finite, got {at_time}")
        if at_time is not None and at_time < t0:
            raise LinearizeError(f"--at-time {at_time} is before the model's start time {t0}")
        t_op = float(at_time) if at_time is not None else t0
        given = [v for v in all_inputs if v.name in inputs]
        try:
            given_values = [v.coerce(inputs[v.name]) for v in given]
            u0 = np.array([float(inputs.get(v.name, v.start if v.start is not None else 0.0)) for v in in_vars])
            settings = RunSettings(start_time=t0, stop_time=t_op if t_op > t0 else t0 + 1.0, step=1.0,
                                   tolerance=1e-10, parameters=parameters)
            start_instance(plant, me, settings,
                           (lambda: me.set_values(given, given_values)) if given else None)
            if t_op > t0:
                me.do_step(t0, t_op - t0)  # integrated there, inputs held, events handled
            x0 = me.states()
            for n, v in states.items():
                x0[st_names.index(n)] = float(v)

            def evaluate(x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
                me.set_states(x)
                if in_vars:
                    me.set_inputs_now(in_vars, [float(v) for v in u])
                dx = me.derivatives()
                y = np.array(me.get_values(out_vars), dtype=float) if out_vars else np.zeros(0)
                return dx, y

            dx0, y0 = evaluate(x0, u0)
            nx, nu, ny = len(state_vars), len(in_vars), len(out_vars)
            # central differences always: the ground truth a directional derivative is checked against
            fd = _differences(evaluate, x0, u0, ny)
            how = "central differences"
            if use_dd:
                dd = _directional(me, der_vars + out_vars, state_vars + in_vars, nx, nu, ny)
                evaluate(x0, u0)
                scale = max(1.0, float(np.max(np.abs(np.concatenate([dx0, y0]))))) if nx + ny else 1.0
                bad = _disagreement(dd, fd, scale, st_names, [v.name for v in in_vars], [v.name for v in out_vars])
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
        except (VariableValueError, SettingsError) as exc:
            # no allow_out_of_range here: the advice to pass it does not apply
            raise LinearizeError(f"{path.name}: {str(exc).replace(RANGE_ADVICE, '')}") from None
        except FMUError as exc:
            raise LinearizeFailed(f"{path.name}: an FMI call failed while linearising: {exc}") from exc
    finally:
        plant.close()
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B)) and np.all(np.isfinite(C)) and np.all(np.isfinite(D))):
        raise LinearizeError(f"{path.name}: the linearisation is not finite at this operating point")
    return LinearModel(A=A, B=B, C=C, D=D, states=tuple(st_names), inputs=tuple(v.name for v in in_vars),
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


def _directional(me, unknown: list, known: list, nx: int, nu: int, ny: int):
    """A, B, C, D column by column from the FMU's directional derivatives (seed 1 on one known)."""
    A, B, C, D = np.zeros((nx, nx)), np.zeros((nx, nu)), np.zeros((ny, nx)), np.zeros((ny, nu))
    for j, var in enumerate(known):
        col = me.directional_derivative(unknown, [var], [1.0])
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

