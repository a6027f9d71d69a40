"""run_together: searches in threads sharing one runner, the first failure stopping them all."""

from __future__ import annotations

import os
import signal
import threading
import time
from dataclasses import dataclass

import numpy as np
import pytest

from pyco import RunSettings, StateFeedback
from pyco.metrics import PENALTY
from pyco.optim import ControllerProblem
from pyco.optim.together import run_together
from pyco.runners import ProcessRunner, RunSpec, SerialRunner
from pyco.runners.base import RunnerClosed

STATES = ["theta", "alpha", "theta_dot", "alpha_dot"]


@dataclass(frozen=True)
class Summary:
    penalised: bool
    f1: float  # peak |theta|
    f2: float  # final |theta|


def summarise(result) -> Summary:
    if not result.ok:
        return Summary(True, PENALTY, PENALTY)
    theta = np.abs(result.data["theta"].to_numpy())
    return Summary(False, float(theta.max()), float(theta[-1]))


class Feedback:
    """A scenario for ControllerProblem: state feedback with gains k1..k4 on the DFJM, 0.3 s."""

    def __init__(self, fmu):
        self.fmu = str(fmu)

    def spec(self, values, tag=None) -> RunSpec:
        k = [values[n] for n in ("k1", "k2", "k3", "k4")]
        return RunSpec(self.fmu, [StateFeedback(STATES, k)], RunSettings(stop_time=0.3, bound=10.0), tag=tag,
                       reduce=summarise)


def nsga2(scenario, runner, seed: int, generations: int = 3):
    """A small NSGA-II search; its archive of (X, F)."""
    from pymoo.algorithms.moo.nsga2 import NSGA2

    problem = ControllerProblem(scenario, ["k1", "k2", "k3", "k4"], [0.0] * 4, [20.0, 5.0, 1.0, 1.0],
                                ("f1", "f2"), runner=runner)
    algorithm = NSGA2(pop_size=8)
    algorithm.setup(problem, termination=("n_gen", generations), seed=seed, verbose=False)
    while algorithm.has_next():
        algorithm.next()
    return np.array(problem.archive_X), np.array(problem.archive_F)


def test_searches_together_find_what_each_finds_alone(dfjm_fmu):
    scenario = Feedback(dfjm_fmu)
    with SerialRunner() as serial:
        alone = [nsga2(scenario, serial, seed) for seed in (1, 2)]
    with ProcessRunner(workers=2) as runner:
        together = run_together([lambda r: nsga2(scenario, r, 1), lambda r: nsga2(scenario, r, 2)], runner)
    for (xa, fa), (xt, ft) in zip(alone, together):
        assert np.array_equal(xa, xt) and np.array_equal(fa, ft)
    assert not np.array_equal(alone[0][1], alone[1][1])  # two different searches, not one twice


def test_a_runner_taking_one_call_at_a_time_runs_the_tasks_in_turn_here(dfjm_fmu):
    where = []
    with SerialRunner() as serial:
        out = run_together([lambda r: where.append(threading.current_thread()) or 1,
                            lambda r: where.append(threading.current_thread()) or 2], serial)
    assert out == [1, 2] and where == [threading.main_thread()] * 2


def _looping(dfjm_fmu, calls: list):
    specs = [RunSpec(str(dfjm_fmu), [StateFeedback(STATES, [0.5, 2.0, 0.1, 0.05])], RunSettings(stop_time=0.2))]

    def task(runner):
        while True:  # a search that would never end on its own
            runner.run(specs, progress=False)
            calls.append(1)
    return task


def test_the_first_failure_stops_the_other_searches_and_is_raised(dfjm_fmu):
    calls: list = []

    def failing(runner):
        while len(calls) < 3:
            time.sleep(0.01)
        raise ValueError("a search's own error")

    with ProcessRunner(workers=2) as runner:
        with pytest.raises(ValueError, match="a search's own error"):
            run_together([_looping(dfjm_fmu, calls), failing], runner)
        n = len(calls)
        time.sleep(0.3)
        assert len(calls) == n  # the looping search has stopped, not just been abandoned


def test_ctrl_c_while_waiting_stops_the_searches_then_goes_on_up(dfjm_fmu):
    calls: list = []
    threading.Timer(1.0, os.kill, (os.getpid(), signal.SIGINT)).start()
    with ProcessRunner(workers=2) as runner:
        with pytest.raises(KeyboardInterrupt):
            run_together([_looping(dfjm_fmu, calls), _looping(dfjm_fmu, [])], runner)
        n = len(calls)
        time.sleep(0.3)
        assert n > 0 and len(calls) == n


def test_a_stopped_search_refuses_its_next_call(dfjm_fmu):
    # the sibling failed while this one was between calls: its next call must not start new runs
    stop_now = threading.Event()
    seen: list = []

    def slow_between_calls(runner):
        stop_now.wait(10)
        time.sleep(0.2)  # the failure happens meanwhile
        try:
            runner.run([], progress=False)
        except RunnerClosed as exc:
            seen.append(exc)
            raise

    def failing(runner):
        stop_now.set()
        raise RuntimeError("boom")

    with ProcessRunner(workers=1) as runner:
        with pytest.raises(RuntimeError, match="boom"):
            run_together([slow_between_calls, failing], runner)
    assert seen and "another search of this study stopped" in str(seen[0])
