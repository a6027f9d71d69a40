"""Runs on a Dask cluster (``dask.distributed``): point pyco at a scheduler and go wide.

The plant's files (FMU and role TOML) travel inside each task (one task per lockstep chunk of runs)
and are unpacked into each worker's private cache keyed by their hash (and verified against it
before use), so workers need no shared filesystem and trust nothing already on their disk.
Each worker opens each plant once and keeps it for later batches.  A run whose worker dies is
retried by Dask on another worker up to ``distributed.scheduler.allowed-failures`` times, then
once more alone (Dask also blames the runs that were queued on the dying worker); if it kills its
worker again it fails alone (``fmu_error``) and the batch goes on. ``run`` may be called from
several threads at once (one client serves them all); ``cancel()`` from another thread makes a
waiting call cancel its tasks and raise ``RunnerClosed`` at once.
"""

from __future__ import annotations

import hashlib
import os
import queue
import tempfile
import threading
import time
from dataclasses import replace
from pathlib import Path
from typing import Sequence

from ..result import Result
from .base import (DEFAULT_BATCH, PlantCache, Runner, RunnerClosed, RunSpec, execute_many, failed, progress_bar,
                   worker_chunks)

__all__ = ["DaskRunner"]


# how Dask reports a run lost with its worker: killed itself, or its scattered inputs gone
_LOST = ("KilledWorker", "FutureCancelledError", "FuturesCancelledError", "CancelledError")


def _plant_files(path: Path) -> dict[str, bytes]:
    """The files that make up a plant: the FMU and, if any, its role TOML."""
    path = Path(path).resolve()
    if path.suffix == ".toml":
        from ..plant import PlantRoles

        _, fmu = PlantRoles.from_toml(path)
        fmu = fmu or path.with_suffix(".fmu")
        return {path.name: path.read_bytes(), fmu.name: Path(fmu).resolve().read_bytes()}
    files = {path.name: path.read_bytes()}
    toml = path.with_suffix(".toml")
    if toml.exists():
        files[toml.name] = toml.read_bytes()
    return files


def _materialise(digest: str, files: dict[str, bytes]) -> Path:
    """The plant's files in this worker's private cache, each verified against its hash.

    The folder is the user's own (mode 0700, :func:`pyco.fmi.private_cache_dir`), not a predictable
    path in the shared temp directory, and a file whose content does not hash to what the client
    sent (planted, truncated, from another version) is replaced before anything loads it.
    """
    from ..fmi import private_cache_dir

    folder = private_cache_dir("dask", digest)
    for name, data in files.items():
        target = folder / name
        want = hashlib.sha256(data).hexdigest()
        if target.is_file() and not target.is_symlink() and hashlib.sha256(target.read_bytes()).hexdigest() == want:
            continue
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{name}.", suffix=".part")
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, target)
    return folder


def _run_on_worker(specs: list[RunSpec], entry: str, digest: str, files: dict[str, bytes]) -> list[Result]:
    from distributed import get_worker

    worker = get_worker()
    cache: PlantCache = getattr(worker, "_pyco_plants", None) or PlantCache()
    worker._pyco_plants = cache
    folder = _materialise(digest, files)
    return execute_many([replace(spec, plant=str(folder / entry)) for spec in specs], cache)


class _Call:
    """One ``run`` call: its finished futures arrive in ``done``; ``stop`` is set by ``cancel()``."""

    def __init__(self):
        self.stop = threading.Event()
        self.done: queue.Queue = queue.Queue()


class DaskRunner(Runner):
    """Parallel runs on a Dask cluster.

    Parameters
    ----------
    address:
        The scheduler's address (``tcp://host:8786``); ignored when ``client`` is given.
    client:
        An existing ``distributed.Client`` (e.g. on a ``LocalCluster``).
    retry_timeout:
        Seconds to wait for the lone re-run of a run whose worker died before giving it up.
    batch_size:
        Largest lockstep chunk sent to one worker as one task.
    """

    concurrent = True  # a distributed.Client may be used from several threads; cancel() cuts calls short

    _POLL = 0.25  # s: the longest a call waits without looking at its deadline

    def __init__(self, address: str | None = None, client=None, retry_timeout: float = 300.0,
                 batch_size: int = DEFAULT_BATCH):
        self.retry_timeout = retry_timeout
        self.batch_size = batch_size
        from distributed import Client

        if client is None and address is None:
            raise ValueError("DaskRunner needs a scheduler address or a client")
        self._own = client is None
        self.client = client if client is not None else Client(address)
        self._lock = threading.Lock()
        self._calls: set[_Call] = set()  # the run() calls in progress

    def cancel(self) -> None:
        """Make every ``run`` call now waiting (in other threads) raise :class:`RunnerClosed` at once,
        its tasks cancelled on the cluster."""
        with self._lock:
            for call in self._calls:
                call.stop.set()
                call.done.put(None)  # wakes it

    def _next_done(self, call: _Call, deadline: float | None = None):
        """The call's next finished future (None once ``deadline`` passed); RunnerClosed on cancel()."""
        while True:
            if call.stop.is_set():
                raise RunnerClosed("the DaskRunner was cancelled while this run() call waited: its runs have no "
                                   "results")
            timeout = self._POLL if deadline is None else max(0.0, min(self._POLL, deadline - time.monotonic()))
            try:
                fut = call.done.get(timeout=timeout)
            except queue.Empty:
                if deadline is not None and time.monotonic() >= deadline:
                    return None
                continue
            if fut is not None:  # (None: cancel()'s wake-up, seen at the top)
                return fut

    def run(self, specs: Sequence[RunSpec], progress: bool | None = None) -> list[Result]:
        call = _Call()
        with self._lock:
            self._calls.add(call)
        try:
            return self._run(specs, progress, call)
        finally:
            with self._lock:
                self._calls.discard(call)

    def _run(self, specs: Sequence[RunSpec], progress: bool | None, call: _Call) -> list[Result]:
        blobs = {}
        for spec in specs:
            key = str(Path(spec.plant).resolve())
            if key not in blobs:
                files = _plant_files(Path(key))
                digest = hashlib.sha256(b"".join(hashlib.sha256(files[n]).digest() for n in sorted(files))).hexdigest()
                blobs[key] = (Path(key).name, digest, files)
        submitted = []

        def submit(idx: Sequence[int]):
            entry, digest, files = blobs[str(Path(specs[idx[0]].plant).resolve())]
            fut = self.client.submit(_run_on_worker, [specs[i] for i in idx], entry, digest, files, pure=False)
            # finished, failed or cancelled, it lands in the call's queue (a thread of Dask's calls this):
            # waiting on a queue costs nothing per pending task, unlike distributed.wait in a poll loop
            fut.add_done_callback(call.done.put)
            submitted.append(fut)
            return fut

        # one task per lockstep chunk; the plant's files travel inside the task (no scatter: its
        # copies die with their workers, and broadcasting was seen to hang under load)
        n_workers = max(1, len(self.client.scheduler_info().get("workers", {})))
        jobs = {}
        results: list[Result | None] = [None] * len(specs)
        lost: list[int] = []
        try:
            for idx in worker_chunks(specs, self.batch_size, n_workers):
                jobs[submit(idx).key] = idx
            with progress_bar(len(specs), progress, "runs (dask)") as bar:
                for _ in range(len(jobs)):
                    fut = self._next_done(call)
                    idx = jobs[fut.key]
                    try:
                        for i, res in zip(idx, fut.result()):
                            results[i] = res
                        bar.update(len(idx))
                    except Exception as exc:
                        if type(exc).__name__ not in _LOST:
                            raise
                        lost.extend(idx)
                # Dask counts a worker's death against every task it held, so innocent runs can be
                # lost beside the culprit: run each of them again, alone; a run that kills its worker
                # again is the one that fails.
                for i in sorted(lost):
                    fut = submit([i])
                    try:
                        if self._next_done(call, time.monotonic() + self.retry_timeout) is None:
                            raise TimeoutError(f"no answer in {self.retry_timeout:g} s")
                        results[i] = fut.result()[0]
                    except RunnerClosed:
                        raise
                    except Exception as exc:
                        if type(exc).__name__ not in (*_LOST, "TimeoutError"):
                            raise
                        results[i] = failed(specs[i], f"the Dask worker running this run died: {exc}")
                    bar.update()
        except BaseException:  # cancelled, interrupted or failed: nothing of this call goes on running
            self.client.cancel([f for f in submitted if not f.done()])
            raise
        return results  # type: ignore[return-value]

    def close(self) -> None:
        self.cancel()  # a call waiting in another thread raises RunnerClosed, not the client's errors
        if self._own:
            self.client.close()
