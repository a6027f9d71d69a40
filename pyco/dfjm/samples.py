"""Optimal controller coefficients at many operating points, all searched in lockstep.

For each (m, h) sample a :class:`~pyco.optim.gapso.GAPSO` minimises one metric (f3) of a
:class:`~pyco.dfjm.scenario.Scenario` with the plant's m and h set to the sample. Every iteration the
candidates of *all* samples are simulated as one batch through the runner, so the batched master
steps hundreds of FMU instances together. The state of every search is pickled after each
iteration; :func:`optimise_samples` resumes from it.
"""

from __future__ import annotations

import os
import pickle
from dataclasses import replace
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from ..runners import Runner
from .scenario import Scenario
from ..optim.gapso import GAPSO

__all__ = ["optimise_samples"]


def optimise_samples(points: np.ndarray, scenario: Scenario, variables: Sequence[str], lower, upper, runner: Runner,
                     checkpoint: str | Path, pop: int, ga_generations: int, pso_iterations: int, seed: int = 1,
                     metric: str = "f3", resume: bool = False,
                     on_iteration: Callable[[int, int, list[GAPSO]], None] | None = None) -> list[GAPSO]:
    """Run one GA-PSO per row of ``points`` (columns m, h); returns the finished searches.

    A candidate whose run did not finish scores the metric's penalty, so it never becomes a best.
    """
    checkpoint = Path(checkpoint)
    if resume and checkpoint.exists():
        with open(checkpoint, "rb") as f:
            searches = pickle.load(f)
    else:
        searches = [GAPSO(lower, upper, pop=pop, ga_generations=ga_generations, pso_iterations=pso_iterations,
                          seed=seed * 1000 + i) for i in range(len(points))]
    total = searches[0].total_steps
    while not all(s.done for s in searches):
        specs, owners = [], []
        for i, (s, (m, h)) in enumerate(zip(searches, points)):
            if s.done:
                continue
            sc = replace(scenario, parameters={**scenario.parameters, "m": float(m), "h": float(h)})
            for x in s.ask():
                specs.append(sc.spec(dict(zip(variables, map(float, x))), tag=i))
                owners.append(i)
        results = runner.run(specs, progress=False)
        values: dict[int, list[float]] = {}
        for owner, res in zip(owners, results):
            values.setdefault(owner, []).append(getattr(res.summary, metric))
        for i, vals in values.items():
            searches[i].tell(np.array(vals))
        tmp = checkpoint.with_suffix(checkpoint.suffix + ".tmp")
        with open(tmp, "wb") as f:
            pickle.dump(searches, f)
        os.replace(tmp, checkpoint)
        if on_iteration is not None:
            on_iteration(searches[0].step, total, searches)
    return searches
