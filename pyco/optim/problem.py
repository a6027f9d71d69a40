"""Controller tuning as a pymoo problem; the evaluation strategy (a runner) is injected.

Each population is evaluated as one batch through :func:`pyco.runners` — serial, local processes
or Dask — so the optimiser knows nothing of FMUs and the master knows nothing of optimisers.  A run
that does not finish (diverged, FMU error, timeout) gets the penalty objective values and a
violated constraint, so NSGA-II ranks it behind every run that finished and the study goes on.
A measure that is infinite for a finished run (a settling time when it never settles) enters the
optimiser as :data:`pyco.metrics.PENALTY` (a crowding distance cannot be computed with inf); the
archive keeps every summary as computed.
"""

from __future__ import annotations

from typing import Any, Mapping, Protocol, Sequence

import numpy as np
from pymoo.core.problem import Problem

from ..metrics import PENALTY
from ..runners import Runner, RunSpec, SerialRunner

__all__ = ["ControllerProblem", "SpecFactory"]


class SpecFactory(Protocol):
    """What the problem needs of a closed loop: one run specification per design.

    The spec's ``reduce`` must return a summary with a boolean ``penalised`` and one attribute per
    objective name.
    """

    def spec(self, values: Mapping[str, float], tag: Any = None) -> RunSpec: ...


class ControllerProblem(Problem):
    """Minimise metrics of a closed loop over a controller's design variables.

    Parameters
    ----------
    scenario:
        The closed loop to evaluate (anything with ``spec(values, tag)``, e.g.
        :class:`pyco.dfjm.scenario.Scenario`).
    variables:
        Names of the design variables, in the order of a decision vector.
    lower, upper:
        Their bounds.
    objectives:
        Names of the summary's fields to minimise (e.g. ``("f1", "f2")``).
    runner:
        Where the runs happen (default: in this process).
    """

    def __init__(self, scenario: SpecFactory, variables: Sequence[str], lower: Sequence[float], upper: Sequence[float],
                 objectives: Sequence[str] = ("f1", "f2"), runner: Runner | None = None):
        super().__init__(n_var=len(variables), n_obj=len(objectives), n_ieq_constr=1,
                         xl=np.asarray(lower, float), xu=np.asarray(upper, float))
        self.scenario = scenario
        self.variables = tuple(variables)
        self.objectives = tuple(objectives)
        self.runner = runner or SerialRunner()
        self.n_evaluated = 0
        self.n_failed = 0
        # every evaluation, so the reported front is the best of the whole search
        self.archive_X: list[np.ndarray] = []
        self.archive_F: list[np.ndarray] = []
        self.archive_ok: list[bool] = []
        self.archive_summaries: list = []  # each evaluation's summary, as its reduce made it
        self.archive_batch: list[int] = []  # which batch (generation) each evaluation was in
        self.n_batches = 0

    def __getstate__(self):
        # a checkpoint holds the optimiser's state, not the worker processes or cluster client
        state = self.__dict__.copy()
        state["runner"] = None
        return state

    def __setstate__(self, state):
        # a checkpoint written before the archive kept summaries resumes with the fields it lacks
        # (its earlier evaluations then have no summaries: only archive_X/F/ok cover the whole search)
        state.setdefault("archive_summaries", [])
        state.setdefault("archive_batch", [])
        state.setdefault("n_batches", 0)
        self.__dict__.update(state)

    def evaluate_vectors(self, X: np.ndarray) -> list:
        """Metrics of each row of ``X`` (one batch through the runner)."""
        specs = [self.scenario.spec(dict(zip(self.variables, map(float, x))), tag=i) for i, x in enumerate(X)]
        results = self.runner.run(specs, progress=False)
        return [r.summary for r in results]

    def _evaluate(self, X, out, *args, **kwargs):
        ms = self.evaluate_vectors(np.atleast_2d(X))
        F = np.array([[getattr(m, o) for o in self.objectives] for m in ms], dtype=float)
        out["F"] = np.where(np.isposinf(F), PENALTY, F)
        out["G"] = np.array([[0.0 if not m.penalised else 1.0] for m in ms])
        self.n_evaluated += len(ms)
        self.n_failed += sum(m.penalised for m in ms)
        self.archive_X.extend(np.atleast_2d(X).copy())
        self.archive_F.extend(out["F"].copy())
        self.archive_ok.extend(not m.penalised for m in ms)
        self.archive_summaries.extend(ms)
        self.archive_batch.extend([self.n_batches] * len(ms))
        self.n_batches += 1

    def front(self) -> tuple[np.ndarray, np.ndarray]:
        """The non-dominated finished evaluations of the whole search: (X, F), sorted by the first objective."""
        idx = self.front_indices()
        if not len(idx):
            return np.empty((0, self.n_var)), np.empty((0, self.n_obj))
        return np.array(self.archive_X)[idx], np.array(self.archive_F)[idx]

    def front_indices(self) -> np.ndarray:
        """Archive indices of :meth:`front`'s points, in its order (one per distinct objective vector)."""
        from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting

        ok = np.nonzero(np.array(self.archive_ok, bool))[0]
        if not len(ok):
            return np.empty(0, int)
        F = np.array(self.archive_F)[ok]
        F_unique, first = np.unique(F, axis=0, return_index=True)
        nd = NonDominatedSorting().do(F_unique, only_non_dominated_front=True)
        F_nd, idx = F_unique[nd], ok[first[nd]]
        return idx[np.argsort(F_nd[:, 0])]
