"""Run a pymoo algorithm generation by generation, checkpointing after each one.

The checkpoint is the pickled algorithm (its population, archive and random generator); the
problem's runner is left out of it and re-attached on resume.  Writes are atomic (a temporary
file renamed over the old one), so an interrupted study resumes from its last complete generation
and a resumed study gives the same result as an uninterrupted one.
"""

from __future__ import annotations

import os
import pickle
from pathlib import Path
from typing import Callable

from pymoo.core.algorithm import Algorithm
from pymoo.core.problem import Problem

__all__ = ["run_checkpointed"]


def _save(path: Path, algorithm: Algorithm, done: int) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    with open(tmp, "wb") as f:
        pickle.dump({"algorithm": algorithm, "generations_done": done}, f)
    os.replace(tmp, path)


def run_checkpointed(algorithm: Algorithm, problem: Problem, n_gen: int, path: str | Path, seed: int,
                     resume: bool = False, on_generation: Callable[[Algorithm, int], None] | None = None) -> Algorithm:
    """Run ``algorithm`` on ``problem`` for ``n_gen`` generations with a checkpoint at ``path``.

    A generation is one ``algorithm.next()`` (the first evaluates the initial population). The
    count of completed generations is stored beside the algorithm: pymoo's own ``n_gen`` runs one
    ahead of it and its termination caches its progress, so neither is trusted on resume.

    Parameters
    ----------
    algorithm:
        A fresh pymoo algorithm (used unless a checkpoint is resumed).
    problem:
        The problem; its ``runner`` is re-attached to a resumed algorithm.
    n_gen:
        Total number of generations (including those done before an interruption).
    path:
        The checkpoint file.
    seed:
        Random seed of a fresh run.
    resume:
        Continue from ``path`` if it exists (else start fresh).
    on_generation:
        Called as ``on_generation(algorithm, generations_done)`` after every generation.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    done = 0
    if resume and path.exists():
        with open(path, "rb") as f:
            state = pickle.load(f)
        algorithm, done = state["algorithm"], state["generations_done"]
        algorithm.problem.runner = problem.runner
    else:
        algorithm.setup(problem, termination=("n_gen", 10**9), seed=seed, verbose=False)
    while done < n_gen:
        algorithm.next()
        done += 1
        _save(path, algorithm, done)
        if on_generation is not None:
            on_generation(algorithm, done)
    return algorithm
