"""The lockstep batch master: N instances of one plant FMU stepped side by side.

Same semantics as :class:`pyco.master.Master`, run by run: each instance has its own blocks (one
NSGA-II individual each), parameters and initial state, and its own status, so one diverging
instance stops only itself (and a wall-clock limit is per instance: each is charged its share of
the batch's time). What changes is the cost: the N scalar blocks at each position are
stacked into one block computing on arrays of shape ``(N,)`` (:mod:`pyco.blocks.stack`), and the FMI
calls for all instances are made by one compiled call per step (:class:`pyco.fmi.BatchStepper`).

The order of checks within a step is the scalar master's, so both paths stop at the same row and
agree on every recorded value, bit for bit, with two exceptions a lockstep batch cannot avoid.
:func:`pyco.runners.base.execute_many` (every runner) re-runs those runs alone, so through a
runner a run's result is the scalar master's whatever its batch:

* **Non-finite block values.** On arrays a division by zero gives inf (or NaN) where the scalar
  master's float arithmetic raises ``ZeroDivisionError`` (status ``error``). The batch stops a run
  whose block state, plant input or any other float block output (a diagnostic the plant never
  sees included) becomes non-finite, as ``diverged`` with a message saying which kind
  ("a block state became non-finite", "non-finite plant input", "a block output became
  non-finite"); the runners re-run it alone.
* **The FMU ending the run between grid points** (``terminated`` at a time that is not exactly
  ``t0 + k h``). The scalar master adds one last row at that time, with the blocks evaluated there;
  in lockstep every instance shares one ``t``, so the batch stops the run at its last grid row (the
  block states as the scalar master leaves them: advanced by that row's Euler step) with
  ``stop_time`` the FMU's end time, one row short of the scalar result; the runners re-run it
  alone. Ending exactly on a grid point is recorded there, as in the scalar path, and the block
  states take no Euler step after that last row.
"""

from __future__ import annotations

import gc
import math
import time
from typing import Callable, Sequence

import numpy as np
import pandas as pd

from .blocks.base import Block
from .blocks.stack import stack_blocks
from .fmi import BatchStepper, FMUError
from .lockstep import AFTER, DONE
from .lockstep import plan as lockstep_plan
from .master import (RunSettings, WiringError, _getter, _plain, begin_instance, block_value_message,
                     check_sample_steps, diverged_message, record_slots, sized, typed_frame, wire, write_parameter)
from .variables import INEXACT_ADVICE, InexactIntegerError, VariableValueError
from .record import BatchRecord
from .plant import Plant
from .result import Result, Status

__all__ = ["BatchMaster"]

COMPILE_ALLOWANCE = 120.0  # s a first batch may spend compiling the lockstep loop before a watcher calls it hung


def _charge(charged: np.ndarray, alive: np.ndarray, since: float) -> float:
    """Share the wall time since ``since`` (a ``time.perf_counter`` reading) among the running
    instances; returns the new reading."""
    now = time.perf_counter()
    n = int(alive.sum())
    if n:
        charged[alive] += (now - since) / n
    return now


class BatchMaster:
    """Runs N closed loops of one plant in lockstep.

    Parameters
    ----------
    plant:
        The plant (its FMU is instantiated N times, once, and reused).
    blocks:
        One list of blocks per instance; position ``j`` of every list must hold blocks of the same
        kind (same class, signals and non-numeric settings), which are stacked into one.
    """

    def __init__(self, plant: Plant, blocks: Sequence[Sequence[Block]], recorded: Sequence[str] = ()):
        self.plant = plant
        self.n = len(blocks)
        if self.n == 0:
            raise ValueError("a batch needs at least one run")
        width = {len(b) for b in blocks}
        if len(width) != 1:
            raise ValueError("every run of a batch needs the same blocks")
        self.blocks = [stack_blocks([run[j] for run in blocks]) for j in range(width.pop())]
        self.wiring = wire(plant, self.blocks, recorded)

    def run(self, settings: Sequence[RunSettings], tags: Sequence[object] | None = None,
            compiled: bool | None = None, progress: Callable[..., None] | None = None,
            kernels: bool | None = None) -> list[Result]:
        """Run all instances; ``settings[i]`` may differ in parameters and initial state only.

        ``compiled`` chooses the C helper for the FMI calls (:class:`pyco.fmi.BatchStepper`);
        ``kernels`` the compiled lockstep loop (:mod:`pyco.lockstep`): None uses it when every block
        has a kernel (else ``self.lockstep_reason`` says why not), False never, True or refuse.
        ``progress`` (optional) is called after every lockstep step (after every stretch the
        compiled loop takes): a worker's sign of life (:class:`~pyco.runners.ProcessRunner` kills a
        batch that gives none for a run's limit); it is called with :data:`COMPILE_ALLOWANCE`
        seconds before the compiled loop is first compiled in this process.
        Each result's ``data`` views its own run's record (:mod:`pyco.record`): no copy, and a
        kept result keeps no other run's record alive.
        """
        # The cyclic garbage collector is paused for the batch (and restored as it was): the run
        # allocates no cycles of its own, and the full collections its results triggered walked the
        # whole process's objects, a tenth to a fifth of a batch's time (perf: gc_collect_main).
        enabled = gc.isenabled()
        gc.disable()
        try:
            return self._run(settings, tags, compiled, progress, kernels)
        finally:
            if enabled:
                gc.enable()

    def _run(self, settings, tags, compiled, progress, kernels) -> list[Result]:
        if len(settings) != self.n:
            raise ValueError(f"{len(settings)} settings for a batch of {self.n}")
        s0 = settings[0]
        for s in settings[1:]:
            if (s.stop_time, s.step, s.start_time, s.record, s.decimation, s.bound, s.wall_clock_limit, s.tolerance,
                    s.allow_out_of_range) != (
                    s0.stop_time, s0.step, s0.start_time, s0.record, s0.decimation, s0.bound, s0.wall_clock_limit,
                    s0.tolerance, s0.allow_out_of_range):
                raise ValueError("runs of a batch must share horizon, step, recording, bound and limits")
        tags = list(tags) if tags is not None else [None] * self.n
        n_steps = s0.n_steps()
        check_sample_steps(self.blocks, s0.step)
        w = self.wiring
        rec_slots = record_slots(w, s0)
        h, t0, bound, dec, limit = s0.step, s0.start_time, s0.bound, s0.decimation, s0.wall_clock_limit
        wall0 = time.perf_counter()
        N = self.n
        shape = (N,)

        status = [Status.OK] * N
        message = [""] * N
        stop_t = np.full(N, np.nan)
        rows = np.full(N, -1)  # recorded rows of each stopped instance

        insts = self.plant.instances(N)
        if progress is not None:
            progress()  # N instances loaded (the first lockstep step reports next)
        alive = np.ones(N, bool)
        states: dict[int, list] = {}
        frozen: dict[int, dict[int, list[float]]] = {}  # block states of each stopped instance, as it stopped
        stepper = BatchStepper(insts, [v for _, v in w.plant_inputs], w.outputs, compiled=compiled)
        n_out = w.n_out
        sig: list = [np.zeros(N, dtype=object) if k in ("str", "bytes") else np.zeros(N) for k in w.kinds]
        read_vars = [v for _, v in w.param_reads]
        read_float = all(v.kind == "float" for v in read_vars)

        def refresh_params(which: np.ndarray) -> None:
            if not w.param_reads:
                return
            vrs = [v.value_reference for v in read_vars]
            for i in np.nonzero(which)[0]:
                values = insts[i].get_real(vrs) if read_float else insts[i].get_values(read_vars)
                for (slot, _), v in zip(w.param_reads, values):
                    sig[slot][i] = v

        def init_failed(i: int, exc: FMUError) -> None:
            status[i], message[i], stop_t[i], rows[i] = Status.FMU_ERROR, f"initialization failed: {exc}", t0, 0
            frozen[i] = {}
            alive[i] = False

        def _batch_limit(exc: VariableValueError, t: float) -> None:
            if isinstance(exc, InexactIntegerError):  # the stacking's rounding, not the run's value: no status
                raise WiringError(block_value_message(self.blocks, w, exc, t).replace(
                    INEXACT_ADVICE, " (the batch stacks the blocks' numbers into float64 arrays, exact to 2**53 only: "
                    "run these runs alone, with Master, or a runner's batch_size=1)")) from None

        left_initializing = False  # an instance stopped in initialization mode: the next batch needs new ones

        def init_refused(i: int, exc: VariableValueError) -> None:
            nonlocal left_initializing
            _batch_limit(exc, t0)
            status[i], stop_t[i], rows[i] = Status.ERROR, t0, 0
            message[i] = block_value_message(self.blocks, w, exc, t0)
            frozen[i] = {}
            alive[i] = False
            left_initializing = True

        for i, (inst, s) in enumerate(zip(insts, settings)):
            try:
                begin_instance(self.plant, inst, s)
            except FMUError as exc:
                init_failed(i, exc)
        stepper.active[:] = alive
        last_param = [np.full(N, np.nan) for _ in w.param_writes]
        plan = []
        for b in w.order:
            blk = self.blocks[b]
            xb = None
            if blk.states:
                xb = [np.array(np.broadcast_to(np.asarray(v, float), (N,))) for v in blk.initial_state()]
                states[b] = xb
            constrain = blk._constrain if type(blk)._constrain is not Block._constrain else None
            plan.append((blk._outputs, blk._derivatives if blk.states else None, _getter(w.block_in[b]),
                         w.block_out[b], xb, constrain, blk))
        in_slots = [s for s, _ in w.plant_inputs]
        # inputs whose values are checked per run (a failing one fails that run, as in the scalar master):
        # declared min/max (with the type), then the type alone of Integer/Boolean/String/... inputs
        typed_in = [(c, v) for c, (_, v) in enumerate(w.plant_inputs) if v.kind != "float"]
        # float block outputs the plant-input check does not see (diagnostics, parameter writes, signals
        # between blocks): on arrays a division by zero there gives inf where the scalar path raises
        watch = w.unread_float_outputs
        if in_slots or w.param_writes:
            # in initialization mode, as the scalar master: the blocks once at t0, their plant inputs
            # and tunable parameters written
            with np.errstate(all="ignore"):
                Y0 = stepper.read()
                for j in range(n_out):
                    sig[j] = Y0[:, j]
                refresh_params(alive)
                for outputs, _, get_in, out_slots, xb, _, blk in plan:
                    for j, v in zip(out_slots, sized(blk, "outputs", outputs(t0, xb, get_in(sig)), out_slots)):
                        sig[j] = v if type(v) is np.ndarray and v.shape == shape else np.full(N, v, dtype=object if isinstance(v, (str, bytes)) else float)
                for c, slot in enumerate(in_slots):
                    stepper.u[:, c] = sig[slot]
                stepper.active[:] = alive & np.array([all(np.isfinite(x) for x in row if not isinstance(x, (str, bytes)))
                                                      for row in stepper.u[:, : len(in_slots)]])
                for c, var in typed_in:  # as the scalar master's write in initialization mode: the type only
                    for i in np.nonzero(stepper.active)[0]:
                        try:
                            var.coerce(_plain(stepper.u[i, c]), check_range=False)
                        except VariableValueError as exc:
                            init_refused(i, exc)
                stepper.active[:] &= alive
                if in_slots:
                    try:
                        stepper.write()
                    except FMUError:
                        pass  # the first step reports it, with the instance's log
                for p, (slot, var) in enumerate(w.param_writes):
                    v = sig[slot]
                    for i in np.nonzero(alive)[0]:
                        vi = _plain(v[i])
                        if isinstance(vi, float) and not math.isfinite(vi):
                            continue  # the loop's check of block outputs stops the run at its first step
                        try:
                            write_parameter(insts[i], var, vi, check_range=not s0.allow_out_of_range)
                        except VariableValueError as exc:
                            init_refused(i, exc)
                            continue
                        except FMUError as exc:  # as the scalar master: the initialization failed
                            init_failed(i, exc)
                            continue
                        try:
                            last_param[p][i] = vi  # not written again at the first step
                        except (TypeError, ValueError):
                            pass  # a String parameter: written again, to the same value
        for i, inst in enumerate(insts):
            if alive[i]:
                try:
                    inst.exit_initialization_mode()
                except FMUError as exc:
                    init_failed(i, exc)
        stepper.active[:] = alive
        refresh_params(alive)
        float_out = w.float_outputs
        all_float = len(float_out) == n_out
        ranged = [] if s0.allow_out_of_range else w.ranged_inputs
        ending = np.zeros(N, bool)  # the FMU ended the run at the next grid point: record it, then stop
        rewritten = np.zeros(N, bool)  # parameters written at this step: read back again after it
        n_rec = n_steps // dec + (1 if n_steps % dec else 0) + 1
        rec = BatchRecord(N, n_rec, 1 + len(rec_slots), dtype=w.record_dtype(rec_slots))  # per run: (rows, time + signals)
        charged = np.zeros(N)  # each instance's share of the wall clock: the limit is per run, not per batch
        last_clock = wall0
        times = np.empty(n_rec)
        r = 0
        fast, self.lockstep_reason = (None, "not asked for") if kernels is False else lockstep_plan(self.blocks, w, s0, stepper)
        if kernels and fast is None:
            raise RuntimeError(f"the compiled lockstep loop is not available: {self.lockstep_reason}")
        loop_types = fast.signature(alive, rec, times, rec_slots, n_steps, charged) if fast is not None else None
        if fast is not None and fast.needs_compile(loop_types):  # once per layout and process: seconds, not the runs' time
            if progress is not None:
                progress(COMPILE_ALLOWANCE)  # compiling ahead, with no step to report: not a hang
            fast.compile(loop_types)
            last_clock = time.perf_counter()
        resume, blocked = 0, -1  # the compiled loop has taken the steps before resume; step blocked is interpreted

        def stop(mask: np.ndarray, st: Status, t: float, text, row: int) -> None:
            for i in np.nonzero(mask & alive)[0]:
                status[i], stop_t[i], rows[i] = st, t, row
                message[i] = text(i) if callable(text) else text
                frozen[i] = {b: [float(x[i]) for x in xb] for b, xb in states.items()}
            alive[mask] = False

        def refuse(i: int, exc: VariableValueError, t: float) -> None:
            _batch_limit(exc, t)
            only = np.zeros(N, bool)
            only[i] = True
            stop(only, Status.ERROR, t, block_value_message(self.blocks, w, exc, t), r)

        with np.errstate(all="ignore"):
            Y = stepper.read()
            failed = alive & (stepper.status > 1)
            stop(failed, Status.FMU_ERROR, t0, lambda i: f"at t = {t0:.6g}: {stepper.error(i)}", 0)

            def after_step(k: int, t: float) -> bool:
                """The checks after step k's doStep (FMU failures, wall clock); True: nothing left to run."""
                nonlocal last_clock
                if stepper.failures:
                    failed = alive & (stepper.status > 1)
                    ended = failed & ~np.isnan(stepper.terminated)
                    if ended.any():
                        # exactly at the next grid point: recorded there (the scalar master's time), then stopped
                        on_grid = ended & (stepper.terminated == t0 + (k + 1) * h)
                        ending[on_grid] = True  # in place: the caller's array
                        # anywhere else: stopped at this row, with the FMU's end time when it got past this row
                        # (the scalar master adds a row there; see the class docstring)
                        between = ended & ~on_grid
                        stop(between, Status.TERMINATED, t, lambda i: str(stepper.error(i)), r)
                        stop_t[between] = np.where(stepper.terminated[between] > t, stepper.terminated[between], t)
                    stop(failed & ~ended, Status.FMU_ERROR, t, lambda i: f"at t = {t:.6g}: {stepper.error(i)}", r)
                if progress is not None:
                    progress()
                if limit is not None and (k & 7) == 0:  # every 8 lockstep steps: a few us, late by at most 7 steps
                    last_clock = _charge(charged, alive, last_clock)
                    over = alive & (charged > limit)
                    if over.any():
                        stop(over, Status.TIMEOUT, t + h, f"wall-clock limit of {limit} s reached at t = {t + h:.6g}", r)
                        if not alive.any():
                            return True
                return False

            for k in range(n_steps + 1):
                if k < resume:
                    continue
                t = t0 + k * h
                if fast is not None and k != blocked and alive.any() and not ending.any():
                    # a kernel of the user's against its block, here and at every return of the loop
                    # (KernelMismatch: the run's result would depend on its batch-mates)
                    fast.check_kernels(t, sig, states, alive)
                    if fast.clocked and limit is not None:  # the loop charges from its own start on
                        last_clock = _charge(charged, alive, last_clock)
                    k_at, r, phase = fast.advance(k, r, sig, states, alive, rec, times, rec_slots, n_steps, charged)
                    if fast.clocked:
                        # the loop charged up to its last clock reading (the same clock as perf_counter):
                        # the time since, up to 8 steps, is charged here (the loop never changes alive)
                        last_clock = _charge(charged, alive, fast.last_reading()) if limit is not None \
                            else time.perf_counter()
                    if progress is not None:
                        progress()
                    if phase == DONE:
                        break
                    if phase == AFTER:
                        resume = k_at + 1
                        if after_step(k_at, t0 + k_at * h):
                            break
                        continue
                    resume = blocked = k_at  # BEFORE: step k_at stops an instance; the interpreted loop runs it
                    if k_at > k:
                        continue
                for j in range(n_out):
                    sig[j] = Y[:, j]  # views: read within this step only (recording copies)
                Yf = Y[:, :n_out] if all_float else Y[:, float_out].astype(float)
                ok_rows = (np.abs(Yf) <= bound).all(axis=1)  # False for NaN too
                if not ok_rows[alive].all():
                    bad = alive & ~ok_rows
                    stop(bad, Status.DIVERGED, t, lambda i: diverged_message(self.plant, t, Y[i, :n_out], bound), r)
                hold = ending.any()  # the runs' last row: as the scalar master, no Euler step after it
                for outputs, derivatives, get_in, out_slots, xb, constrain, blk in plan:
                    u = get_in(sig)
                    out = sized(blk, "outputs", outputs(t, xb, u), out_slots)
                    for j, v in zip(out_slots, out):
                        sig[j] = v if type(v) is np.ndarray and v.shape == shape else np.full(N, v, dtype=object if isinstance(v, (str, bytes)) else float)
                    if derivatives is not None:
                        before = list(xb) if hold else None
                        dx = sized(blk, "state derivatives", derivatives(t, xb, u), xb)
                        for i, d in enumerate(dx):
                            xb[i] = xb[i] + h * d
                        if constrain is not None:
                            xb[:] = constrain(xb)
                        if hold:
                            xb[:] = [np.where(ending, x_old, x_new) for x_old, x_new in zip(before, xb)]
                        finite = np.isfinite(sum(xb))  # NaN or inf in any state shows in the sum
                        if not finite[alive].all():
                            bad = alive & ~finite
                            stop(bad, Status.DIVERGED, t, f"a block state became non-finite at t = {t:.6g}", r)
                if watch:
                    total = sig[watch[0]] - sig[watch[0]]
                    for j in watch[1:]:
                        total = total + (sig[j] - sig[j])  # 0 for finite values, NaN otherwise: cannot overflow
                    finite = np.isfinite(total.astype(float, copy=False))
                    if not finite[alive].all():
                        stop(alive & ~finite, Status.DIVERGED, t, f"a block output became non-finite at t = {t:.6g}", r)
                if k % dec == 0 or k == n_steps:
                    times[r] = t
                    rec.write(r, t, [sig[slot] for slot in rec_slots])
                    r += 1
                if ending.any():
                    stop(ending, Status.TERMINATED, t, lambda i: str(stepper.error(i)), r)
                    ending[:] = False
                if k == n_steps or not alive.any():
                    break
                for p, (slot, var) in enumerate(w.param_writes):
                    v = sig[slot]
                    changed = alive & (v != last_param[p])
                    if changed.any():
                        for i in np.nonzero(changed)[0]:
                            try:
                                write_parameter(insts[i], var, _plain(v[i]), check_range=not s0.allow_out_of_range)
                            except VariableValueError as exc:  # this run's value: this run's failure
                                refuse(i, exc, t)
                        last_param[p] = np.where(changed, v, last_param[p])
                        refresh_params(changed)
                        rewritten |= changed
                for c, slot in enumerate(in_slots):
                    stepper.u[:, c] = sig[slot]
                if stepper.u.dtype == object:
                    finite = np.array([all(np.isfinite(x) for x in row if not isinstance(x, (str, bytes)))
                                       for row in stepper.u[:, : len(in_slots)]], dtype=bool)
                else:
                    finite = np.isfinite(stepper.u[:, : len(in_slots)].sum(axis=1))
                if not finite[alive].all():
                    bad = alive & ~finite
                    stop(bad, Status.DIVERGED, t, lambda i: f"non-finite plant input at t = {t:.6g}", r)
                for checks, check_range in ((ranged, True), (typed_in, False)):  # the scalar master's order
                    for c, var in checks:
                        for i in np.nonzero(alive)[0]:
                            try:
                                var.coerce(_plain(stepper.u[i, c]), check_range=check_range)
                            except VariableValueError as exc:  # this run's value: this run's failure
                                refuse(i, exc, t)
                stepper.active[:] = alive
                Y = stepper.step(t, h)
                if after_step(k, t):
                    break
                if rewritten.any():
                    # read again after the step: a Model Exchange instance applies the writes only in
                    # event mode at the step's start, so what depends on them was stale until now
                    refresh_params(rewritten & alive & ~ending)  # not one the FMU ended (as the scalar master)
                    rewritten[:] = False
        if left_initializing or any(st in (Status.TERMINATED, Status.FMU_ERROR) for st in status):
            self.plant.discard_instances()  # a reset may not revive them: the next batch starts from new ones
        rec.flush(r)
        end_t = t0 + n_steps * h
        wall = time.perf_counter() - wall0
        names = [w.signals[i] for i in rec_slots]
        dtypes = [w.dtypes[j] for j in rec_slots]
        results = []
        plain = rec.stage.dtype != object and all(d == "float64" for d in dtypes)
        # the column index built once and copied per result: built from a list per result, pandas
        # infers the names' dtype each time, five times the cost of the frame itself; copied, since
        # an Index's name can be set, and one result's must not rename another's
        columns = pd.Index(["time", *names])
        for i in range(N):
            n_i = r if rows[i] < 0 else int(rows[i])
            if plain:
                # each run's own record, time in column 0: viewed, not copied (no transpose, no
                # column insert), and keeping this result keeps no other run's record alive; a run
                # that stopped early is copied, so that it does not keep its unused rows
                data = pd.DataFrame(rec.run(i, n_i), columns=columns.copy(), copy=n_i < n_rec)
            else:
                data = typed_frame(rec.run(i, n_i)[:, 1:], names, dtypes)
                data.insert(0, "time", times[:n_i].copy())
            results.append(Result(status=status[i], stop_time=float(end_t if status[i] is Status.OK else stop_t[i]),
                                  data=data, message=message[i], step=h,
                                  block_states=frozen[i] if i in frozen else {b: [float(x[i]) for x in xb] for b, xb in states.items()},
                                  wall_time=wall / N, tag=tags[i]))
        return results
