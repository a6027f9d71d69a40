"""The co-simulation master: one plant FMU, Python blocks, a fixed communication step.

Per communication point ``t_k`` (see :mod:`pyco.blocks.base` for the blocks' side):

1. the plant's outputs at ``t_k`` become signals (named by their roles);
2. the blocks are evaluated in dependency order; their outputs become signals;
3. block outputs that name tunable plant parameters are written to the FMU when they change,
   block outputs that name plant inputs are written as inputs;
4. ``fmi2DoStep(t_k, h)``; each block's states advance by one Euler step.

Before initialization is left, the blocks are evaluated once at ``t_0`` and the plant inputs
they write are set, so a direct-feedthrough plant's first row sees its inputs (as fmpy's
``simulate_fmu`` applies inputs in initialization mode).

Signals keep the plant variables' types (float, int, bool, str); a block output written to an
Integer/Boolean/String input is checked against that type each step (a Real value for an Integer
input is refused, never truncated), and against the declared min/max of the input or tunable
parameter unless ``RunSettings.allow_out_of_range``. A block value that fails these checks depends
on the run (its gains, its signals), so it fails that run alone (``error``, naming the block and
the variable); parameters and initial states from the settings are checked before anything runs.

The run stops early, with a status instead of an exception, when a signal becomes non-finite or a
plant output leaves ``bound`` (``diverged``), an FMI call fails (``fmu_error``, with the FMU's
log), the FMU itself ends the simulation (``terminated``: its data is kept, the reason is in the
message), a block raises (``error``, naming the exception) or the wall-clock limit passes
(``timeout``, checked after every step).  Configuration mistakes (unknown names, a bad step, an
algebraic loop, a block breaking its declaration) raise before anything runs.

The FMU is extracted and instantiated once per :class:`Plant`; each run resets it, so many masters
(one per controller design) can share one plant.
"""

from __future__ import annotations

import difflib
import math
import numbers
import time
from dataclasses import dataclass, field
from operator import itemgetter
from typing import Callable, Mapping, Sequence

import numpy as np
import pandas as pd

from .blocks.base import Block, BlockContractError
from .fmi import FMUError, FMUTerminated, Instance, UnknownVariableError
from .plant import Plant
from .variables import Variable, VariableValueError
from .result import Result, Status

__all__ = ["RunSettings", "Master", "WiringError", "AlgebraicLoopError", "SettingsError"]


class SettingsError(ValueError):
    """Run settings that cannot work (non-positive step, stop time off the step grid, ...)."""


class WiringError(ValueError):
    """Blocks and plant do not fit together (unknown signal, two writers of one signal, ...)."""


class AlgebraicLoopError(WiringError):
    """Blocks that read each other's outputs within one step."""


@dataclass(frozen=True)
class RunSettings:
    """How to run one simulation.

    Parameters
    ----------
    stop_time:
        End of the run (s); must be a whole number of steps after ``start_time``.
    step:
        Communication step size (s), > 0.
    start_time:
        Start of the run (s).
    parameters:
        Plant parameters set before initialization, by role or FMU variable name; values of the
        variable's type (float, int, bool, str), checked against its min/max.
    initial_state:
        Initial state by the plant's ``[initial_state]`` roles (e.g. ``{"theta": -0.02}``).
    record:
        Signals to record (default: all plant outputs and block outputs).
    decimation:
        Record every ``decimation``-th communication point (the last one is always recorded).
    bound:
        A plant output beyond +/- ``bound`` stops the run as ``diverged``.
    wall_clock_limit:
        Seconds after which the run stops as ``timeout`` (``None``: no limit).
    tolerance:
        Integrator tolerance passed to ``fmi2SetupExperiment`` (``None``: the FMU's default); for
        a Model Exchange plant, pyco's integrator's relative tolerance (``None``: the FMU's default
        experiment's, else 1e-5, as fmpy).
    allow_out_of_range:
        Set parameters and initial states even outside their declared min/max (the type is
        still checked).
    """

    stop_time: float = 15.0
    step: float = 1e-3
    start_time: float = 0.0
    parameters: Mapping[str, float] = field(default_factory=dict)
    initial_state: Mapping[str, float] = field(default_factory=dict)
    record: Sequence[str] | None = None
    decimation: int = 1
    bound: float = 1e6
    wall_clock_limit: float | None = None
    tolerance: float | None = None
    allow_out_of_range: bool = False

    def n_steps(self) -> int:
        """The number of communication steps; raises :class:`SettingsError` if the grid is off."""
        for name in ("stop_time", "step", "start_time", "bound", "wall_clock_limit", "tolerance"):
            value = getattr(self, name)
            if not (value is None and name in ("wall_clock_limit", "tolerance")) and not _real(value):
                raise SettingsError(f"{name} must be a number, got {value!r}")
        if not _integral(self.decimation):
            raise SettingsError(f"decimation must be a whole number, got {self.decimation!r}")
        if not self.bound > 0:  # NaN too: every comparison with it is false, so nothing would diverge
            raise SettingsError(f"bound must be positive (inf: no bound), got {self.bound}")
        if self.wall_clock_limit is not None and not self.wall_clock_limit >= 0:  # 0: time out at once
            raise SettingsError(f"wall_clock_limit must be seconds >= 0 or None, got {self.wall_clock_limit}")
        # the times first: an infinite stop time also makes a default step (stop / 500) infinite
        if not (math.isfinite(self.start_time) and math.isfinite(self.stop_time)):
            raise SettingsError(f"start and stop time must be finite, got {self.start_time} and {self.stop_time}")
        if not (self.step > 0) or not math.isfinite(self.step):
            raise SettingsError(f"the communication step must be positive and finite, got {self.step}")
        span = self.stop_time - self.start_time
        if not (span > 0):
            raise SettingsError(f"stop time {self.stop_time} must be after start time {self.start_time}")
        n = grid_steps(span, self.step)
        if n is None:
            raise SettingsError(
                f"stop time {self.stop_time} is not a whole number of steps of {self.step} after "
                f"{self.start_time} ({span / self.step:.6g} steps)"
            )
        if self.decimation < 1:
            raise SettingsError(f"decimation must be >= 1, got {self.decimation}")
        if self.tolerance is not None and not (math.isfinite(self.tolerance) and self.tolerance > 0):
            raise SettingsError(f"the tolerance must be positive and finite, got {self.tolerance}")
        return int(n)


def write_parameter(inst, var: Variable, value, check_range: bool) -> None:
    """Write a block's ``value`` for the tunable parameter ``var``, the same way at t0 and in the
    loop, in both masters: a Real without a declared range straight (``fmi2SetReal``), anything
    else checked for its type and range first (:class:`~pyco.variables.VariableValueError`).

    Parameters
    ----------
    inst:
        The FMU instance (:class:`pyco.fmi.Instance`).
    var:
        The parameter.
    value:
        The block's value (a float, or the variable's own type).
    check_range:
        Refuse a value outside the declared min/max (not ``allow_out_of_range``).
    """
    if var.kind == "float" and not _ranged(var):
        inst.set_real([var.value_reference], [value])
    else:
        inst.set_values([var], [var.coerce(_plain(value), check_range=check_range)])


def grid_steps(span: float, step: float) -> int | None:
    """The number of steps of ``step`` in ``span``, if it is a whole one (at least 1); else None.

    Whole up to 1e-9 of a step per step (the rounding of decimal times such as 15 s / 1 ms): the
    tolerance is relative to the step, so a tiny step cannot make any span pass.

    Parameters
    ----------
    span:
        A time span (s), e.g. stop time - start time.
    step:
        The communication step (s), > 0.
    """
    n = span / step
    if not math.isfinite(n):
        return None
    k = round(n)
    if k < 1 or abs(n - k) > 1e-9 * max(1.0, n):
        return None
    return int(k)


def check_sample_steps(blocks: Sequence[Block], step: float) -> None:
    """Raise :class:`SettingsError` if a block's ``sample_step`` is not the run's ``step``.

    Parameters
    ----------
    blocks:
        The run's blocks (stacked ones carry an array of steps).
    step:
        The run's communication step (s).
    """
    for blk in blocks:
        want = getattr(blk, "sample_step", None)
        if want is None:
            continue
        try:
            wants = np.atleast_1d(np.asarray(want, float))
        except (TypeError, ValueError):
            raise SettingsError(f"{blk.name}.sample_step must be a number of seconds or None, got {want!r}") from None
        off = wants[~(np.abs(wants - step) <= 1e-9 * step)]
        if off.size:
            raise SettingsError(f"{blk.name} was built for a step of {float(off[0])!r} s, the run's step is "
                                f"{float(step)!r} s: build it with step={float(step)!r}")


def _real(value) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _integral(value) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _getter(slots: Sequence[int]) -> Callable[[list], tuple]:
    if not slots:
        return lambda s: ()
    if len(slots) == 1:
        i = slots[0]
        return lambda s: (s[i],)
    return itemgetter(*slots)


@dataclass
class _Wiring:
    signals: list[str]
    order: list[int]  # block indices in evaluation order
    block_in: list[list[int]]
    block_out: list[list[int]]
    plant_inputs: list[tuple[int, Variable]]  # (slot, FMU variable)
    param_writes: list[tuple[int, Variable]]
    param_reads: list[tuple[int, Variable]]
    n_out: int
    outputs: list[Variable]  # the plant outputs, in role order (signal slots 0..n_out-1)
    kinds: list[str]  # value kind of every signal slot (block outputs: "float" unless they feed a typed input)
    dtypes: list[str]  # column type of every signal slot when recorded
    exact: list[bool]  # slots a float record would round (text, 64-bit integers): recorded as objects

    def record_dtype(self, slots: Sequence[int]):
        """The record array's dtype for ``slots``: float, unless one of them needs exact values."""
        return object if any(self.exact[i] for i in slots) else float

    @property
    def ranged_inputs(self) -> list[tuple[int, Variable]]:
        """(position among the plant inputs, variable) of the inputs with a declared range or items."""
        return [(i, v) for i, (_, v) in enumerate(self.plant_inputs) if _ranged(v)]

    @property
    def output_vrs(self) -> list[int]:
        return [v.value_reference for v in self.outputs]

    @property
    def unread_float_outputs(self) -> list[int]:
        """Slots of the float block outputs no plant input reads (diagnostics, parameter writes,
        signals between blocks): the plant-input check does not see them, so both masters check
        them for non-finite values on their own."""
        inputs = {s for s, _ in self.plant_inputs}
        return [j for b in self.order for j in self.block_out[b] if j not in inputs and self.kinds[j] == "float"]

    @property
    def float_outputs(self) -> list[int]:
        """Indices of the plant outputs that are floats (the ones the bound applies to)."""
        return [i for i, v in enumerate(self.outputs) if v.kind == "float"]


def _ranged(v: Variable) -> bool:
    return v.min is not None or v.max is not None or bool(v.items)


def wire(plant: Plant, blocks: Sequence[Block], recorded: Sequence[str] = ()) -> _Wiring:
    """Signals, evaluation order and FMU variables of plant + blocks (checked).

    A block output must go somewhere: to a plant input, a tunable plant parameter, another
    block, or be declared a recorded-only signal (in ``recorded``, or in the block's own
    ``recorded`` attribute). Any other output is refused, with the plant's inputs and the nearest
    name: a typo (``tua`` beside ``tau``, ``K_S`` for ``K_s``, ``hh`` for ``h``) is never a new signal,
    and a controller's diagnostic signals are declared as such.
    """
    roles = plant.roles
    signals = list(roles.outputs) + list(roles.parameters)
    slot = {name: i for i, name in enumerate(signals)}
    producer: dict[str, int] = {}
    for b, blk in enumerate(blocks):
        if isinstance(blk.outputs, str) or isinstance(blk.inputs, str):
            raise WiringError(f"block {b} ({blk.name}): inputs and outputs must be sequences of names, "
                              f"not a single string (write outputs = ({blk.outputs!r},))")
        if len(set(blk.outputs)) != len(blk.outputs):
            raise WiringError(f"block {b} ({blk.name}) declares an output twice: {list(blk.outputs)}")
        for out in blk.outputs:
            if out in roles.outputs:
                raise WiringError(f"block {b} ({blk.name}) writes {out!r}, which is a plant output")
            if out in producer:
                other = blocks[producer[out]]
                raise WiringError(f"signal {out!r} is written by two blocks: {other.name} and {blk.name}")
            if out in roles.parameters and not plant.is_tunable(out):
                v = plant.variable(out)
                raise WiringError(
                    f"block {blk.name} writes plant parameter {out!r} ({v.name}), which is not tunable "
                    f"(causality={v.causality}, variability={v.variability})"
                )
            producer[out] = b
            if out not in slot:
                slot[out] = len(signals)
                signals.append(out)
    for b, blk in enumerate(blocks):
        missing = [i for i in blk.inputs if i not in slot]
        if missing:
            raise WiringError(
                f"block {blk.name} reads {', '.join(map(repr, missing))}, which nothing provides. "
                f"Signals: {', '.join(signals)}"
            )
    _check_outputs_used(plant, blocks, recorded)
    order = _sort(blocks, producer)
    plant_inputs = [(slot[r], plant.variable(r)) for r in roles.inputs if r in producer]
    param_writes = [(slot[r], plant.variable(r)) for r in roles.parameters if r in producer]
    param_reads = [(slot[r], plant.variable(r)) for r in roles.parameters if r not in producer]
    kinds = ["float"] * len(signals)
    dtypes = ["float64"] * len(signals)
    exact = [False] * len(signals)
    for name, i in slot.items():
        if name in roles.outputs or name in roles.parameters or name in roles.inputs:
            v = plant.variable(name)
            kinds[i], dtypes[i] = v.kind, v.dtype
            exact[i] = v.kind in ("str", "bytes") or v.type in ("Int64", "UInt64") or (
                v.type == "Enumeration" and plant.fmu.fmi_version == 3)
    return _Wiring(
        signals=signals,
        order=order,
        block_in=[[slot[i] for i in blk.inputs] for blk in blocks],
        block_out=[[slot[o] for o in blk.outputs] for blk in blocks],
        plant_inputs=plant_inputs,
        param_writes=param_writes,
        param_reads=param_reads,
        n_out=len(roles.outputs),
        outputs=[plant.variable(r) for r in roles.outputs],
        kinds=kinds,
        dtypes=dtypes,
        exact=exact,
    )


def _check_outputs_used(plant: Plant, blocks: Sequence[Block], recorded: Sequence[str]) -> None:
    """Refuse block outputs that go nowhere (see :func:`wire`): a typo must not pass as a signal."""
    roles = plant.roles
    read = {i for blk in blocks for i in blk.inputs}
    tunable = [r for r in roles.parameters if plant.is_tunable(r)]
    declared = set(recorded) | {n for blk in blocks for n in getattr(blk, "recorded", ())}

    def used(name: str) -> bool:
        return name in roles.inputs or name in tunable or name in read or name in declared

    inputs = ", ".join(roles.inputs) or "none"
    # nearest names compared without case (K_S for K_s), any plant input or tunable parameter
    # (written by another output of the same block or not: tua beside tau is still a typo)
    pool = {n.lower(): n for n in (*tunable, *roles.inputs)}
    for blk in blocks:
        for out in blk.outputs:
            if used(out):
                continue
            close = difflib.get_close_matches(out.lower(), list(pool), n=1, cutoff=0.5)
            hint = f" Did you mean {pool[close[0]]!r}?" if close else ""
            raise WiringError(
                f"block {blk.name} writes {out!r}, which is no plant input, no tunable parameter and read by no "
                f"block, so the plant would never see it.{hint} The plant's inputs: {inputs}. "
                f"(A signal meant for recording only: list it in the block's `recorded` or Master(recorded=...).)"
            )


def _sort(blocks: Sequence[Block], producer: Mapping[str, int]) -> list[int]:
    deps = {b: {producer[i] for i in blk.inputs if i in producer} for b, blk in enumerate(blocks)}
    order: list[int] = []
    done: set[int] = set()
    visiting: list[int] = []

    def visit(b: int) -> None:
        if b in done:
            return
        if b in visiting:
            cycle = visiting[visiting.index(b):] + [b]
            names = " -> ".join(f"{blocks[c].name}[{c}]" for c in cycle)
            raise AlgebraicLoopError(f"algebraic loop between blocks: {names}")
        visiting.append(b)
        for d in sorted(deps[b]):
            visit(d)
        visiting.pop()
        done.add(b)
        order.append(b)

    for b in range(len(blocks)):
        visit(b)
    return order


def diverged_message(plant: Plant, t: float, y: Sequence[float], bound: float) -> str:
    """Which plant outputs left ``bound`` (or became non-finite) at ``t``."""
    bad = [f"{name} = {v:.6g}" for name, var, v in zip(plant.roles.outputs, plant.role_variables("outputs"), y)
           if var.kind == "float" and (not math.isfinite(v) or abs(v) > bound)]
    return f"plant output left the bound +/-{bound:g} at t = {t:.6g}: {', '.join(bad)}"


class _BlockFailure(Exception):
    """A block raised while the plant was in initialization mode (the cause is the block's exception)."""


def error_message(t: float, exc: BaseException) -> str:
    """How a run that raised ``exc`` at ``t`` is reported (status ``error``), the same in every path."""
    return f"at t = {t:.6g}: {type(exc).__name__}: {exc}"


def record_buffer(rows: int, columns: int, dtype=float) -> np.ndarray:
    """The array recording a run, ``(rows, columns)``, or :class:`SettingsError` naming its size
    when it cannot be had (a batch's :class:`pyco.record.BatchRecord` raises the same for its
    size); ``dtype`` is ``object`` when a recorded signal is text."""
    try:
        return np.empty((rows, columns), dtype=dtype)
    except (MemoryError, ValueError) as exc:
        raise record_size_error(rows, columns, None, exc) from None


def record_size_error(rows: int, columns: int, runs: int | None, exc: Exception) -> SettingsError:
    """The error of a record that cannot be had, naming its size (``exc``: what the allocation raised)."""
    return SettingsError(
        f"recording {rows} communication points of {columns} signals"
        + (f" for {runs} runs" if runs is not None else "")
        + f" needs {rows * columns * (runs or 1) * 8 / 1e9:.3g} GB ({type(exc).__name__}): use fewer steps, a "
        "larger step or decimation"
    )


def record_slots(w: _Wiring, settings: RunSettings) -> list[int]:
    """Signal slots to record: ``settings.record`` or all plant and block outputs."""
    if settings.record is None:
        produced = {j for outs in w.block_out for j in outs}
        return [i for i in range(len(w.signals)) if i < w.n_out or i in produced]
    slot = {s: i for i, s in enumerate(w.signals)}
    missing = [s for s in settings.record if s not in slot]
    if missing:
        raise UnknownVariableError(f"cannot record {missing}: signals are {', '.join(w.signals)}")
    twice = sorted({s for s in settings.record if list(settings.record).count(s) > 1})
    if twice:  # two columns of one name: a frame's lookup would return both
        raise SettingsError(f"record names {', '.join(map(repr, twice))} more than once")
    return [slot[s] for s in settings.record]


def start_values(plant: Plant, settings: RunSettings) -> tuple[list[Variable], list]:
    """The parameters and initial states of ``settings`` as FMU variables and checked values.

    Raises :class:`~pyco.variables.VariableValueError` for a value of the wrong type or outside
    the declared min/max (unless ``settings.allow_out_of_range``).
    """
    check = not settings.allow_out_of_range
    variables, values = [], []
    for name, value in settings.parameters.items():
        v = plant.variable(name)
        twice = [other for other, p in zip(settings.parameters, variables) if _same_variable(p, v)]
        if twice:  # a role and the FMU's name (two roles, FMI 2 aliases) of one variable: the later write would win
            raise SettingsError(f"{v.name} is set twice, as parameters {twice[0]!r} and {name!r}: set it once")
        if not v.settable_at_start:
            # an FMU may ignore such a value (fmi2SetReal on an output can return OK), so the run
            # would quietly use the model's own: refused here, as fmpy refuses it
            raise SettingsError(f"{v.name} is {_what(v)}: the FMU takes no start value for it (settable: inputs, "
                                "parameters and variables with an exact or approx start)")
        variables.append(v)
        values.append(_start(v, value, check, name))
    for role, value in settings.initial_state.items():
        if role not in plant.roles.initial_state:
            raise UnknownVariableError(
                f"no initial-state role {role!r}; the plant has: {', '.join(plant.roles.initial_state) or 'none'}"
            )
        v = plant.variable(plant.roles.initial_state[role])
        twice = [name for name, p in zip(settings.parameters, variables) if _same_variable(p, v)]
        if twice:
            # the later write would win (the initial state), and pyco's LQR linearised at the other
            raise SettingsError(f"{v.name} is set twice, as parameter {twice[0]!r} and as initial state {role!r}: "
                                "set it in one of them")
        variables.append(v)
        values.append(_start(v, value, check, role))
    return variables, values


def _start(v: Variable, value, check_range: bool, given_as: str):
    """A start value coerced to ``v``'s kind; NaN refused (no min/max stops it, and the FMU may start
    from it or fail in initialization with its own words)."""
    coerced = v.coerce(value, check_range=check_range)
    if isinstance(coerced, float) and math.isnan(coerced):
        raise VariableValueError(f"{given_as} = nan: a start value must be a number")
    return coerced


def _same_variable(a: Variable, b: Variable) -> bool:
    """One variable of the FMU: the same name, or the same value reference of the same kind (an
    FMI 2.0 alias: two names, one value)."""
    return a.name == b.name or (a.value_reference == b.value_reference and a.kind == b.kind)


def _what(v: Variable) -> str:
    initial = f", initial {v.initial}" if v.initial else ""
    return f"{'an' if v.causality[0] in 'aeiou' else 'a'} {v.causality} ({v.variability}{initial})"


def start_instance(plant: Plant, inst: Instance, settings: RunSettings,
                   in_initialization: Callable[[], None] | None = None) -> None:
    """Reset, set parameters and initial state, initialise.

    ``in_initialization`` runs in initialization mode, after the start values: the masters write
    the plant inputs there, so outputs at the start time already see them (direct feedthrough).
    """
    begin_instance(plant, inst, settings)
    if in_initialization is not None:
        in_initialization()
    inst.exit_initialization_mode()


def begin_instance(plant: Plant, inst: Instance, settings: RunSettings) -> None:
    """Reset, set parameters and initial state, enter initialization mode (the first half of :func:`start_instance`)."""
    variables, values = start_values(plant, settings)
    inst.reset()
    inst.setup_experiment(start_time=settings.start_time, tolerance=settings.tolerance, stop_time=settings.stop_time)
    if variables:
        if all(v.kind == "float" for v in variables):
            inst.set_real([v.value_reference for v in variables], values)
        else:
            inst.set_values(variables, values)
    inst.enter_initialization_mode()


def block_value_message(blocks: Sequence[Block], w: _Wiring, exc: VariableValueError, t: float) -> str:
    """How a run is reported (status ``error``) whose block gave a plant input or tunable parameter a
    value it cannot take (wrong type, outside the declared min/max), the same in every path.

    Such a value depends on the run (a controller's gains, its signals), so it fails that run alone,
    as an exception in a block does; start values from the settings are refused before any run.
    """
    for slot, var in (*w.plant_inputs, *w.param_writes):
        if str(exc).startswith(f"{var.name} ("):
            for b, blk in enumerate(blocks):
                if slot in w.block_out[b]:
                    return (f"at t = {t:.6g}: block {blk.name} gives plant variable {var.name} a value it cannot "
                            f"take: {exc}")
    return error_message(t, exc)


def checked_outputs(block: Block, out) -> list:
    """A block's outputs checked once: a sequence of the declared length (a bare number is named as such)."""
    if isinstance(out, (numbers.Number, str, bytes)) or (isinstance(out, np.ndarray) and out.ndim == 0):
        raise BlockContractError(
            f"block {block.name}: _outputs returned a bare {type(out).__name__} ({out!r}) instead of a sequence "
            f"with one value per declared output ({', '.join(block.outputs)}): return [value]")
    return block._check("outputs", out, block.outputs)


def sized(block: Block, what: str, values, like: Sequence):
    """``values`` with one entry per entry of ``like`` (``what``: ``"outputs"`` or ``"state
    derivatives"``), else the block's BlockContractError: a shorter or longer sequence would be cut,
    or leave signals at their last values, without a word. A tuple or list of the right length
    passes as it is (the common case, no copy); the masters test that much inline first."""
    if type(values) in (tuple, list) and len(values) == len(like):
        return values
    if what == "outputs":
        return checked_outputs(block, values)  # also names a bare number as such
    return block._check(what, values, block.states)


def typed_frame(rec: np.ndarray, names: Sequence[str], dtypes: Sequence[str]) -> pd.DataFrame:
    """Recorded rows as a DataFrame whose columns have their variables' types (int64, bool, object for text)."""
    if rec.dtype != object and all(d == "float64" for d in dtypes):
        return pd.DataFrame(rec, columns=names)
    cols = {}
    for c, (name, dtype) in enumerate(zip(names, dtypes)):
        col = rec[:, c]
        if dtype == "object":
            cols[name] = pd.Series(list(col), dtype=object)
        elif rec.dtype == object:  # exact integers (no detour through float)
            cols[name] = pd.Series(np.array(list(col), dtype=dtype) if len(col) else np.empty(0, dtype))
        else:
            cols[name] = pd.Series(col.astype(dtype) if len(col) else np.empty(0, dtype))
    return pd.DataFrame(cols, columns=list(names))


def _plain(v):
    return v.item() if isinstance(v, np.generic) else v


class Master:
    """Runs one plant with a fixed set of blocks, as often as asked.

    Parameters
    ----------
    plant:
        The plant (or a path to its ``.fmu`` / ``.toml``).
    blocks:
        The blocks; their order does not matter (the master sorts them by their signals).
    recorded:
        Block outputs that are signals for recording only (else a block output that reaches
        neither the plant nor another block is refused as a likely typo).
    """

    def __init__(self, plant: Plant | str, blocks: Sequence[Block] = (), recorded: Sequence[str] = ()):
        self._owns_plant = not isinstance(plant, Plant)
        self.plant = plant if isinstance(plant, Plant) else Plant(plant)
        self.blocks = list(blocks)
        self.wiring = wire(self.plant, self.blocks, recorded)

    # -- running -------------------------------------------------------------------------------

    def run(self, settings: RunSettings | None = None, tag: object = None) -> Result:
        """Run once from the plant's initial state; never raises for a failing simulation.

        Parameters
        ----------
        settings:
            :class:`RunSettings` (default: 15 s at 1 ms).
        tag:
            Attached to the result unchanged.
        """
        settings = settings or RunSettings()
        n = settings.n_steps()
        check_sample_steps(self.blocks, settings.step)
        rec_slots = record_slots(self.wiring, settings)
        w = self.wiring
        blocks = self.blocks
        h = settings.step
        t0 = settings.start_time
        bound = settings.bound
        dec = settings.decimation
        limit = settings.wall_clock_limit
        wall0 = time.perf_counter()
        # checked after every step against a precomputed deadline: one clock read per step costs
        # about what the old every-1024-steps test did, and a slow step cannot overshoot by 1023 more
        deadline, clock = (wall0 + limit if limit is not None else None), time.perf_counter

        inst = self.plant.instance
        stepper = inst.stepper([v for _, v in w.plant_inputs], w.outputs)
        sig: list = [0.0] * len(w.signals)
        read_vars = [v for _, v in w.param_reads]
        read_vrs = [v.value_reference for v in read_vars]
        read_slots = [s for s, _ in w.param_reads]
        read_float = all(v.kind == "float" for v in read_vars)

        def refresh_params() -> None:
            if read_vrs:
                values = inst.get_real(read_vrs) if read_float else inst.get_values(read_vars)
                for s, v in zip(read_slots, values):
                    sig[s] = v

        plan = []
        states: dict[int, list[float]] = {}
        for b in w.order:
            blk = blocks[b]
            xb = [float(v) for v in blk.initial_state()] if blk.states else None
            if xb is not None:
                states[b] = xb
                if len(xb) != len(blk.states):
                    raise WiringError(f"{blk.name}: initial_state() gives {len(xb)} values for states {list(blk.states)}")
            constrain = blk._constrain if type(blk)._constrain is not Block._constrain else None
            plan.append((b, blk._outputs, blk._derivatives if blk.states else None, _getter(w.block_in[b]),
                         w.block_out[b], xb, constrain))
        in_get = _getter([s for s, _ in w.plant_inputs])
        watch = w.unread_float_outputs
        watch_get = _getter(watch)
        n_out = w.n_out
        all_float = len(w.float_outputs) == n_out
        float_get = _getter(w.float_outputs)

        written_at_start: list = [math.nan] * len(w.param_writes)  # tunable parameters set there

        def inputs_at_start() -> None:
            # in initialization mode: the blocks once at t0, their plant inputs and tunable
            # parameters written, so the first row of a direct-feedthrough plant sees them
            # (states are not advanced)
            if not w.plant_inputs and not w.param_writes:
                return
            sig[0:n_out] = stepper.read()
            refresh_params()
            try:
                for b, outputs, _, get_in, out_slots, xb, _ in plan:
                    out = checked_outputs(blocks[b], outputs(t0, xb, get_in(sig)))
                    for j, v in zip(out_slots, out):
                        sig[j] = v
            except BlockContractError:
                raise
            except Exception as exc:  # the block's own failure, not a configuration error: the run's status
                raise _BlockFailure(exc) from exc
            u0 = in_get(sig)
            if w.plant_inputs and all(isinstance(v, (int, float)) and math.isfinite(v)
                                      for v in u0 if not isinstance(v, (str, bytes))):
                try:
                    stepper.write(u0)
                except VariableValueError as exc:  # a block's value the input cannot take: this run's failure
                    raise _BlockFailure(exc) from exc
            for i, (slot_, var) in enumerate(w.param_writes):
                v = sig[slot_]
                if isinstance(v, float) and not math.isfinite(v):
                    continue  # the loop's check of block outputs stops the run at its first step
                try:
                    write_parameter(inst, var, v, check_range=not settings.allow_out_of_range)
                except VariableValueError as exc:
                    raise _BlockFailure(exc) from exc
                written_at_start[i] = v

        try:
            start_instance(self.plant, inst, settings, inputs_at_start)
        except FMUError as exc:
            self.plant.discard_instances()
            return self._result(Status.FMU_ERROR, t0, np.empty((0, len(rec_slots))), [], rec_slots, h,
                                f"initialization failed: {exc}", {}, wall0, tag)
        except _BlockFailure as failure:  # a block raising at t0 (in initialization mode) fails this run alone
            self.plant.discard_instances()  # left in initialization mode: the next run starts from a new one
            cause = failure.__cause__
            message = (block_value_message(blocks, w, cause, t0) if isinstance(cause, VariableValueError)
                       else error_message(t0, cause))
            return self._result(Status.ERROR, t0, np.empty((0, len(rec_slots))), [], rec_slots, h, message, {}, wall0,
                                tag)

        refresh_params()
        last_param = written_at_start  # the loop writes a parameter again only when its value changes
        rewritten = False  # parameters written at this step: read back again after it
        rec_get = _getter(rec_slots)
        n_rec = n // dec + (1 if n % dec else 0) + 1
        rec = record_buffer(n_rec, len(rec_slots), dtype=w.record_dtype(rec_slots))
        times = np.empty(n_rec)
        r = 0
        status, message, t = Status.OK, "", t0
        ended: FMUTerminated | None = None  # the FMU ended the run: one last row at its time
        ranged = [] if settings.allow_out_of_range else w.ranged_inputs

        try:
            y = stepper.read()
            for k in range(n + 1):
                t = t0 + k * h if ended is None else ended.time
                sig[0:n_out] = y
                yf = y if all_float else float_get(sig)
                s = sum(yf)
                if s - s != 0 or (yf and (max(yf) > bound or min(yf) < -bound)):
                    status = Status.DIVERGED
                    message = diverged_message(self.plant, t, y, bound)
                    break
                for b, outputs, derivatives, get_in, out_slots, xb, constrain in plan:
                    u = get_in(sig)
                    out = outputs(t, xb, u)
                    if type(out) not in (tuple, list) or len(out) != len(out_slots):  # every step (sized)
                        out = sized(blocks[b], "outputs", out, out_slots)
                    for j, v in zip(out_slots, out):
                        sig[j] = v
                    if derivatives is not None and ended is None:
                        dx = derivatives(t, xb, u)
                        if type(dx) not in (tuple, list) or len(dx) != len(xb):
                            dx = sized(blocks[b], "state derivatives", dx, xb)
                        for i, d in enumerate(dx):
                            xb[i] += h * d
                        if constrain is not None:
                            xb[:] = constrain(xb)
                        s = sum(xb)
                        if s - s != 0:
                            status = Status.DIVERGED
                            message = f"block {blocks[b].name}: a state became non-finite at t = {t:.6g}: {xb}"
                            break
                if status is not Status.OK:
                    break
                if watch:  # every float block output no plant input reads (diagnostics, parameter writes)
                    try:  # v - v: 0 for a finite value, NaN otherwise; a sum of the values could overflow
                        ws = sum(v - v for v in watch_get(sig))
                    except TypeError:  # a non-number passed between blocks: not this check's business
                        ws = 0.0
                    if ws != 0:
                        status = Status.DIVERGED
                        message = self._nonfinite_output_message(t, sig)
                        break
                if k % dec == 0 or k == n or ended is not None:
                    times[r] = t
                    rec[r] = rec_get(sig)
                    r += 1
                if ended is not None:
                    status, message = Status.TERMINATED, str(ended)
                    break
                if k == n:
                    break
                if w.param_writes:
                    changed = False
                    for i, (slot_, var) in enumerate(w.param_writes):
                        v = sig[slot_]
                        if v != last_param[i]:
                            write_parameter(inst, var, v, check_range=not settings.allow_out_of_range)
                            last_param[i] = v
                            changed = True
                    if changed:
                        refresh_params()
                        rewritten = True
                u_plant = in_get(sig)
                try:
                    s = sum(u_plant)
                except TypeError:  # typed inputs (str, bytes): checked by the stepper
                    s = 0.0
                if s - s != 0:
                    status = Status.DIVERGED
                    message = self._nonfinite_input_message(t, sig)
                    break
                for i, var in ranged:  # declared min/max of the inputs: refused, as for start values
                    var.coerce(_plain(u_plant[i]))
                try:
                    y = stepper.step(t, h, u_plant)
                except FMUTerminated as exc:
                    ended = exc
                    y = stepper.read()
                    if not ended.time > t:  # ended before reaching a new point: nothing new to record
                        status, message = Status.TERMINATED, str(ended)
                        break
                if rewritten and ended is None:
                    # read again after the step: a Model Exchange instance applies the writes only in
                    # event mode at the step's start, so what depends on them was stale until now
                    refresh_params()
                    rewritten = False
                if deadline is not None and clock() > deadline:
                    status = Status.TIMEOUT
                    message = f"wall-clock limit of {limit} s reached at t = {t + h:.6g}"
                    t = t + h
                    break
        except FMUError as exc:
            status, message = Status.FMU_ERROR, f"at t = {t:.6g}: {exc}"
        except VariableValueError as exc:  # a block's value a plant input or parameter cannot take
            status, message = Status.ERROR, block_value_message(blocks, w, exc, t)
        except BlockContractError:
            raise  # a block that breaks its declaration is a configuration error, not a failing run
        except Exception as exc:  # one run's failure (ZeroDivisionError in a controller, ...) is its status
            status, message = Status.ERROR, error_message(t, exc)
        if status in (Status.TERMINATED, Status.FMU_ERROR):
            self.plant.discard_instances()  # a reset may not revive it: the next run starts from a new instance
        return self._result(status, t, rec[:r], times[:r], rec_slots, h, message, states, wall0, tag)

    def _result(self, status, t, rec, times, rec_slots, h, message, states, wall0, tag) -> Result:
        names = [self.wiring.signals[i] for i in rec_slots]
        data = typed_frame(rec, names, [self.wiring.dtypes[i] for i in rec_slots])
        data.insert(0, "time", np.asarray(times, dtype=float))
        return Result(status=status, stop_time=float(t), data=data, message=message, step=h,
                      block_states={b: list(x) for b, x in states.items()}, wall_time=time.perf_counter() - wall0,
                      tag=tag)

    def _nonfinite_outputs(self, sig: list) -> str:
        """Every non-finite block output, ``"Block gave name = nan; ..."`` (plant inputs among them:
        the root cause is often one of those)."""
        return "; ".join(f"{blk.name} gave {name} = {sig[j]}" for b, blk in enumerate(self.blocks)
                         for name, j in zip(blk.outputs, self.wiring.block_out[b])
                         if isinstance(sig[j], float) and not math.isfinite(sig[j]))

    def _nonfinite_input_message(self, t: float, sig: list) -> str:
        return f"non-finite plant input at t = {t:.6g}: {self._nonfinite_outputs(sig)}"

    def _nonfinite_output_message(self, t: float, sig: list) -> str:
        return f"a block output became non-finite at t = {t:.6g}: {self._nonfinite_outputs(sig)}"

    def close(self) -> None:
        """Free the plant if this master opened it from a path (a shared :class:`Plant` stays open)."""
        if self._owns_plant:
            self.plant.close()

    def __enter__(self) -> "Master":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
