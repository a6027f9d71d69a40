"""What a finished search yields: every evaluation, the front, and its picked points.

* ``evaluations``: one row per run, in the order they were made: ``evaluation``, ``generation``,
  the design variables, every measure, ``status`` and the failure ``message``;
* ``front``: the non-dominated finished designs: the design variables, then the objectives, by
  their names, sorted by the first objective;
* picked points: the least of each objective (``least_<objective>``) and the ``knee``, the point
  nearest the utopia point in objectives normalised over the front (min 0, max 1 per objective).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..metrics import MEASURES
from ..optim import ControllerProblem
from .problem import TuneScenario, decode_rows

__all__ = ["evaluations_table", "front_table", "pick_points"]


def evaluations_table(problem: ControllerProblem, scenario: TuneScenario) -> pd.DataFrame:
    """Every evaluation of the search (design values decoded), with all measures and its status."""
    rows = []
    for i, (values, m, gen) in enumerate(zip(decode_rows(scenario, np.array(problem.archive_X)) if problem.archive_X
                                             else [], problem.archive_summaries, problem.archive_batch)):
        rows.append({"evaluation": i, "generation": gen, **values, **{k: getattr(m, k) for k in MEASURES},
                     "status": m.status, "message": m.message})
    cols = ["evaluation", "generation", *scenario.variables, *MEASURES, "status", "message"]
    return pd.DataFrame(rows, columns=cols)


def front_table(problem: ControllerProblem, scenario: TuneScenario) -> pd.DataFrame:
    """The non-dominated finished designs: design variables then objectives (as measured, inf kept)."""
    idx = problem.front_indices()
    X = np.array(problem.archive_X)[idx] if len(idx) else np.empty((0, len(scenario.variables)))
    rows = [{**v, **{o: getattr(problem.archive_summaries[i], o) for o in problem.objectives}}
            for v, i in zip(decode_rows(scenario, X) if len(idx) else [], idx)]
    return pd.DataFrame(rows, columns=[*scenario.variables, *problem.objectives])


def pick_points(front: pd.DataFrame, objectives: tuple[str, ...]) -> dict[str, int]:
    """Row labels of the front's least-of-each-objective points and its knee (``{}`` for an empty front).

    Parameters
    ----------
    front:
        :func:`front_table`'s table.
    objectives:
        The objective columns.
    """
    if not len(front):
        return {}
    F = front[list(objectives)].to_numpy(float)
    F = np.where(np.isfinite(F), F, np.nan)
    picks = {f"least_{o}": int(np.nanargmin(F[:, j])) if np.isfinite(F[:, j]).any() else 0
             for j, o in enumerate(objectives)}
    if len(objectives) > 1:
        lo, hi = np.nanmin(F, axis=0), np.nanmax(F, axis=0)
        norm = (F - lo) / np.where(hi > lo, hi - lo, 1.0)
        dist = np.linalg.norm(np.where(np.isnan(norm), np.inf, norm), axis=1)
        picks["knee"] = int(np.argmin(dist))
    return {k: int(front.index[v]) for k, v in picks.items()}
