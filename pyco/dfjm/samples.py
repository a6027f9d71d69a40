"""Optimal controller coefficients at many operating points, all searched in lockstep.

For each (m, h) sample a :class:`~pyco.optim.gapso.GAPSO` minimises one metric (f3) of a
:class:`~pyco.dfjm.scenario.Scenario` with the plant's m and h set to the sample. Every iteration the
candidates of *all* samples are simulated as one batch through the runner, so the batched master
steps hundreds of FMU instances together. The state of every search is pickled after each
iteration, with the identity of the search (:mod:`pyco.optim.checkpoint`); :func:`optimise_samples`
resumes only a checkpoint of the same search.
"""

from __future__ import annotations

from dataclasses import asdict, replace
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ..optim.checkpoint import identity, load_checkpoint, plant_identity, save_checkpoint
from ..runners import Runner
from .scenario import Scenario
from ..optim.gapso import GAPSO

__all__ = ["optimise_samples"]


def optimise_samples(points: np.ndarray, scenario: Scenario, variables: Sequence[str], lower, upper, runner: Runner,
                     checkpoint: str | Path, pop: int, ga_generations: int, pso_iterations: int, seed: int = 1,
                     metric: str = "f3", resume: bool = False,
                     on_iteration: Callable[[int, int, list[GAPSO]], None] | None = None,
                     ident: Mapping[str, Any] | None = None,
                     on_resume: Callable[[int, int], None] | None = None) -> list[GAPSO]:
    """Run one GA-PSO per row of ``points`` (columns m, h); returns the finished searches.

    A candidate whose run did not finish scores the metric's penalty, so it never becomes a best.
    With ``resume``, a checkpoint is continued only if it was written for the same points, scenario,
    variables, bounds, sizes, seed and metric (and ``ident``, the caller's own fields); otherwise
    :class:`~pyco.optim.checkpoint.CheckpointMismatch` names what differs. ``on_resume(step,
    total)`` is called when one is continued.
    """
    checkpoint = Path(checkpoint)
    fields = {k: v for k, v in asdict(scenario).items() if k != "plant"}  # the plant by content, not path
    ident = {**identity(points=np.asarray(points, float).tolist(), scenario=fields, variables=list(variables),
                        lower=list(map(float, lower)), upper=list(map(float, upper)), pop=pop,
                        ga_generations=ga_generations, pso_iterations=pso_iterations, seed=seed, metric=metric,
                        **plant_identity(scenario.plant)), **(ident or {})}
    searches = load_checkpoint(checkpoint, ident) if resume else None
    if searches is not None and on_resume is not None:
        on_resume(searches[0].step, searches[0].total_steps)
    if searches is None:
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
        save_checkpoint(checkpoint, ident, searches)
        if on_iteration is not None:
            on_iteration(searches[0].step, total, searches)
    return searches
