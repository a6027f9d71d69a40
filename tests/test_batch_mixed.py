"""Batches whose instances differ (parameters, initial states, schedules, sources) equal scalar runs.

Every instance gets values of its own, so a batched path that uses instance 0's value for all, or
that takes a step one point late, differs from the one-by-one scalar runs (which the scalar tests
hold to scipy references). The instances are also checked to differ from each other, so equality
with their own scalar run means something.
"""

from __future__ import annotations

import numpy as np
import pytest

from pyco import Constant, Master, Plant, RunSettings, SineBurst, StateFeedback, Step, Status
from pyco.batch import BatchMaster
from pyco.dfjm import FBLController

STATES = ["theta", "alpha", "theta_dot", "alpha_dot"]
GAINS = [1.0, 2.0, 0.1, 0.05]


@pytest.fixture(scope="module")
def plant(dfjm_fmu):
    p = Plant(dfjm_fmu)
    yield p
    p.close()


def _assert_same(scalar, batched, tol=1e-12):
    for i, (a, b) in enumerate(zip(scalar, batched)):
        assert a.status == b.status and a.stop_time == b.stop_time, i
        assert list(a.data.columns) == list(b.data.columns) and a.data.shape == b.data.shape, i
        np.testing.assert_allclose(b.data.to_numpy(), a.data.to_numpy(), rtol=tol, atol=tol, err_msg=f"instance {i}")
        assert a.block_states.keys() == b.block_states.keys()
        for k in a.block_states:
            np.testing.assert_allclose(b.block_states[k], a.block_states[k], rtol=tol, atol=0)


def _assert_all_differ(results, signal="theta", by=1e-6):
    for i in range(len(results)):
        for j in range(i + 1, len(results)):
            d = np.abs(results[i].data[signal].to_numpy() - results[j].data[signal].to_numpy()).max()
            assert d > by, f"instances {i} and {j} give the same {signal}: the test would not see a mix-up"


def _runs():
    """Four closed loops, each with its own gains, push (step time and levels) and m and h."""
    runs = []
    for i in range(4):
        runs.append([
            FBLController(40 + 7 * i, 90 - 5 * i, 60 + 3 * i, 12 + i),
            Step("d", time=0.1 + 0.05 * i, after=0.5 + 0.3 * i, before=-0.2 * i),  # on the grid: 0.1, 0.15, ...
            # a parameter schedule of its own (a Schedule's change times cannot differ within a batch)
            Step("m", time=0.2 + 0.04 * i, after=0.41 + 0.004 * i, before=0.403 - 0.005 * i),
            Constant("h", 0.057 + 0.001 * i),
        ])
    return runs


def _settings(stop=0.5, **kw):
    return [RunSettings(stop_time=stop, step=1e-3, parameters={"K_s": 1.2485 * (1 + 0.05 * i), "B_eq": 0.004 + 0.001 * i},
                        initial_state={"theta": -0.01 - 0.004 * i, "alpha_dot": 0.01 * i}, **kw) for i in range(4)]


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled-helper", "python-loop"])
def test_instances_with_their_own_values_equal_their_scalar_runs(plant, compiled):
    runs, settings = _runs(), _settings(record=STATES + ["u", "d", "m", "h", "K_s", "N1"])
    scalar = [Master(plant, r).run(s) for r, s in zip(runs, settings)]
    assert all(r.ok for r in scalar), [r.message for r in scalar]
    batched = BatchMaster(plant, runs).run(settings, compiled=compiled)
    _assert_same(scalar, batched)
    _assert_all_differ(batched)
    # what each instance was given, read back from its own record
    for i, res in enumerate(batched):
        d = res.data
        assert d["theta"].iloc[0] == -0.01 - 0.004 * i and d["alpha_dot"].iloc[0] == pytest.approx(0.01 * i, abs=0)
        assert (d["K_s"] == 1.2485 * (1 + 0.05 * i)).all() and (d["h"] == 0.057 + 0.001 * i).all()
        m_change = 0.2 + 0.04 * i
        assert (d["m"][d["time"] < m_change - 1e-9] == 0.403 - 0.005 * i).all()
        assert (d["m"][d["time"] > m_change - 1e-9] == 0.41 + 0.004 * i).all()
        # N1 = -K_s (J_eq + J_l) / (J_eq J_l): the FMU's derived parameter follows this instance's K_s
        assert d["N1"].iloc[-1] == pytest.approx(-1.2485 * (1 + 0.05 * i) * (0.0026 + 0.0035) / (0.0026 * 0.0035),
                                                 rel=1e-12)


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled-helper", "python-loop"])
def test_batched_step_switches_at_each_instances_own_time(plant, compiled):
    times = [0.01, 0.013, 0.02, 0.0205]  # on the grid, and one between two points (taken at the next)
    runs = [[Step("u", time=t, after=1.0 + i, before=-0.5 * i), Constant("d", 0.1 * i)] for i, t in enumerate(times)]
    settings = [RunSettings(stop_time=0.03, step=1e-3, record=["u", "d", "theta"])] * 4
    batched = BatchMaster(plant, runs).run(settings, compiled=compiled)
    scalar = [Master(plant, r).run(s) for r, s in zip(runs, settings)]
    _assert_same(scalar, batched)
    grid = np.arange(31) * 1e-3
    for i, (t_step, res) in enumerate(zip(times, batched)):
        # Step's definition typed in: ``before`` until the first grid point t >= time, ``after`` from it on
        k_first = int(np.ceil(t_step / 1e-3 - 1e-9))
        want = np.where(np.arange(31) >= k_first, 1.0 + i, -0.5 * i)
        np.testing.assert_array_equal(res.data["u"].to_numpy(), want)
        np.testing.assert_array_equal(res.data["d"].to_numpy(), np.full(31, 0.1 * i))
        np.testing.assert_allclose(res.data["time"].to_numpy(), grid, rtol=0, atol=1e-15)


def test_batched_sine_bursts_with_their_own_start(plant):
    starts = [0.005, 0.012, 0.02]
    runs = [[SineBurst("d", amplitude=0.7 + 0.1 * i, start=s, half_period=0.004, duration=0.008),
             StateFeedback(STATES, GAINS)] for i, s in enumerate(starts)]
    settings = [RunSettings(stop_time=0.04, step=1e-3, record=["d", "u", "theta"])] * 3
    batched = BatchMaster(plant, runs).run(settings)
    _assert_same([Master(plant, r).run(s) for r, s in zip(runs, settings)], batched)
    t = np.arange(41) * 1e-3
    for i, (s, res) in enumerate(zip(starts, batched)):
        on = (t > s) & (t < s + 0.008)
        want = np.where(on, (0.7 + 0.1 * i) * np.sin((t - s) * np.pi / 0.004), 0.0)
        np.testing.assert_allclose(res.data["d"].to_numpy(), want, rtol=0, atol=1e-12)
    _assert_all_differ(batched, "d", by=0.1)


def test_instances_that_stop_at_different_steps_keep_their_own_rows(plant):
    # instance 0 runs away first, instance 2 later, instance 1 finishes: each keeps its rows up to its stop
    runs = [[StateFeedback(STATES, [0, 0, 0, 0], offset=5.0)], [StateFeedback(STATES, GAINS)],
            [StateFeedback(STATES, [0, 0, 0, 0], offset=-3.0)]]
    settings = [RunSettings(stop_time=1.0, step=1e-3, bound=2.0)] * 3
    batched = BatchMaster(plant, runs).run(settings)
    scalar = [Master(plant, r).run(s) for r, s in zip(runs, settings)]
    assert [r.status for r in scalar] == [Status.DIVERGED, Status.OK, Status.DIVERGED]
    assert scalar[0].stop_time < scalar[2].stop_time < 1.0
    _assert_same(scalar, batched)
