"""Recording and decimation: a decimated run is the full run's rows [::k], at the right times.

The full run is itself held to the independent scipy reference (ZOH plant, Euler block states), so
a decimation that leaks into the dynamics (an Euler step of ``h * k``) or a phase-shifted or
truncated record shows against both.
"""

from __future__ import annotations

import numpy as np
import pytest

from pyco import Block, Master, Plant, RunSettings, StateFeedback
from pyco.batch import BatchMaster
from reference import DFJM_PARAMS, DFJM_X0, dfjm_rhs, zoh_closed_loop

STATES = ["theta", "alpha", "theta_dot", "alpha_dot"]
GAINS = [1.0, 2.0, 0.1, 0.05]
STEP, N = 2e-3, 100


class Integrator(Block):
    """u = -K x - ki z, z' = theta + c: a block state, so the Euler step size shows in the run."""

    inputs = tuple(STATES)
    outputs = ("u", "z_out")
    recorded = ("z_out",)
    states = ("z",)

    def __init__(self, ki: float, c: float = 0.0):
        self.ki, self.c = ki, c

    def initial_state(self):
        return [0.02]

    def _outputs(self, t, x, u):
        return (-sum(k * v for k, v in zip(GAINS, u)) - self.ki * x[0], x[0])

    def _derivatives(self, t, x, u):
        return (u[0] + self.c,)


@pytest.fixture(scope="module")
def plant(dfjm_fmu):
    p = Plant(dfjm_fmu)
    yield p
    p.close()


def _reference(ki=5.0, c=0.0):
    def control(t, x, z, p):
        return -float(np.dot(GAINS, x)) - ki * z[0], [x[0] + c]

    xs, us = zoh_closed_loop(lambda x, u, p: dfjm_rhs(x, u, 0.0, DFJM_PARAMS), control, DFJM_X0, STEP, N, z0=[0.02])
    return xs, us


def _expected_rows(n: int, k: int) -> np.ndarray:
    """Communication points a decimation of k records: 0, k, 2k, ... and always the last one, n."""
    rows = list(range(0, n + 1, k))
    if rows[-1] != n:
        rows.append(n)
    return np.array(rows)


@pytest.fixture(scope="module")
def full(plant):
    res = Master(plant, [Integrator(5.0)]).run(RunSettings(stop_time=N * STEP, step=STEP))
    assert res.ok, res.message
    xs, us = _reference()
    # the undecimated run is right: it is what the decimated ones are compared with
    assert len(res.data) == N + 1
    assert np.abs(res.data[STATES].to_numpy() - xs).max() < 1e-8
    assert np.abs(res.data["u"].to_numpy() - us).max() < 1e-8
    return res


@pytest.mark.parametrize("k", [1, 3, 7, 10, 100, 150])  # 3 and 7 do not divide 100; 150 > n
def test_decimated_run_is_the_full_run_sampled(plant, full, k):
    res = Master(plant, [Integrator(5.0)]).run(RunSettings(stop_time=N * STEP, step=STEP, decimation=k))
    assert res.ok, res.message
    rows = _expected_rows(N, k)
    assert list(res.data.columns) == list(full.data.columns)
    np.testing.assert_array_equal(res.data.drop(columns="time").to_numpy(),
                                  full.data.drop(columns="time").to_numpy()[rows])
    # times are the communication points themselves: t = 0 first, the stop time last
    np.testing.assert_allclose(res.data["time"].to_numpy(), rows * STEP, rtol=0, atol=1e-15)
    assert res.data["time"].iloc[0] == 0.0 and res.data["theta"].iloc[0] == DFJM_X0[0]
    assert res.data["time"].iloc[-1] == pytest.approx(N * STEP, abs=1e-15)
    # decimation changes the record only: the final block state is the undecimated run's
    assert res.block_states == full.block_states


def test_decimation_with_a_start_time_keeps_the_grid(plant):
    t0 = 0.5
    res = Master(plant, [StateFeedback(STATES, GAINS)]).run(
        RunSettings(start_time=t0, stop_time=t0 + 20 * STEP, step=STEP, decimation=6))
    assert res.ok, res.message
    np.testing.assert_allclose(res.data["time"].to_numpy(), t0 + np.array([0, 6, 12, 18, 20]) * STEP,
                               rtol=0, atol=1e-12)


@pytest.mark.parametrize("k", [1, 7])
def test_batched_decimation_is_the_scalar_full_run_sampled(plant, full, k):
    runs = [[Integrator(5.0)], [Integrator(3.0, c=0.01)]]
    settings = [RunSettings(stop_time=N * STEP, step=STEP, decimation=k)] * 2
    batched = BatchMaster(plant, runs).run(settings)
    rows = _expected_rows(N, k)
    other = Master(plant, runs[1]).run(RunSettings(stop_time=N * STEP, step=STEP))
    for res, ref in zip(batched, [full, other]):
        assert res.ok, res.message
        np.testing.assert_allclose(res.data.drop(columns="time").to_numpy(),
                                   ref.data.drop(columns="time").to_numpy()[rows], rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(res.data["time"].to_numpy(), rows * STEP, rtol=0, atol=1e-15)
        np.testing.assert_allclose(res.block_states[0], ref.block_states[0], rtol=1e-12, atol=0)
    # the second instance is its own closed loop, checked against its own reference
    xs, _ = _reference(ki=3.0, c=0.01)
    assert np.abs(other.data[STATES].to_numpy() - xs).max() < 1e-8
    assert np.abs(other.data[STATES].to_numpy() - full.data[STATES].to_numpy()).max() > 1e-6


def test_record_selection_keeps_the_order_asked_for(plant, full):
    res = Master(plant, [Integrator(5.0)]).run(RunSettings(stop_time=N * STEP, step=STEP, record=["u", "theta", "m"]))
    assert list(res.data.columns) == ["time", "u", "theta", "m"]
    np.testing.assert_array_equal(res.data[["u", "theta"]].to_numpy(), full.data[["u", "theta"]].to_numpy())
    assert (res.data["m"] == DFJM_PARAMS["m"]).all()
