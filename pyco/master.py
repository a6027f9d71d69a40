"""The co-simulation master: one plant FMU, Python blocks, a fixed communication step.

Per communication point ``t_k`` (see :mod:`pyco.blocks.base` for the blocks' side):

1. the plant's outputs at ``t_k`` become signals (named by their roles);
2. the blocks are evaluated in dependency order; their outputs become signals;
3. block outputs that name tunable plant parameters are written to the FMU when they change,
   block outputs that name plant inputs are written as inputs;
4. ``fmi2DoStep(t_k, h)``; each block's states advance by one Euler step.

The run stops early, with a status instead of an exception, when a signal becomes non-finite or a
plant output leaves ``bound`` (``diverged``), an FMI call fails (``fmu_error``, with the FMU's
log), a block raises (``error``, naming the exception) or the wall-clock limit passes
(``timeout``, checked after every step).  Configuration mistakes (unknown names, a bad step, an
algebraic loop, a block breaking its declaration) raise before anything runs.

The FMU is extracted and instantiated once per :class:`Plant`; each run resets it, so many masters
(one per controller design) can share one plant.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from operator import itemgetter
from typing import Callable, Mapping, Sequence

import numpy as np
import pandas as pd

from .blocks.base import Block, BlockContractError
from .fmi import FMUError, Instance, UnknownVariableError
from .plant import Plant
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
        Plant parameters set before initialization, by role or FMU variable name.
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
        Integrator tolerance passed to ``fmi2SetupExperiment`` (``None``: the FMU's default).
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

    def n_steps(self) -> int:
        """The number of communication steps; raises :class:`SettingsError` if the grid is off."""
        if not (self.step > 0) or not math.isfinite(self.step):
            raise SettingsError(f"the communication step must be positive and finite, got {self.step}")
        if not (math.isfinite(self.start_time) and math.isfinite(self.stop_time)):
            raise SettingsError(f"start and stop time must be finite, got {self.start_time} and {self.stop_time}")
        span = self.stop_time - self.start_time
        if not (span > 0):
            raise SettingsError(f"stop time {self.stop_time} must be after start time {self.start_time}")
        n = round(span / self.step)
        if abs(n * self.step - span) > 1e-9 * max(1.0, abs(span)):
            raise SettingsError(
                f"stop time {self.stop_time} is not a whole number of steps of {self.step} after "
                f"{self.start_time} ({span / self.step:.6g} steps)"
            )
        if self.decimation < 1:
            raise SettingsError(f"decimation must be >= 1, got {self.decimation}")
        return int(n)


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
    plant_inputs: list[tuple[int, int]]  # (slot, value reference)
    param_writes: list[tuple[int, int]]
    param_reads: list[tuple[int, int]]
    n_out: int
    output_vrs: list[int]  # value references of the plant outputs, in role order (signal slots 0..n_out-1)


def wire(plant: Plant, blocks: Sequence[Block]) -> _Wiring:
    """Signals, evaluation order and FMU value references of plant + blocks (checked)."""
    roles = plant.roles
    signals = list(roles.outputs) + list(roles.parameters)
    slot = {name: i for i, name in enumerate(signals)}
    producer: dict[str, int] = {}
    for b, blk in enumerate(blocks):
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
    order = _sort(blocks, producer)
    plant_inputs = [(slot[r], plant.variable(r).value_reference) for r in roles.inputs if r in producer]
    param_writes = [(slot[r], plant.variable(r).value_reference) for r in roles.parameters if r in producer]
    param_reads = [(slot[r], plant.variable(r).value_reference) for r in roles.parameters if r not in producer]
    return _Wiring(
        signals=signals,
        order=order,
        block_in=[[slot[i] for i in blk.inputs] for blk in blocks],
        block_out=[[slot[o] for o in blk.outputs] for blk in blocks],
        plant_inputs=plant_inputs,
        param_writes=param_writes,
        param_reads=param_reads,
        n_out=len(roles.outputs),
        output_vrs=[plant.variable(r).value_reference for r in roles.outputs],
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
    bad = [f"{name} = {v:.6g}" for name, v in zip(plant.roles.outputs, y) if not math.isfinite(v) or abs(v) > bound]
    return f"plant output left the bound +/-{bound:g} at t = {t:.6g}: {', '.join(bad)}"


def error_message(t: float, exc: BaseException) -> str:
    """How a run that raised ``exc`` at ``t`` is reported (status ``error``), the same in every path."""
    return f"at t = {t:.6g}: {type(exc).__name__}: {exc}"


def record_buffer(rows: int, columns: int, runs: int | None = None) -> np.ndarray:
    """The array recording a run (``runs``: a batch's, one more axis), or :class:`SettingsError`
    naming its size when it cannot be had."""
    shape = (rows, columns) if runs is None else (rows, columns, runs)
    try:
        return np.empty(shape)
    except (MemoryError, ValueError) as exc:
        raise SettingsError(
            f"recording {rows} communication points of {columns} signals"
            + (f" for {runs} runs" if runs is not None else "")
            + f" needs {rows * columns * (runs or 1) * 8 / 1e9:.3g} GB ({type(exc).__name__}): use fewer steps, a "
            "larger step or decimation"
        ) from None


def record_slots(w: _Wiring, settings: RunSettings) -> list[int]:
    """Signal slots to record: ``settings.record`` or all plant and block outputs."""
    if settings.record is None:
        produced = {j for outs in w.block_out for j in outs}
        return [i for i in range(len(w.signals)) if i < w.n_out or i in produced]
    slot = {s: i for i, s in enumerate(w.signals)}
    missing = [s for s in settings.record if s not in slot]
    if missing:
        raise UnknownVariableError(f"cannot record {missing}: signals are {', '.join(w.signals)}")
    return [slot[s] for s in settings.record]


def start_instance(plant: Plant, inst: Instance, settings: RunSettings) -> None:
    """Reset, set parameters and initial state, initialise."""
    inst.reset()
    inst.setup_experiment(start_time=settings.start_time, tolerance=settings.tolerance, stop_time=settings.stop_time)
    vrs, vals = [], []
    for name, value in settings.parameters.items():
        vrs.append(plant.variable(name).value_reference)
        vals.append(value)
    for role, value in settings.initial_state.items():
        if role not in plant.roles.initial_state:
            raise UnknownVariableError(
                f"no initial-state role {role!r}; the plant has: {', '.join(plant.roles.initial_state) or 'none'}"
            )
        vrs.append(plant.variable(plant.roles.initial_state[role]).value_reference)
        vals.append(value)
    if vrs:
        inst.set_real(vrs, vals)
    inst.enter_initialization_mode()
    inst.exit_initialization_mode()


class Master:
    """Runs one plant with a fixed set of blocks, as often as asked.

    Parameters
    ----------
    plant:
        The plant (or a path to its ``.fmu`` / ``.toml``).
    blocks:
        The blocks; their order does not matter (the master sorts them by their signals).
    """

    def __init__(self, plant: Plant | str, blocks: Sequence[Block] = ()):
        self._owns_plant = not isinstance(plant, Plant)
        self.plant = plant if isinstance(plant, Plant) else Plant(plant)
        self.blocks = list(blocks)
        self.wiring = wire(self.plant, self.blocks)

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
        try:
            start_instance(self.plant, inst, settings)
        except FMUError as exc:
            return self._result(Status.FMU_ERROR, t0, np.empty((0, len(rec_slots))), [], rec_slots, h,
                                f"initialization failed: {exc}", {}, wall0, tag)
        stepper = inst.stepper([vr for _, vr in w.plant_inputs], w.output_vrs)
        sig: list = [0.0] * len(w.signals)
        read_vrs = [vr for _, vr in w.param_reads]
        read_slots = [s for s, _ in w.param_reads]

        def refresh_params() -> None:
            if read_vrs:
                for s, v in zip(read_slots, inst.get_real(read_vrs)):
                    sig[s] = v

        refresh_params()
        last_param = [math.nan] * len(w.param_writes)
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
        rec_get = _getter(rec_slots)
        n_rec = n // dec + (1 if n % dec else 0) + 1
        rec = record_buffer(n_rec, len(rec_slots))
        times = np.empty(n_rec)
        r = 0
        n_out = w.n_out
        status, message, t = Status.OK, "", t0
        first = True

        try:
            y = stepper.read()
            for k in range(n + 1):
                t = t0 + k * h
                sig[0:n_out] = y
                s = sum(y)
                if s - s != 0 or (n_out and (max(y) > bound or min(y) < -bound)):
                    status = Status.DIVERGED
                    message = diverged_message(self.plant, t, y, bound)
                    break
                for b, outputs, derivatives, get_in, out_slots, xb, constrain in plan:
                    u = get_in(sig)
                    out = outputs(t, xb, u)
                    if first:
                        blocks[b]._check("outputs", out, blocks[b].outputs)
                    for j, v in zip(out_slots, out):
                        sig[j] = v
                    if derivatives is not None:
                        dx = derivatives(t, xb, u)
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
                first = False
                if k % dec == 0 or k == n:
                    times[r] = t
                    rec[r] = rec_get(sig)
                    r += 1
                if k == n:
                    break
                if w.param_writes:
                    changed = False
                    for i, (slot_, vr) in enumerate(w.param_writes):
                        v = sig[slot_]
                        if v != last_param[i]:
                            inst.set_real([vr], [v])
                            last_param[i] = v
                            changed = True
                    if changed:
                        refresh_params()
                u_plant = in_get(sig)
                s = sum(u_plant)
                if s - s != 0:
                    status = Status.DIVERGED
                    message = self._nonfinite_input_message(t, sig)
                    break
                y = stepper.step(t, h, u_plant)
                if deadline is not None and clock() > deadline:
                    status = Status.TIMEOUT
                    message = f"wall-clock limit of {limit} s reached at t = {t + h:.6g}"
                    t = t + h
                    break
        except FMUError as exc:
            status, message = Status.FMU_ERROR, f"at t = {t:.6g}: {exc}"
        except BlockContractError:
            raise  # a block that breaks its declaration is a configuration error, not a failing run
        except Exception as exc:  # one run's failure (ZeroDivisionError in a controller, ...) is its status
            status, message = Status.ERROR, error_message(t, exc)
        return self._result(status, t, rec[:r], times[:r], rec_slots, h, message, states, wall0, tag)

    def _result(self, status, t, rec, times, rec_slots, h, message, states, wall0, tag) -> Result:
        names = [self.wiring.signals[i] for i in rec_slots]
        data = pd.DataFrame(rec, columns=names)
        data.insert(0, "time", np.asarray(times, dtype=float))
        return Result(status=status, stop_time=float(t), data=data, message=message, step=h,
                      block_states={b: list(x) for b, x in states.items()}, wall_time=time.perf_counter() - wall0,
                      tag=tag)

    def _nonfinite_input_message(self, t: float, sig: list) -> str:
        bad = []
        for b, blk in enumerate(self.blocks):
            for name, j in zip(blk.outputs, self.wiring.block_out[b]):
                v = sig[j]
                if not math.isfinite(v):
                    bad.append(f"{blk.name} gave {name} = {v}")
        return f"non-finite plant input at t = {t:.6g}: {'; '.join(bad)}"

    def close(self) -> None:
        """Free the plant if this master opened it from a path (a shared :class:`Plant` stays open)."""
        if self._owns_plant:
            self.plant.close()

    def __enter__(self) -> "Master":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
