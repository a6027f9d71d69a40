"""Runs on a Dask cluster (``dask.distributed``): point pyco at a scheduler and go wide.

The plant's files (FMU and role TOML) travel inside each task (one task per lockstep chunk of runs)
and are unpacked into each worker's private cache keyed by their hash (and verified against it
before use), so workers need no shared filesystem and trust nothing already on their disk.
Each worker opens each plant once and keeps it for later batches.  A run whose worker dies is
retried by Dask on another worker up to ``distributed.scheduler.allowed-failures`` times, then
once more alone (Dask also blames the runs that were queued on the dying worker); if it kills its
worker again it fails alone (``fmu_error``) and the batch goes on.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import Sequence

from ..result import Result
from .base import DEFAULT_BATCH, PlantCache, Runner, RunSpec, execute_many, failed, progress_bar, worker_chunks

__all__ = ["DaskRunner"]


# how Dask reports a run lost with its worker: killed itself, or its scattered inputs gone
_LOST = ("KilledWorker", "FutureCancelledError", "CancelledError")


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

    # A distributed.Client may be used from several threads, but a run() here cannot yet be cut
    # short from another thread (cancel() would have to wake as_completed): until it can, searches
    # take turns on Dask (run_together) so that Ctrl-C stops a study at once.
    concurrent = False

    def __init__(self, address: str | None = None, client=None, retry_timeout: float = 300.0,
                 batch_size: int = DEFAULT_BATCH):
        self.retry_timeout = retry_timeout
        self.batch_size = batch_size
        from distributed import Client

        if client is None and address is None:
            raise ValueError("DaskRunner needs a scheduler address or a client")
        self._own = client is None
        self.client = client if client is not None else Client(address)

    def run(self, specs: Sequence[RunSpec], progress: bool | None = None) -> list[Result]:
        from distributed import as_completed

        blobs = {}
        for spec in specs:
            key = str(Path(spec.plant).resolve())
            if key not in blobs:
                files = _plant_files(Path(key))
                digest = hashlib.sha256(b"".join(hashlib.sha256(files[n]).digest() for n in sorted(files))).hexdigest()
                blobs[key] = (Path(key).name, digest, files)

        def submit(idx: Sequence[int]):
            entry, digest, files = blobs[str(Path(specs[idx[0]].plant).resolve())]
            return self.client.submit(_run_on_worker, [specs[i] for i in idx], entry, digest, files, pure=False)

        # one task per lockstep chunk; the plant's files travel inside the task (no scatter: its
        # copies die with their workers, and broadcasting was seen to hang under load)
        n_workers = max(1, len(self.client.scheduler_info().get("workers", {})))
        jobs, futures = {}, {}
        for idx in worker_chunks(specs, self.batch_size, n_workers):
            fut = submit(idx)
            jobs[fut.key], futures[fut.key] = idx, fut
        results: list[Result | None] = [None] * len(specs)
        lost: list[int] = []
        with progress_bar(len(specs), progress, "runs (dask)") as bar:
            for fut in as_completed(list(futures.values())):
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
                try:
                    results[i] = submit([i]).result(timeout=self.retry_timeout)[0]
                except Exception as exc:
                    if type(exc).__name__ not in (*_LOST, "TimeoutError"):
                        raise
                    results[i] = failed(specs[i], f"the Dask worker running this run died: {exc}")
                bar.update()
        return results  # type: ignore[return-value]

    def close(self) -> None:
        if self._own:
            self.client.close()
