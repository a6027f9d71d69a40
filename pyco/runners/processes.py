"""Runs in local worker processes, each loading every plant FMU once.

Workers are managed here rather than by ``concurrent.futures``: a worker that dies (an FMU that
segfaults) breaks a ``ProcessPoolExecutor`` and every run in flight with it, whereas here only the
run it was executing fails (``fmu_error``, naming the signal) and a fresh worker takes its place.
FMU objects never cross process boundaries: specifications go in, results come out.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import traceback
from multiprocessing.connection import wait
from typing import Sequence

from ..result import Result
from .base import DEFAULT_BATCH, PlantCache, Runner, RunSpec, execute_many, failed, progress_bar, worker_chunks

__all__ = ["ProcessRunner"]


def _worker(conn) -> None:
    cache = PlantCache()
    try:
        while True:
            job = conn.recv()
            if job is None:
                break
            index, specs = job
            try:
                conn.send((index, True, execute_many(specs, cache)))
            except Exception as exc:  # configuration errors travel back and are raised there
                conn.send((index, False, (exc, traceback.format_exc())))
    except (EOFError, OSError, KeyboardInterrupt):
        pass
    finally:
        cache.close()


class _Worker:
    def __init__(self, ctx):
        self.conn, child = ctx.Pipe()
        self.process = ctx.Process(target=_worker, args=(child,), daemon=True)
        self.process.start()
        child.close()
        self.job: tuple[int, ...] | None = None


def _death(exitcode: int | None) -> str:
    if exitcode is not None and exitcode < 0:
        try:
            return f"killed by {signal.Signals(-exitcode).name}"
        except ValueError:
            return f"killed by signal {-exitcode}"
    return f"exited with code {exitcode}"


class ProcessRunner(Runner):
    """Parallel runs on this machine.

    Parameters
    ----------
    workers:
        Number of worker processes (default: the number of CPUs).
    start_method:
        multiprocessing start method; ``forkserver`` keeps workers free of the parent's threads
        and loaded FMU libraries (so, as with any non-fork start method, a script that creates
        a ProcessRunner needs the ``if __name__ == "__main__":`` guard).
    """

    def __init__(self, workers: int | None = None, start_method: str = "forkserver", batch_size: int = DEFAULT_BATCH):
        self.n_workers = max(1, workers or os.cpu_count() or 1)
        self.batch_size = batch_size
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
                    w.conn.send((w.job, [specs[i] for i in w.job]))

            for w in self._workers:
                dispatch(w)
            while any(w.job is not None for w in self._workers):
                busy = [w for w in self._workers if w.job is not None]
                ready = wait([w.conn for w in busy] + [w.process.sentinel for w in busy])
                for w in busy:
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
                        self._workers.remove(w)
                        fresh = _Worker(self._ctx)
                        self._workers.append(fresh)
                        dispatch(fresh)
        if error is not None:
            exc, tb = error
            raise RuntimeError(f"a run failed with an exception in its worker:\n{tb}") from exc
        return results  # type: ignore[return-value]

    def close(self) -> None:
        for w in self._workers:
            try:
                w.conn.send(None)
            except (BrokenPipeError, OSError):
                pass
        for w in self._workers:
            w.process.join(timeout=5)
            if w.process.is_alive():
                w.process.kill()
        self._workers = []
