"""The pymoo problem: objectives from each design's own run, and a constraint that is violated
(G > 0, pymoo's convention) exactly for the runs that did not finish."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.core.evaluator import Evaluator
from pymoo.core.population import Population

from pyco import Master, Plant, RunSettings, StateFeedback
from pyco.metrics import PENALTY
from pyco.optim import ControllerProblem
from pyco.runners import RunSpec, SerialRunner

STATES = ["theta", "alpha", "theta_dot", "alpha_dot"]


@dataclass(frozen=True)
class Summary:
    penalised: bool
    peak: float
    final: float


def summarise(result) -> Summary:
    if not result.ok:
        return Summary(True, PENALTY, PENALTY)
    theta = result.data["theta"].to_numpy()
    return Summary(False, float(np.abs(theta).max()), float(abs(theta[-1])))


@dataclass(frozen=True)
class Loop:
    """A state feedback with a voltage offset: large offsets run out of the bound."""

    plant: str

    def blocks(self, values):
        return [StateFeedback(STATES, [values["k1"], 2.0, 0.1, 0.05], offset=values["offset"])]

    def settings(self):
        return RunSettings(stop_time=0.3, step=1e-3, bound=1.0)

    def spec(self, values, tag=None):
        return RunSpec(self.plant, self.blocks(values), self.settings(), tag=tag, reduce=summarise)


X = np.array([[1.0, 0.0], [3.0, 4.0], [2.0, 0.2], [1.5, -4.0]])  # rows 1 and 3 diverge


@pytest.fixture(scope="module")
def problem(dfjm_fmu):
    with SerialRunner() as runner:
        yield ControllerProblem(Loop(str(dfjm_fmu)), ("k1", "offset"), [0.0, -5.0], [5.0, 5.0],
                                objectives=("peak", "final"), runner=runner)


def test_objectives_and_constraint_of_each_design(problem, dfjm_fmu):
    F, G = problem.evaluate(X, return_values_of=["F", "G"])
    loop = Loop(str(dfjm_fmu))
    with Plant(dfjm_fmu) as plant:
        alone = [Master(plant, loop.blocks({"k1": a, "offset": b})).run(loop.settings()) for a, b in X]
    assert [r.ok for r in alone] == [True, False, True, False]
    for f, g, r in zip(F, G, alone):
        if r.ok:
            theta = r.data["theta"].to_numpy()
            assert list(f) == [np.abs(theta).max(), abs(theta[-1])]
            assert g[0] <= 0  # feasible
        else:
            assert list(f) == [PENALTY, PENALTY]
            assert g[0] > 0  # violated: ranked behind every finished run
    assert problem.n_failed == 2 and problem.archive_ok[-4:] == [True, False, True, False]


def test_nsga2_ranks_unfinished_runs_last(problem):
    pop = Evaluator().eval(problem, Population.new("X", X))
    assert list(pop.get("feas")) == [True, False, True, False]
    survivors = NSGA2(pop_size=2).survival.do(problem, pop, n_survive=2)
    assert sorted(map(tuple, survivors.get("X"))) == sorted(map(tuple, X[[0, 2]]))
    Xf, Ff = problem.front()
    assert all(tuple(x) in {tuple(X[0]), tuple(X[2])} for x in Xf) and (Ff < PENALTY).all()


def test_problem_declares_its_bounds_and_counts(dfjm_fmu, problem):
    assert (problem.n_var, problem.n_obj, problem.n_ieq_constr) == (2, 2, 1)
    np.testing.assert_array_equal(problem.xl, [0.0, -5.0])
    np.testing.assert_array_equal(problem.xu, [5.0, 5.0])
    assert problem.variables == ("k1", "offset") and problem.objectives == ("peak", "final")
    fresh = ControllerProblem(Loop(str(dfjm_fmu)), ("k1", "offset"), [0.0, -5.0], [5.0, 5.0],
                              objectives=("peak", "final"))
    assert type(fresh.runner) is SerialRunner and fresh.n_evaluated == 0 and fresh.n_failed == 0
    ints = ControllerProblem(Loop(str(dfjm_fmu)), ("k1", "offset"), [0, -5], [5, 5])
    assert ints.xl.dtype == ints.xu.dtype == np.float64  # bounds are floats, however given
    ints.runner.close()
    fresh.evaluate(X[:2])
    fresh.evaluate(X[1:])
    assert fresh.n_evaluated == 5 and fresh.n_failed == 3  # counts add up over evaluations
    fresh.runner.close()


def test_a_pickled_problem_leaves_its_runner_behind(problem):
    import pickle

    copy = pickle.loads(pickle.dumps(problem))
    assert copy.runner is None and problem.runner is not None
    assert copy.variables == problem.variables and copy.n_evaluated == problem.n_evaluated


def _non_dominated(F):
    """Brute force: rows no other row is at least as good in all and better in one objective."""
    keep = []
    for i, f in enumerate(F):
        if not any((g <= f).all() and (g < f).any() for j, g in enumerate(F) if j != i):
            keep.append(i)
    return keep


def test_front_is_the_unique_non_dominated_finished_evaluations_by_first_objective(problem):
    saved = problem.archive_X, problem.archive_F, problem.archive_ok
    try:
        Xa = np.arange(16, dtype=float).reshape(8, 2)
        Fa = np.array([[3, 1], [1, 3], [2, 2], [2, 2], [3, 3], [0.5, 9], [0.1, 0.1], [4, 0.5]], float)
        ok = [True, True, True, True, True, True, False, True]  # the best-looking one did not finish
        problem.archive_X, problem.archive_F, problem.archive_ok = list(Xa), list(Fa), ok
        Xf, Ff = problem.front()
        fin = [i for i in range(8) if ok[i]]
        want = sorted({tuple(Fa[fin][i]) for i in _non_dominated(Fa[fin])})
        assert [tuple(f) for f in Ff] == want  # unique, sorted by f1: (0.5, 9), (1, 3), (2, 2), (3, 1), (4, 0.5)
        for x, f in zip(Xf, Ff):
            i = next(i for i in fin if tuple(Fa[i]) == tuple(f))
            assert tuple(x) in {tuple(Xa[j]) for j in fin if tuple(Fa[j]) == tuple(Fa[i])}
        problem.archive_X, problem.archive_F, problem.archive_ok = list(Xa), list(Fa), [False] * 8
        Xf, Ff = problem.front()
        assert Xf.shape == (0, 2) and Ff.shape == (0, 2)
    finally:
        problem.archive_X, problem.archive_F, problem.archive_ok = saved
