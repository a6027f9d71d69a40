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
from ..result import Result, Status
from .base import DEFAULT_BATCH, PlantCache, Runner, RunSpec, execute_many, failed, progress_bar, worker_chunks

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
    """

    def __init__(self, workers: int | None = None, start_method: str = "forkserver", batch_size: int = DEFAULT_BATCH,
                 grace: float = 10.0):
        self.n_workers = max(1, workers or os.cpu_count() or 1)
        self.batch_size = batch_size
        self.grace = grace
        self._ctx = mp.get_context(start_method)
        self._workers: list[_Worker] = []

    def _ensure(self) -> None:
        self._workers = [w for w in self._workers if w.process.is_alive()]
        while len(self._workers) < self.n_workers:
            self._workers.append(_Worker(self._ctx))

    def run(self, specs: Sequence[RunSpec], progress: bool | None = None) -> list[Result]:
        self._ensure()
        results: list[Result | None] = [None] * len(specs)
        pending = [tuple(c) for c in worker_chunks(specs, self.batch_size, self.n_workers)][::-1]
        error: tuple[Exception, str] | None = None
        with progress_bar(len(specs), progress, f"runs ({self.n_workers} processes)") as bar:
            def dispatch(w: _Worker) -> None:
                if pending and error is None:
                    w.job = pending.pop()
                    job_specs = [specs[i] for i in w.job]
                    w.limit = _job_limit(job_specs)
                    w.started = time.monotonic()
                    w.conn.send((w.job, job_specs))

            def replace_worker(w: _Worker) -> None:
                self._workers.remove(w)
                fresh = _Worker(self._ctx)
                self._workers.append(fresh)
                dispatch(fresh)

            for w in self._workers:
                dispatch(w)
            while any(w.job is not None for w in self._workers):
                busy = [w for w in self._workers if w.job is not None]
                deadlines = [d for d in (w.deadline(self.grace) for w in busy) if d is not None]
                timeout = max(0.0, min(deadlines) - time.monotonic()) if deadlines else None
                ready = wait([w.conn for w in busy] + [w.process.sentinel for w in busy], timeout)
                now = time.monotonic()
                for w in busy:
                    deadline = w.deadline(self.grace)
                    if w.conn not in ready and w.process.sentinel not in ready and deadline is not None \
                            and now >= deadline:
                        w.kill()  # stuck where no check runs (native code): the limit holds anyway
                        job = w.job
                        if len(job) > 1:  # which run hung? run them one by one
                            pending.extend((i,) for i in reversed(job))
                        else:
                            lim = specs[job[0]].settings.wall_clock_limit
                            results[job[0]] = failed(
                                specs[job[0]], f"wall-clock limit of {lim} s reached: the worker made no progress for "
                                               f"{lim + self.grace:g} s and was killed", Status.TIMEOUT)
                            bar.update()
                        replace_worker(w)
                        continue
                    if w.conn in ready:
                        try:
                            job, ok, payload = w.conn.recv()
                        except (EOFError, OSError):  # the worker is gone: its sentinel says how
                            ready.append(w.process.sentinel)
                        else:
                            w.job = None
                            if ok:
                                for i, res in zip(job, payload):
                                    results[i] = res
                            elif error is None:
                                error = payload
                            bar.update(len(job))
                            dispatch(w)
                            continue
                    if w.process.sentinel in ready and w.job is not None:
                        w.process.join()
                        job = w.job
                        if len(job) > 1:  # which run killed it? run them one by one
                            pending.extend((i,) for i in reversed(job))
                        else:
                            results[job[0]] = failed(
                                specs[job[0]], f"the worker process running this run died ({_death(w.process.exitcode)})"
                            )
                            bar.update()
                        replace_worker(w)
        if error is not None:
            exc, tb = error
            raise RuntimeError(f"a run failed with an exception in its worker:\n{tb}") from exc
        return results  # type: ignore[return-value]

    def close(self) -> None:
        """Stop the workers: idle ones are asked to exit, busy ones (an interrupted batch) killed."""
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
