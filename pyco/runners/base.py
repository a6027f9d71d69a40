"""What every runner shares: the run specification, the per-worker plant cache, one execution.

A runner only decides *where* :func:`execute` runs (this process, local worker processes, a Dask
cluster); results come back in the order of the specifications.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import pandas as pd

from ..blocks.base import Block
from ..master import Master, RunSettings
from ..plant import Plant
from ..result import Result, Status

__all__ = ["RunSpec", "PlantCache", "execute", "execute_many", "chunks", "worker_chunks", "failed", "Runner",
           "RunnerClosed", "progress_bar", "DEFAULT_BATCH"]

DEFAULT_BATCH = 100  # instances stepped in lockstep per batch (see pyco.batch)


@dataclass(frozen=True)
class RunSpec:
    """One closed-loop run, self-contained and picklable.

    Parameters
    ----------
    plant:
        Path of the plant's ``.fmu`` (roles from the ``.toml`` beside it) or ``.toml``.
    blocks:
        The blocks of this run (picklable objects: no lambdas).
    settings:
        :class:`~pyco.master.RunSettings`.
    tag:
        Returned unchanged in ``Result.tag`` (e.g. the index of an individual).
    reduce:
        A picklable function of the :class:`~pyco.result.Result`, applied where the run happens;
        its value goes to ``Result.summary`` and the recorded data is dropped unless
        ``keep_data``, so a study ships metrics back, not time series.
    keep_data:
        Keep ``Result.data`` even when ``reduce`` is given.
    interface:
        The plant FMU's interface: ``"cs"``, ``"me"`` (pyco integrates it) or ``None``
        (Co-Simulation when the FMU has it), see :class:`pyco.fmi.FMU`.
    """

    plant: str | Path
    blocks: Sequence[Block] = ()
    settings: RunSettings = field(default_factory=RunSettings)
    tag: Any = None
    reduce: Callable[[Result], Any] | None = None
    keep_data: bool = False
    interface: str | None = None


class PlantCache:
    """Plants opened once per worker: the FMU is extracted and instantiated on first use only."""

    def __init__(self) -> None:
        self._plants: dict[tuple[str, str | None], Plant] = {}

    def get(self, path: str | Path, interface: str | None = None) -> Plant:
        """The plant at ``path`` opened with ``interface`` (one per path and interface)."""
        path = str(Path(path).resolve())
        key = (path, interface)
        plant = self._plants.get(key)
        if plant is None:
            plant = self._plants[key] = Plant(path, interface=interface)
        return plant

    def close(self) -> None:
        for plant in self._plants.values():
            plant.close()
        self._plants.clear()


def execute(spec: RunSpec, cache: PlantCache) -> Result:
    """Run one specification on a cached plant (configuration errors raise; failing runs do not)."""
    master = Master(cache.get(spec.plant, spec.interface), spec.blocks)
    return _finish(spec, master.run(spec.settings, tag=spec.tag))


def _finish(spec: RunSpec, result: Result) -> Result:
    if spec.reduce is not None:
        result.summary = spec.reduce(result)
        if not spec.keep_data:
            # a copy: an empty slice would still pin the whole record it was cut from
            result.data = result.data.iloc[0:0].copy()
    return result


def _batch_key(spec: RunSpec, resolved: dict | None = None) -> tuple:
    from ..blocks.stack import batch_signature

    s = spec.settings
    resolved = {} if resolved is None else resolved
    plant = resolved.get(spec.plant)
    if plant is None:
        plant = resolved[spec.plant] = str(Path(spec.plant).resolve())
    return (plant, spec.interface, s.stop_time, s.step, s.start_time,
            tuple(s.record) if s.record is not None else None, s.decimation, s.bound, s.wall_clock_limit, s.tolerance,
            tuple(batch_signature(b) for b in spec.blocks))


def chunks(specs: Sequence[RunSpec], batch_size: int) -> list[list[int]]:
    """Indices of ``specs`` in groups that can run in lockstep, each at most ``batch_size`` long."""
    groups: dict[tuple, list[int]] = {}
    resolved: dict = {}  # each plant path resolved once (a resolve is a system call per path component)
    for i, spec in enumerate(specs):
        groups.setdefault(_batch_key(spec, resolved) if batch_size > 1 else (i,), []).append(i)
    out = []
    for idx in groups.values():
        out += [idx[j:j + batch_size] for j in range(0, len(idx), batch_size)]
    return out


def worker_chunks(specs: Sequence[RunSpec], batch_size: int, workers: int) -> list[list[int]]:
    """:func:`chunks` small enough that each of ``workers`` gets work."""
    return chunks(specs, max(1, min(batch_size, -(-len(specs) // max(workers, 1)))))


def execute_many(specs: Sequence[RunSpec], cache: PlantCache, batch_size: int = DEFAULT_BATCH,
                 progress: Callable[..., None] | None = None) -> list[Result]:
    """Run specifications, in lockstep batches where they fit together (scalar where alone).

    Results are identical to :func:`execute` one by one (``pyco.batch`` is held to that).
    ``progress`` is called before and after every run and after every lockstep step of a batch
    (:class:`~pyco.runners.ProcessRunner` measures its hang deadline from it).
    """
    beat = progress or (lambda busy=0.0: None)
    from ..batch import BatchMaster
    from ..lockstep import KernelMismatch

    results: list[Result | None] = [None] * len(specs)
    for idx in chunks(specs, batch_size):
        beat()
        if len(idx) == 1:
            results[idx[0]] = execute(specs[idx[0]], cache)
            continue
        group = [specs[i] for i in idx]
        try:
            master = BatchMaster(cache.get(group[0].plant, group[0].interface), [s.blocks for s in group])
            batch = master.run([s.settings for s in group], [s.tag for s in group], progress=progress)
        except KernelMismatch:
            raise  # alone, the run would not use the kernel: the wrong kernel would go unnoticed
        except Exception:
            # an exception the batch cannot pin on one run (a block raising on arrays): each run
            # alone gets the status the scalar path gives it (configuration errors raise there)
            batch = [None] * len(group)
        for i, spec, res in zip(idx, group, batch):
            if res is None or (res.status is Status.DIVERGED and res.message.startswith(_BLOCK_NONFINITE)) \
                    or _ended_between_grid_points(res):
                beat()
                results[i] = execute(spec, cache)
            else:
                results[i] = _finish(spec, res)
    return results  # type: ignore[return-value]


# On arrays a division by zero gives inf where the scalar path raises ZeroDivisionError: a run the
# batch stopped for a non-finite block value is re-run alone, so it gets the scalar path's status
# (``error`` naming the exception, or the same ``diverged`` bit for bit). Messages of pyco.batch.
_BLOCK_NONFINITE = ("a block state became non-finite", "non-finite plant input", "a block output became non-finite")


def _ended_between_grid_points(res: Result) -> bool:
    """A run the FMU ended between two grid points: the batch lacks the row the scalar master adds
    at that time (see :class:`pyco.batch.BatchMaster`), so it is re-run alone."""
    return res.status is Status.TERMINATED and len(res.data) > 0 and float(res.data["time"].iloc[-1]) < res.stop_time


def failed(spec: RunSpec, message: str, status: Status = Status.FMU_ERROR) -> Result:
    """The result of a run that could not be carried out (its worker died, or was killed past its limit)."""
    result = Result(status=status, stop_time=spec.settings.start_time, data=pd.DataFrame({"time": []}),
                    message=message, step=spec.settings.step, tag=spec.tag)
    if spec.reduce is not None:
        result.summary = spec.reduce(result)
    return result


def progress_bar(total: int, enabled: bool | None, desc: str):
    """A tqdm bar on stderr; ``enabled=None`` shows it for batches of more than one run."""
    from tqdm.auto import tqdm

    show = (total > 1) if enabled is None else enabled
    return tqdm(total=total, disable=not show, desc=desc, unit="run", leave=False, dynamic_ncols=True)


class RunnerClosed(RuntimeError):
    """A ``run`` call that was still waiting when its runner was closed (from another thread): its
    runs were not all executed, so it has no results to give (not even failed ones)."""


class Runner(abc.ABC):
    """Evaluates a batch of :class:`RunSpec`; results in the order of the specifications.

    ``concurrent`` says whether ``run`` may be called from several threads at once, the calls
    sharing the runner's workers (so one caller's Python work overlaps another's runs: see
    :func:`pyco.optim.together.run_together`); a runner without it takes one call at a time.
    """

    concurrent: bool = False

    @abc.abstractmethod
    def run(self, specs: Sequence[RunSpec], progress: bool | None = None) -> list[Result]:
        """Run every specification; a failing simulation gives a failed result, never an exception."""

    def cancel(self) -> None:
        """Make ``run`` calls waiting in other threads raise :class:`RunnerClosed` soon (here: nothing to
        cancel, a call runs in its caller's thread); the runner stays usable."""

    def close(self) -> None:
        """Release workers and plants (a ``run`` still waiting in another thread raises :class:`RunnerClosed`)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()
