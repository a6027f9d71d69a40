"""A, B, C, D of a plant FMU at an operating point, from its Model Exchange interface.

For ``dx/dt = f(x, u)``, ``y = g(x, u)`` at an operating point ``(x0, u0)``::

    A = df/dx   B = df/du   C = dg/dx   D = dg/du

over the FMU's continuous states (in the order of ``ModelStructure/Derivatives``), its Real inputs
and its Real outputs. The columns come from the FMU's directional derivatives
(``fmi2GetDirectionalDerivative``, ``fmi3GetDirectionalDerivative``) when it provides them, else
from central differences ``(F(z + d) - F(z - d)) / 2d`` with ``d = 1e-6 * max(|z|, nominal)``,
``nominal`` the variable's declared nominal (1 where none is declared; truncation error of order
``d^2``). Directional derivatives are checked against the differences (within 1e-5, scaled). Where
an entry disagrees, its column is differenced again with steps 10, 100 and 1000 times smaller: a
difference that moves onto the FMU's value had a truncation error, and the FMU's value is kept
(the differences' error named in ``method``); one that stays put at a smaller step while the
FMU's value differs shows a derivative that contradicts what the FMU evaluates, and the
difference is used for that entry instead (the contradiction named in ``method``). An entry
whose differences settle on neither keeps the FMU's value, marked unconfirmed in ``method``.

The operating point is where the FMU initialises with the given parameters and inputs, optionally
moved on by simulating to a later time with the inputs held. It is an equilibrium when every
``|dx/dt|`` there is at most ``1e-8 * max(|x|, nominal)``: relative to the state's own scale.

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

EQUILIBRIUM_TOLERANCE = 1e-8  # |dx/dt| <= this * max(|x|, nominal) for every state
_REL_STEP = 1e-6  # central-difference step, relative to max(|z|, nominal)
_REFINE = (10.0, 100.0, 1000.0)  # smaller steps (d / these) that decide a disagreement
_AGREE = 1e-5  # directional derivatives and differences agree within this (scaled)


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
        differences ..."``, with what the check of one against the other found when they
        disagreed.
    x_nominal:
        The states' declared nominal values (1 where none is declared; ``None``: all 1), the
        scale of the equilibrium test.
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
    x_nominal: np.ndarray | None = None

    @property
    def poles(self) -> np.ndarray:
        """Eigenvalues of A, sorted by real part then imaginary part."""
        ev = np.linalg.eigvals(self.A) if len(self.states) else np.array([], complex)
        return ev[np.lexsort((ev.imag, ev.real))]

    @property
    def equilibrium(self) -> bool:
        """Whether every ``|dx/dt|`` at the point is within :data:`EQUILIBRIUM_TOLERANCE` of 0, relative to
        its state's scale ``max(|x|, nominal)``: a state of nominal 1e-7 that moves by 1 % of itself per
        second is not at rest, though 1e-9/s is below 1e-8 absolute."""
        nominal = self.x_nominal if self.x_nominal is not None else np.ones(len(self.x0))
        scale = np.maximum(np.abs(self.x0), nominal)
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
        ``"auto"`` (the FMU's directional derivatives where it provides them, checked against
        central differences: the differences where smaller steps show the FMU's contradict
        what it evaluates), ``"directional"`` (the FMU's directional derivatives, unchecked)
        or ``"differences"``.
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
        declared = {v.name: v for v in md.modelVariables}
        nominal = np.array([_nominal(declared[v.name]) for v in state_vars + in_vars])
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
            nx, ny = len(state_vars), len(out_vars)
            z0 = np.concatenate([x0, u0])
            steps = _steps(z0, nominal)
            # central differences always: what a directional derivative is checked against
            fd = _differences(evaluate, z0, nx, nx + ny, steps)
            J, how = fd, "central differences"
            if use_dd:
                dd = _directional(me, der_vars + out_vars, state_vars + in_vars)
                evaluate(x0, u0)
                if method == "directional":
                    J, how = dd, "directional derivatives"
                else:
                    scale = max(1.0, float(np.max(np.abs(np.concatenate([dx0, y0]))))) if nx + ny else 1.0
                    names = ([f"der({s})" for s in st_names] + [v.name for v in out_vars],
                             st_names + [v.name for v in in_vars], nx)
                    J, how = _check(dd, fd, scale, names, lambda j, d: _column(evaluate, z0, nx, j, d), steps)
                    evaluate(x0, u0)
            A, B, C, D = J[:nx, :nx], J[:nx, nx:], J[nx:, :nx], J[nx:, nx:]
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
                       time=t_op, method=how, x_nominal=nominal[:nx])


def _nominal(v) -> float:
    """A variable's declared ``nominal`` (its own, else its declared type's), 1 where none is declared
    or it is not a finite non-zero number (FMI: the default nominal is 1; a nominal is positive)."""
    for text in (getattr(v, "nominal", None), getattr(getattr(v, "declaredType", None), "nominal", None)):
        try:
            value = abs(float(text))
        except (TypeError, ValueError):
            continue
        if math.isfinite(value) and value > 0:
            return value
    return 1.0


def _steps(z0: np.ndarray, nominal: np.ndarray) -> np.ndarray:
    """Central-difference steps ``d = 1e-6 * max(|z|, nominal)`` for states and inputs alike.

    A step must be small against the variable's own scale, or the difference measures the curvature
    over the step (``f = y^3`` at ``y = 1e-7`` differenced with ``d = 1e-6`` gives ``3y^2 + d^2``, 34
    times the slope). The FMU declares that scale as the variable's ``nominal`` (an input's nominal as
    much as a state's: both are the columns' variables); ``|z|`` keeps the step far above the
    rounding of ``z`` itself where the variable sits far from its nominal. Without a nominal (1) this
    is the former ``1e-6 * max(1, |z|)``. The floor keeps a step from underflowing to 0.
    """
    return np.maximum(_REL_STEP * np.maximum(np.abs(z0), nominal), np.finfo(float).tiny)


def _column(evaluate, z0: np.ndarray, nx: int, j: int, d: float) -> np.ndarray:
    """Column ``j`` of ``d[f; g] / d[x; u]`` by a central difference of step ``d``."""
    zp, zm = z0.copy(), z0.copy()
    zp[j] += d
    zm[j] -= d
    fp, gp = evaluate(zp[:nx], zp[nx:])
    fm, gm = evaluate(zm[:nx], zm[nx:])
    width = zp[j] - zm[j]  # the step actually taken, after rounding
    return np.concatenate([fp - fm, gp - gm]) / width


def _differences(evaluate, z0: np.ndarray, nx: int, rows: int, steps: np.ndarray) -> np.ndarray:
    """``[[A, B], [C, D]]`` by central differences ``(F(z + d) - F(z - d)) / 2d`` (``d``: :func:`_steps`)."""
    columns = [_column(evaluate, z0, nx, j, steps[j]) for j in range(len(z0))]
    evaluate(z0[:nx], z0[nx:])  # leave the instance at the operating point
    return np.column_stack(columns) if columns else np.zeros((rows, 0))


def _directional(me, unknown: list, known: list) -> np.ndarray:
    """``[[A, B], [C, D]]`` column by column from the FMU's directional derivatives (seed 1 on one known)."""
    J = np.zeros((len(unknown), len(known)))
    for j, var in enumerate(known):
        J[:, j] = me.directional_derivative(unknown, [var], [1.0])
    return J


def _check(dd: np.ndarray, fd: np.ndarray, scale: float, names, column, steps: np.ndarray) -> tuple[np.ndarray, str]:
    """The Jacobian to use, and how it was decided, from the FMU's directional derivatives ``dd`` and
    the central differences ``fd``.

    Two values agree within ``1e-5 * max(scale, |a|, |b|)``. Where they do not, the disagreement
    alone does not say which is wrong: a difference is off by its truncation error (of order
    ``d^2``), an FMU's derivative code can be wrong. So each disagreeing column is differenced
    again at steps 10, 100, 1000 times smaller (``column(j, d)``). An entry whose difference comes
    to agree with ``dd`` had a truncation error: ``dd`` is right. One whose difference stops moving
    (two steps in a row agree) away from ``dd`` is what the FMU evaluates: its ``dd`` contradicts
    that, and that entry is the difference. One that does neither keeps ``dd``, marked unconfirmed.
    Decided entry by entry: an FMU can be exact on A and wrong on C (the Reference FMUs' outputs).
    """
    rows, cols, nx = names

    def tol(a, b):
        return _AGREE * np.maximum(scale, np.maximum(np.abs(a), np.abs(b)))

    def where(i, j):
        mat = "AB"[j >= nx] if i < nx else "CD"[j >= nx]
        return (f"{mat}[{rows[i]}, {cols[j]}] = {dd[i, j]:.6g} (the FMU's) against {fd[i, j]:.6g} "
                f"(differences, step {steps[j]:.3g})")

    off = np.abs(dd - fd) / tol(dd, fd)
    open_ = {(int(i), int(j)) for i, j in zip(*np.nonzero(off > 1))}
    if not open_:
        return dd, "directional derivatives (agreeing with central differences)"
    converged, settled = set(), {}
    previous = fd.copy()
    for factor in _REFINE:
        for j in sorted({j for _, j in open_}):
            now = column(j, steps[j] / factor)
            for i in [i for i, jj in open_ if jj == j]:
                if abs(now[i] - dd[i, j]) <= tol(now[i], dd[i, j]):
                    converged.add((i, j))
                elif abs(now[i] - previous[i, j]) <= tol(now[i], previous[i, j]):
                    settled[i, j] = now[i]
            previous[:, j] = now
        open_ -= converged | set(settled)
        if not open_:
            break

    def worst(entries):
        return where(*max(sorted(entries), key=lambda e: off[e]))  # the first of the worst

    def count(entries):
        return f"{len(entries)} entr{'y' if len(entries) == 1 else 'ies'}"

    J, parts = dd.copy(), []
    if settled:
        # where the FMU's derivatives contradict what it evaluates at every step: trust what it evaluates
        for (i, j), value in settled.items():
            J[i, j] = value
        parts.append(f"central differences instead for {count(settled)} where the FMU's contradict what it "
                     f"evaluates, the differences the same at smaller steps: {worst(settled)}")
    if converged:
        parts.append("central differences at pyco's step disagree by their truncation error and come to agree "
                     f"at smaller steps: {worst(converged)}")
    if open_:
        parts.append(f"unconfirmed for {count(open_)}: central differences disagree and do not settle at smaller "
                     f"steps: {worst(open_)}")
    return J, "directional derivatives (" + "; ".join(parts) + ")"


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

