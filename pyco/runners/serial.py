"""Runs in this process, one after the other, reusing each plant's FMU instance."""

from __future__ import annotations

from typing import Sequence

from ..result import Result
from .base import PlantCache, Runner, RunSpec, execute, progress_bar

__all__ = ["SerialRunner"]


class SerialRunner(Runner):
    """The default runner: no processes, no pickling; plants stay open between batches."""

    def __init__(self) -> None:
        self._cache = PlantCache()

    def run(self, specs: Sequence[RunSpec], progress: bool | None = None) -> list[Result]:
        results = []
        with progress_bar(len(specs), progress, "runs") as bar:
            for spec in specs:
                results.append(execute(spec, self._cache))
                bar.update()
        return results

    def close(self) -> None:
        self._cache.close()
