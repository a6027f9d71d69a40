"""Runs in local worker processes, each loading every plant FMU once.

Workers are managed here rather than by ``concurrent.futures``: a worker that dies (an FMU that
segfaults) breaks a ``ProcessPoolExecutor`` and every run in flight with it, whereas here only the
run it was executing fails (``fmu_error``, naming the signal) and a fresh worker takes its place.
The same goes for a worker that makes no progress for longer than its runs' wall-clock limit
plus a grace period (stuck in native code): it is killed and its run reported ``timeout``. A
worker reports progress through a shared clock reading, after every run and every lockstep step
of a batch, so a hung batch is caught within about one run's limit however many runs it holds. Workers ignore Ctrl-C (the parent stops them) and exit
on their own when the parent is gone. FMU objects never cross process boundaries: specifications
go in, results come out.
"""

from __future__ import annotations

import gc
import multiprocessing as mp
import os
import signal
import threading
import time
import traceback
from multiprocessing.connection import wait
from typing import Sequence

from ..heap import retain_freed_memory
from ..lockstep import KernelMismatch
from ..result import Result, Status
from .base import (DEFAULT_BATCH, PlantCache, Runner, RunnerClosed, RunSpec, execute_many, failed, progress_bar,
                   worker_chunks)

__all__ = ["ProcessRunner"]


def _watch_parent(parent: int, poll: float = 0.5) -> None:
    """Exit when the process that started this worker is gone (SIGKILL, SIGTERM: no clean-up ran).

    Runs in a thread: ctypes releases the GIL around FMI calls, so this works while the main
    thread is stuck in an FMU's native code.
    """
    ppid = os.getppid()
    while True:
        time.sleep(poll)
        try:
            os.kill(parent, 0)
        except ProcessLookupError:
            os._exit(1)
        except PermissionError:  # the pid was reused by someone else's process: ours is gone
            os._exit(1)
        if os.getppid() != ppid:  # re-parented: whoever started us (parent or forkserver) died
            os._exit(1)


def _worker(conn, parent: int, beat=None) -> None:
    # Ctrl-C reaches the whole process group; the parent decides what to do with its workers
    # (only a process's main thread may set handlers: a worker process runs this there)
    if beat is not None:
        beat.value = time.monotonic()  # started: a worker that dies with 0 here never got this far
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()
    retain_freed_memory()  # each batch's record reuses the last one's pages (pyco.heap)
    cache = PlantCache()
    last_full = time.monotonic()  # the last full collection of frozen objects (below)

    def progress(busy: float = 0.0) -> None:
        # busy: seconds of known, bounded work ahead without progress (compiling the lockstep loop)
        if beat is not None:
            beat.value = time.monotonic() + busy  # CLOCK_MONOTONIC: the parent reads the same clock

    try:
        while True:
            job = conn.recv()
            if job is None:
                break
            index, specs = job
            progress()  # received: the deadline counts from here, not from a worker still starting up
            try:
                conn.send((index, True, execute_many(specs, cache, progress=progress)))
            except Exception as exc:  # configuration errors travel back and are raised there
                conn.send((index, False, (exc, traceback.format_exc())))
            # What is alive between jobs (modules, the compiled loops, the plant cache) stays alive:
            # frozen, the garbage collector stops re-scanning it. Unfrozen, the full collections that
            # a batch's results trigger walked numba's and pandas' object graphs, about a fifth of a
            # worker's time (perf: gc_collect_main). Collected first, so no garbage is frozen; and
            # once a minute everything is unfrozen and collected in full, so a frozen object that
            # dies later in a cycle (an FMU instance the cache discards) is freed after all.
            if time.monotonic() - last_full > 60.0:
                gc.unfreeze()
                last_full = time.monotonic()
            gc.collect()
            gc.freeze()
    except (EOFError, OSError, KeyboardInterrupt):
        pass
    finally:
        cache.close()


class _Worker:
    def __init__(self, ctx):
        self.conn, child = ctx.Pipe()
        self.beat = ctx.Value("d", 0.0, lock=False)  # time.monotonic() of the worker's last progress
        self.process = ctx.Process(target=_worker, args=(child, os.getpid(), self.beat), daemon=True)
        self.process.start()
        child.close()
        self.job: tuple[int, ...] | None = None
        self.call: _Call | None = None  # whose job it is
        self.started = 0.0  # time.monotonic() when the job was sent
        self.limit: float | None = None  # the job's wall-clock limit per run (None: never counts as hung)

    def deadline(self, grace: float) -> float | None:
        """When the job counts as hung: its limit plus ``grace`` after its last progress (or its start)."""
        if self.limit is None:
            return None
        return max(self.started, self.beat.value) + self.limit + grace

    def kill(self) -> None:
        self.process.kill()
        self.process.join()
        self.conn.close()


class _Call:
    """One ``run`` call's share of the pool: its specifications, results, and chunks not yet sent."""

    def __init__(self, specs: Sequence[RunSpec], pending: list[tuple[int, ...]], bar):
        self.specs = specs
        self.results: list[Result | None] = [None] * len(specs)
        self.pending = pending  # a stack: the next chunk to send is the last
        self.in_flight = 0  # chunks on workers now
        self.error: tuple[Exception, str] | None = None  # the first exception raised in a worker
        self.failure: BaseException | None = None  # one raised here on its behalf (a spec not picklable)
        self.closed = False  # the runner was closed under it
        self.bar = bar

    def done(self) -> bool:
        return self.closed or (self.in_flight == 0 and (not self.pending or self.error is not None
                                                        or self.failure is not None))

    def fail(self, exc: BaseException) -> None:
        """Its own failure (raised in its caller's thread): no more of its chunks are sent."""
        self.failure = exc
        self.pending.clear()


def _job_limit(specs: Sequence[RunSpec]) -> float | None:
    """The longest a job may go without progress: its runs' largest wall-clock limit (``None``: no limit).

    The worker reports progress after each run and each lockstep step of a batch (one step of every
    instance), so a healthy job reports within one run's limit however many runs it holds; past it
    (plus the grace) something is stuck where no check can run (native code).
    """
    limits = [s.settings.wall_clock_limit for s in specs]
    if not limits or any(lim is None for lim in limits):
        return None
    return max(limits)


def _death(exitcode: int | None) -> str:
    if exitcode is not None and exitcode < 0:
        try:
            return f"killed by {signal.Signals(-exitcode).name}"
        except ValueError:
            return f"killed by signal {-exitcode}"
    return f"exited with code {exitcode}"


class ProcessRunner(Runner):
    """Parallel runs on this machine, each worker a separate process (the runner to use where a
    crashing or hanging FMU must not take the study down).

    A run whose worker dies fails alone (``fmu_error``); a run with a ``wall_clock_limit`` whose
    worker makes no progress (no run finished, no lockstep step of its batch) for the limit plus
    ``grace`` (an FMU stuck in native code, where the master's own check cannot run) is killed with
    its worker and reported ``timeout`` (a batch is first split into runs one by one, to find it); a fresh
    worker takes the place of either. Workers exit when this process exits, however it exits.

    Parameters
    ----------
    workers:
        Number of worker processes (default: the number of CPUs).
    start_method:
        multiprocessing start method; ``forkserver`` keeps workers free of the parent's threads
        and loaded FMU libraries (so, as with any non-fork start method, a script that creates
        a ProcessRunner needs the ``if __name__ == "__main__":`` guard).
    batch_size:
        Largest lockstep chunk sent to one worker.
    grace:
        Seconds beyond the runs' wall-clock limits before a silent worker is killed (it covers
        loading the plant and the master's own last step).

    ``run`` may be called from several threads at once (``concurrent``): the calls share the
    workers, each call's chunks sent in the order the calls came, so while one caller works on
    its results (an optimiser choosing its next generation) the workers run another's.
    """

    concurrent = True

    def __init__(self, workers: int | None = None, start_method: str = "forkserver", batch_size: int = DEFAULT_BATCH,
                 grace: float = 10.0):
        self.n_workers = max(1, workers or os.cpu_count() or 1)
        self.batch_size = batch_size
        self.grace = grace
        self._ctx = mp.get_context(start_method)
        self._workers: list[_Worker] = []
        # Calls from several threads share the workers (Runner.concurrent): their state is guarded
        # by one lock; one thread at a time pumps for all, and a pipe wakes it when a call arrives.
        self._cond = threading.Condition()
        self._calls: list[_Call] = []
        self._pumping = False
        self._wake: tuple[int, int] | None = None

    def run(self, specs: Sequence[RunSpec], progress: bool | None = None) -> list[Result]:
        # Alone, a call is cut into a chunk per worker at least; beside other callers' calls, into
        # its share of the workers: the others keep the rest busy, and a larger batch costs less per
        # run (a run's result does not depend on its batch-mates). Cut outside the lock: a look at
        # the calls in flight is enough for a share.
        share = max(1, self.n_workers // (1 + len(self._calls)))
        pending = [tuple(c) for c in worker_chunks(specs, self.batch_size, share)][::-1]
        with progress_bar(len(specs), progress, f"runs ({self.n_workers} processes)") as bar, self._cond:
            call = _Call(specs, pending, bar)
            self._calls.append(call)
            self._poke()  # a pump waiting on busy workers dispatches this call's chunks to idle ones
            try:
                while not call.done():
                    if self._pumping:  # another caller's thread pumps for every call
                        self._cond.wait()
                    else:
                        self._pump(call)
            finally:
                self._calls.remove(call)
        if call.failure is not None and not call.closed:
            raise call.failure
        if call.closed:
            raise RunnerClosed("the ProcessRunner was closed or cancelled while this run() call waited: "
                               "its runs have no results")
        if call.error is not None:
            exc, tb = call.error
            # raised as itself, so a caller handles it by its kind (the command line: one line, exit 2
            # for a configuration error), with the worker's traceback as a note for a reader of tracebacks
            if not isinstance(exc, KernelMismatch):  # its message says all (the traceback shows pyco's code)
                exc.add_note(f"raised in a ProcessRunner worker:\n{tb}")
            raise exc
        return call.results  # type: ignore[return-value]

    def _ensure(self) -> None:
        # a worker with a job is left to the pump, which learns from its sentinel how it died
        self._workers = [w for w in self._workers if w.job is not None or w.process.is_alive()]
        while len(self._workers) < self.n_workers:
            self._workers.append(_Worker(self._ctx))

    def _poke(self) -> None:
        if self._wake is not None:
            try:
                os.write(self._wake[1], b"x")
            except BlockingIOError:  # full: the pump wakes anyway
                pass

    def _dispatch(self, w: _Worker) -> bool:
        """Send ``w`` the next chunk of the oldest call with chunks left; False if ``w`` turned out dead.

        The worker is marked busy only once the chunk is sent: a chunk that cannot be pickled is
        its call's failure (raised in that caller's thread, the call's other chunks dropped), and
        a pipe broken by a worker that died idle leaves the chunk to the next worker.
        """
        for call in self._calls:
            if call.pending and call.error is None and call.failure is None and not call.closed:
                chunk = call.pending[-1]
                job_specs = [call.specs[i] for i in chunk]
                try:
                    w.conn.send((chunk, job_specs))
                except OSError:  # BrokenPipeError: the worker died while idle
                    w.kill()
                    return False
                except Exception as exc:  # noqa: BLE001 - not picklable, say: that call's own error
                    call.fail(exc)
                    self._cond.notify_all()
                    continue
                call.pending.pop()
                w.job, w.call = chunk, call
                w.limit = _job_limit(job_specs)
                w.started = time.monotonic()
                call.in_flight += 1
                return True
        return True

    def _replace(self, w: _Worker) -> None:
        self._workers.remove(w)
        self._workers.append(_Worker(self._ctx))

    def _finish(self, w: _Worker) -> None:
        call = w.call
        w.job, w.call = None, None
        call.in_flight -= 1
        if call.done():
            self._cond.notify_all()  # its caller may be waiting while this thread pumps

    def _lost(self, w: _Worker, why, status: Status = Status.FMU_ERROR) -> None:
        """``w``'s job will not come back (hung, died): a batch is split to run its runs one by one
        and find the culprit, a single run fails with ``why(spec)``; a fresh worker takes its place."""
        call, job = w.call, w.job
        if len(job) > 1:
            call.pending.extend((i,) for i in reversed(job))
        else:
            call.results[job[0]] = failed(call.specs[job[0]], why(call.specs[job[0]]), status)
            call.bar.update()
        self._finish(w)
        self._replace(w)

    def _pump(self, mine: _Call) -> None:
        """Drive every call's chunks through the workers until ``mine`` is done (called with the lock held).

        One thread at a time pumps: it sends any call's chunks to idle workers and takes in any
        worker's results, and the lock is released only while it waits for the workers, so other
        threads can add their calls (and poke it awake) meanwhile. When its own call is done it
        stops, and a thread whose call is not done yet takes over.
        """
        self._pumping = True
        try:
            if self._wake is None:
                self._wake = os.pipe()
                os.set_blocking(self._wake[1], False)  # a full pipe already wakes the pump: never block on it
            refused = 0  # chunks bounced off dead idle workers in a row
            while not mine.done():
                self._ensure()
                if not all([self._dispatch(w) for w in list(self._workers) if w.job is None]):
                    refused += 1
                    if refused > 2 * self.n_workers:  # fresh workers die before taking work: say so
                        for call in self._calls:
                            if call.failure is None and not call.done():
                                call.fail(RuntimeError("ProcessRunner: its worker processes die before they take "
                                                       "any work"))
                        self._cond.notify_all()
                    continue  # replace the dead one and send again before waiting
                refused = 0
                if mine.done():  # its last chunk could not be sent (its failure): nothing to wait for
                    continue
                busy = [w for w in self._workers if w.job is not None]
                if not busy:  # a call not done has chunks out or to send: waiting now would never end
                    raise RuntimeError("ProcessRunner: a call has runs left but no worker is running any (a bug)")
                deadlines = [d for d in (w.deadline(self.grace) for w in busy) if d is not None]
                timeout = max(0.0, min(deadlines) - time.monotonic()) if deadlines else None
                try:
                    self._cond.release()
                    ready = wait([w.conn for w in busy] + [w.process.sentinel for w in busy] + [self._wake[0]], timeout)
                finally:
                    # (re)acquired whatever happened, and only once: Ctrl-C may land on either side of release()
                    if not self._cond._is_owned():
                        self._cond.acquire()
                if self._wake[0] in ready:
                    os.read(self._wake[0], 4096)
                if mine.closed:
                    return
                now = time.monotonic()
                for w in busy:
                    if w.job is None:
                        continue
                    call, job = w.call, w.job
                    deadline = w.deadline(self.grace)
                    if w.conn not in ready and w.process.sentinel not in ready and deadline is not None \
                            and now >= deadline:
                        w.kill()  # stuck where no check runs (native code): the limit holds anyway
                        self._lost(w, lambda spec: f"wall-clock limit of {spec.settings.wall_clock_limit} s reached: "
                                                   f"the worker made no progress for "
                                                   f"{spec.settings.wall_clock_limit + self.grace:g} s and was killed",
                                   Status.TIMEOUT)
                        continue
                    if w.conn in ready:
                        try:
                            index, ok, payload = w.conn.recv()
                            if index != job:
                                raise RuntimeError(f"a worker answered for runs {index}, not for its job {job}")
                        except (EOFError, OSError):  # the worker is gone: its sentinel says how
                            ready.append(w.process.sentinel)
                        except Exception as exc:  # noqa: BLE001 - unreadable results: that call's failure
                            w.kill()
                            call.fail(RuntimeError(f"the results of runs {list(job)} could not be read from their "
                                                   f"worker: {exc!r}"))
                            self._finish(w)
                            self._replace(w)
                            continue
                        else:
                            if ok:
                                for i, res in zip(job, payload):
                                    call.results[i] = res
                            elif call.error is None:
                                call.error = payload
                            call.bar.update(len(job))
                            self._finish(w)
                            continue
                    if w.process.sentinel in ready:
                        w.process.join()
                        death = _death(w.process.exitcode)
                        if w.beat.value == 0.0:
                            # it died before pyco's worker code ran (multiprocessing re-imports the
                            # main script in each worker): not the run's fault, nor the FMU's
                            w.conn.close()
                            call.fail(RuntimeError(
                                f"ProcessRunner: a worker process {death} before it started; in a script, create the "
                                "runner and run under `if __name__ == \"__main__\":` (each worker imports the script "
                                "again), and see the worker's own error above"))
                            self._finish(w)
                            self._replace(w)
                            continue
                        self._lost(w, lambda spec: f"the worker process running this run died ({death})")
            for w in self._workers:  # before handing over: no worker idles while another call waits
                if w.job is None and w.process.is_alive():
                    self._dispatch(w)
        finally:
            self._pumping = False
            self._cond.notify_all()  # another caller may take over the pumping

    def cancel(self) -> None:
        """Make every ``run`` call now waiting (in other threads) raise :class:`RunnerClosed` at once.

        Their chunks already on workers finish there and are dropped; the runner stays usable.
        """
        with self._cond:
            for call in self._calls:
                call.closed = True
            self._poke()
            self._cond.notify_all()

    def close(self) -> None:
        """Stop the workers: idle ones are asked to exit, busy ones (an interrupted batch) killed.

        A ``run`` call still waiting in another thread raises :class:`RunnerClosed` (its runs are
        not reported as failed: they were not run). The runner can be used again afterwards.
        """
        self.cancel()
        with self._cond:
            while self._pumping:  # the pumping thread lets go of the workers before they are killed
                self._cond.wait()
            for call in self._calls:  # and calls that came meanwhile are cut short too
                call.closed = True
            self._cond.notify_all()
            for w in self._workers:
                if w.job is not None:
                    w.process.kill()
                    continue
                try:
                    w.conn.send(None)
                except (BrokenPipeError, OSError):
                    pass
            for w in self._workers:
                w.process.join(timeout=5)
                if w.process.is_alive():
                    w.process.kill()
                    w.process.join()
            self._workers = []
            if self._wake is not None:
                for fd in self._wake:
                    os.close(fd)
                self._wake = None
