"""The lockstep sample search: an interrupted search resumes to the same result."""

from __future__ import annotations

import numpy as np
import pytest

from pyco.dfjm import DESIGN_VARIABLES
from pyco.dfjm.samples import optimise_samples
from pyco.runners import SerialRunner
from pyco.dfjm.scenario import Scenario

POINTS = np.array([[0.39, 0.058], [0.42, 0.062]])
LO = [0, 0, 0, 0, 0, 0, 0, 0, 0.01]
HI = [1000, 1000, 1000, 1000, 400, 400, 10, 10000, 100]
KW = dict(pop=3, ga_generations=1, pso_iterations=2, seed=5)


class Stop(Exception):
    pass


def test_interrupted_search_resumes_to_the_same_bests(tmp_path):
    scenario = Scenario(stop_time=0.2)
    with SerialRunner() as runner:
        full = optimise_samples(POINTS, scenario, DESIGN_VARIABLES, LO, HI, runner, tmp_path / "a.pkl", **KW)

        def interrupt(step, total, searches):
            if step == 2:
                raise Stop

        with pytest.raises(Stop):
            optimise_samples(POINTS, scenario, DESIGN_VARIABLES, LO, HI, runner, tmp_path / "b.pkl", **KW,
                             on_iteration=interrupt)
        resumed = optimise_samples(POINTS, scenario, DESIGN_VARIABLES, LO, HI, runner, tmp_path / "b.pkl", **KW,
                                   resume=True)
    assert all(s.done for s in resumed)
    for a, b in zip(full, resumed):
        xa, fa = a.best
        xb, fb = b.best
        assert fa == fb and np.array_equal(xa, xb)
        assert a.history == b.history
    # every sample's best is a finished run at that sample's (m, h)
    assert all(np.isfinite(s.best[1]) and s.best[1] < 1e9 for s in full)
