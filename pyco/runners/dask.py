"""Runs on a Dask cluster (``dask.distributed``): point pyco at a scheduler and go wide.

The plant's files (FMU and role TOML) are sent to the workers once per batch as scattered bytes and
unpacked into each worker's local cache keyed by their hash, so workers need no shared filesystem.
Each worker opens each plant once and keeps it for later batches.  A run whose worker dies is
retried by Dask on another worker up to ``distributed.scheduler.allowed-failures`` times and
then fails alone (``fmu_error``); the batch goes on.
"""

from __future__ import annotations

import hashlib
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import Sequence

from ..result import Result
from .base import PlantCache, Runner, RunSpec, execute, failed, progress_bar

__all__ = ["DaskRunner"]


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


def _run_on_worker(spec: RunSpec, entry: str, digest: str, files: dict[str, bytes]) -> Result:
    from distributed import get_worker

    worker = get_worker()
    cache: PlantCache = getattr(worker, "_pyco_plants", None) or PlantCache()
    worker._pyco_plants = cache
    folder = Path(tempfile.gettempdir()) / "pyco-dask" / digest
    if not (folder / entry).exists():
        folder.mkdir(parents=True, exist_ok=True)
        for name, data in files.items():
            tmp = folder / (name + ".part")
            tmp.write_bytes(data)
            tmp.replace(folder / name)
    return execute(replace(spec, plant=str(folder / entry)), cache)


class DaskRunner(Runner):
    """Parallel runs on a Dask cluster.

    Parameters
    ----------
    address:
        The scheduler's address (``tcp://host:8786``); ignored when ``client`` is given.
    client:
        An existing ``distributed.Client`` (e.g. on a ``LocalCluster``).
    """

    def __init__(self, address: str | None = None, client=None):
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
                digest = hashlib.sha256(b"".join(files[n] for n in sorted(files))).hexdigest()[:16]
                blobs[key] = (Path(key).name, digest, self.client.scatter(files, broadcast=True))
        futures = []
        for i, spec in enumerate(specs):
            entry, digest, files = blobs[str(Path(spec.plant).resolve())]
            fut = self.client.submit(_run_on_worker, spec, entry, digest, files, pure=False)
            fut.pyco_index = i
            futures.append(fut)
        results: list[Result | None] = [None] * len(specs)
        index = {f.key: i for i, f in enumerate(futures)}
        with progress_bar(len(specs), progress, "runs (dask)") as bar:
            for fut in as_completed(futures):
                i = index[fut.key]
                try:
                    results[i] = fut.result()
                except Exception as exc:
                    if type(exc).__name__ == "KilledWorker":
                        results[i] = failed(specs[i], f"the Dask worker running this run died: {exc}")
                    else:
                        raise
                bar.update()
        return results  # type: ignore[return-value]

    def close(self) -> None:
        if self._own:
            self.client.close()
