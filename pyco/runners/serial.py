"""Runs in this process, one after the other, reusing each plant's FMU instance."""

from __future__ import annotations

from typing import Sequence

from ..result import Result
from .base import DEFAULT_BATCH, PlantCache, Runner, RunSpec, chunks, execute_many, progress_bar

__all__ = ["SerialRunner"]


class SerialRunner(Runner):
    """The default runner: no processes, no pickling; plants stay open between batches.

    Runs share this process, so an FMU that segfaults or hangs in native code takes the caller
    down with it (a wall-clock limit is checked only between steps): where that must not happen,
    in studies, use :class:`~pyco.runners.ProcessRunner`, which survives both.

    Parameters
    ----------
    batch_size:
        Runs that fit together are stepped in lockstep batches of up to this many (1: one by one).
    """

    def __init__(self, batch_size: int = DEFAULT_BATCH) -> None:
        self._cache = PlantCache()
        self.batch_size = batch_size

    def run(self, specs: Sequence[RunSpec], progress: bool | None = None) -> list[Result]:
        results: list[Result | None] = [None] * len(specs)
        with progress_bar(len(specs), progress, "runs") as bar:
            for idx in chunks(specs, self.batch_size):
                for i, res in zip(idx, execute_many([specs[i] for i in idx], self._cache, self.batch_size)):
                    results[i] = res
                bar.update(len(idx))
        return results  # type: ignore[return-value]

    def close(self) -> None:
        self._cache.close()
