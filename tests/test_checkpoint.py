"""Checkpointed pymoo runs: the same result as pymoo's own ``minimize``, interrupted or not."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.core.problem import Problem
from pymoo.optimize import minimize

from pyco.optim import run_checkpointed


class Quadratics(Problem):
    """Two paraboloids (a convex front); ``runner`` stands for what a study re-attaches on resume."""

    def __init__(self, runner="runner"):
        super().__init__(n_var=2, n_obj=2, xl=[-2.0, -2.0], xu=[2.0, 2.0])
        self.runner = runner

    def _evaluate(self, X, out, *args, **kwargs):
        out["F"] = np.column_stack([(X ** 2).sum(axis=1), ((X - 1) ** 2).sum(axis=1)])


class Stop(Exception):
    pass


def test_uninterrupted_run_is_pymoos_minimize(tmp_path, capsys):
    seen = []
    algo = run_checkpointed(NSGA2(pop_size=8), Quadratics(), 4, tmp_path / "sub" / "dir" / "ck.pkl", seed=3,
                            on_generation=lambda a, done: seen.append((done, a.n_gen)))
    assert capsys.readouterr().out == ""  # quiet: a study prints its own progress
    ref = minimize(Quadratics(), NSGA2(pop_size=8), ("n_gen", 4), seed=3, verbose=False)
    np.testing.assert_array_equal(algo.pop.get("X"), ref.pop.get("X"))
    np.testing.assert_array_equal(algo.pop.get("F"), ref.pop.get("F"))
    assert seen == [(1, 2), (2, 3), (3, 4), (4, 5)]  # pymoo's n_gen runs one ahead of the generations done
    with open(tmp_path / "sub" / "dir" / "ck.pkl", "rb") as f:
        state = pickle.load(f)
    assert state["generations_done"] == 4
    np.testing.assert_array_equal(state["algorithm"].pop.get("X"), ref.pop.get("X"))
    assert [p.name for p in (tmp_path / "sub" / "dir").iterdir()] == ["ck.pkl"]  # no temporary file left


def test_interrupted_run_resumes_to_the_same_result(tmp_path):
    path = tmp_path / "ck.pkl"

    def interrupt(algorithm, done):
        if done == 2:
            raise Stop

    with pytest.raises(Stop):
        run_checkpointed(NSGA2(pop_size=8), Quadratics(), 5, path, seed=11, on_generation=interrupt)
    with open(path, "rb") as f:
        assert pickle.load(f)["generations_done"] == 2
    done = []
    resumed = run_checkpointed(NSGA2(pop_size=8), Quadratics(runner="fresh"), 5, path, seed=11, resume=True,
                               on_generation=lambda a, d: done.append(d))
    assert done == [3, 4, 5]  # only the generations left
    assert resumed.problem.runner == "fresh"  # the new runner, not the pickled one
    ref = minimize(Quadratics(), NSGA2(pop_size=8), ("n_gen", 5), seed=11, verbose=False)
    np.testing.assert_array_equal(resumed.pop.get("X"), ref.pop.get("X"))
    # resume without a checkpoint starts afresh; without resume an existing checkpoint is ignored
    fresh = run_checkpointed(NSGA2(pop_size=8), Quadratics(), 5, tmp_path / "none.pkl", seed=11, resume=True)
    np.testing.assert_array_equal(fresh.pop.get("X"), ref.pop.get("X"))
    again = run_checkpointed(NSGA2(pop_size=8), Quadratics(), 2, path, seed=11)
    ref2 = minimize(Quadratics(), NSGA2(pop_size=8), ("n_gen", 2), seed=11, verbose=False)
    np.testing.assert_array_equal(again.pop.get("X"), ref2.pop.get("X"))
