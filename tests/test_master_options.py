"""Run settings that change what a run does: the divergence bound on both sides, the integrator
tolerance. Each against an independent reference (scipy on Eq. 9, fmpy's own simulation)."""

from __future__ import annotations

import fmpy
import numpy as np
import pytest

from pyco import Master, Plant, RunSettings, StateFeedback, Status
from pyco.batch import BatchMaster
from reference import DFJM_PARAMS, DFJM_X0, dfjm_rhs, integrate

STATES = ["theta", "alpha", "theta_dot", "alpha_dot"]
OUTPUTS = STATES + ["tip"]


@pytest.fixture(scope="module")
def plant(dfjm_fmu):
    p = Plant(dfjm_fmu)
    yield p
    p.close()


def _voltage(u: float) -> StateFeedback:
    """A constant voltage (as a stackable block: no gains, an offset)."""
    return StateFeedback(STATES, [0.0] * 4, offset=u)


def _first_exit(u: float, bound: float, step: float, n: int) -> tuple[float, str, float]:
    """scipy: the first communication point at which an output of Eq. 9 under a held u is beyond +/- bound."""
    t = np.arange(n + 1) * step
    x = integrate(lambda _t, x: dfjm_rhs(x, u, 0.0, DFJM_PARAMS), DFJM_X0, t)
    y = np.column_stack([x, x[:, 0] + x[:, 1]])
    k = int(np.argmax((np.abs(y) > bound).any(axis=1)))
    assert k > 0, "the reference never leaves the bound: pick a longer horizon"
    # only on the side of u: a check of one side only would miss one of the two runs
    assert not (np.sign(u) * y < -bound).any()
    j = int(np.argmax(np.abs(y[k])))
    return t[k], OUTPUTS[j], y[k, j]


@pytest.mark.parametrize("u", [5.0, -5.0], ids=["positive", "negative"])
def test_leaving_the_bound_on_either_side_stops_the_run_where_scipy_leaves_it(plant, u):
    step, n, bound = 1e-3, 200, 5.0
    t_exit, first, value = _first_exit(u, bound, step, n)
    assert np.sign(value) == np.sign(u)
    settings = RunSettings(stop_time=n * step, step=step, bound=bound)
    for res in [Master(plant, [_voltage(u)]).run(settings),
                *BatchMaster(plant, [[_voltage(u)], [_voltage(0.1)]]).run([settings] * 2)[:1]]:
        assert res.status is Status.DIVERGED, res
        assert res.stop_time == pytest.approx(t_exit, abs=1e-12)
        assert f"{first} = {value:.6g}" in res.message
        assert len(res.data) == round(t_exit / step)  # rows before the one that left the bound
        assert np.abs(res.data[OUTPUTS].to_numpy()).max() <= bound


def test_a_run_inside_the_bound_is_ok(plant):
    # the same push, a bound just above the largest |output| scipy finds: the run must finish
    step, n = 1e-3, 200
    t = np.arange(n + 1) * step
    x = integrate(lambda _t, x: dfjm_rhs(x, -5.0, 0.0, DFJM_PARAMS), DFJM_X0, t)
    peak = max(np.abs(x).max(), np.abs(x[:, 0] + x[:, 1]).max())
    settings = RunSettings(stop_time=n * step, step=step, bound=peak * 1.001)
    assert Master(plant, [_voltage(-5.0)]).run(settings).ok
    assert BatchMaster(plant, [[_voltage(-5.0)], [_voltage(5.0)]]).run([settings] * 2)[0].ok


def _fmpy_run(fmu, step, tol, theta0):
    res = fmpy.simulate_fmu(str(fmu), stop_time=1.0, output_interval=step, relative_tolerance=tol,
                            start_values={"theta0": theta0}, output=STATES)
    return np.column_stack([res[n] for n in STATES])


def test_integrator_tolerance_reaches_the_fmu(plant, dfjm_fmu):
    # a long communication step, so the FMU's adaptive integrator error shows at a loose tolerance
    step, theta0 = 0.05, 0.3
    x0 = np.array([theta0, 0.0, 0.0, 0.0])
    ref = integrate(lambda _t, x: dfjm_rhs(x, 0.0, 0.0, DFJM_PARAMS), x0, np.arange(21) * step)
    errors = {}
    for tol in (None, 1e-2, 1e-4):
        settings = RunSettings(stop_time=1.0, step=step, tolerance=tol, initial_state={"theta": theta0})
        got = Master(plant, []).run(settings).data[STATES].to_numpy()
        # fmpy's own co-simulation with the same tolerance gives the same trajectory
        np.testing.assert_allclose(got, _fmpy_run(dfjm_fmu, step, tol, theta0), rtol=0, atol=1e-13)
        batched = BatchMaster(plant, [[], []]).run([settings] * 2)
        np.testing.assert_allclose(batched[1].data[STATES].to_numpy(), got, rtol=0, atol=1e-13)
        errors[tol] = np.abs(got - ref).max()
    assert errors[None] < 1e-8  # the FMU's default (1e-10)
    assert errors[1e-4] > 1e-5 and errors[1e-2] > 3 * errors[1e-4]  # a looser tolerance, a larger error
