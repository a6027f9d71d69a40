"""Metrics against analytic values on synthetic results."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from pyco.dfjm.metrics import PENALTY, DEFAULT_BAND, effort, iae, metrics, overshoot, settling_time
from pyco.result import Result, Status


def _result(t, **signals):
    return Result(status=Status.OK, stop_time=float(t[-1]), data=pd.DataFrame({"time": t, **signals}), step=t[1] - t[0])


T = np.linspace(0, 15, 15001)


def test_iae_of_an_exponential():
    r = _result(T, theta=-0.1 * np.exp(-2 * T), alpha=0.0 * T)
    assert iae(r.data, "theta") == pytest.approx(0.05 * (1 - math.exp(-30)), rel=1e-6)


def test_effort_is_exact_for_a_held_input():
    u = np.where(T < 1.0, 2.0, 0.0)  # 2 held over [0, 1)
    r = _result(T, u=u)
    assert effort(r.data, "u") == pytest.approx(2.0 * 1.0 + 2.0, rel=1e-12)


def test_settling_time_and_overshoot():
    theta = -math.pi / 180 * np.exp(-3 * T) * np.cos(10 * T)
    r = _result(T, theta=theta)
    ts = settling_time(r.data, "theta")
    # the envelope pi/180 e^{-3t} crosses the 2 % band at t = ln(50)/3
    assert ts <= math.log(50) / 3 + 1e-3 and ts > math.log(50) / 3 - 0.2
    assert abs(theta[T >= ts]).max() <= DEFAULT_BAND
    assert overshoot(r.data, "theta") == pytest.approx(np.max(theta), rel=1e-12)  # past zero, upwards
    alpha = 0.003 * np.sin(T) * np.exp(-T)
    assert overshoot(_result(T, alpha=alpha).data, "alpha") == pytest.approx(np.abs(alpha).max())


def test_objectives_combine_as_eqs_72_to_74():
    r = _result(T, theta=-0.01 * np.exp(-T), alpha=0.02 * np.exp(-2 * T), u=np.full_like(T, 0.5),
                v_cmd=np.full_like(T, 100.0))
    m = metrics(r)
    assert m.f1 == pytest.approx(0.01 + 0.01, rel=1e-5)
    assert m.f2 == pytest.approx(100 * 15 + 100, rel=1e-9)
    assert m.f2_volts == pytest.approx(0.5 * 15 + 0.5, rel=1e-9)
    assert m.f3 == pytest.approx(m.f1 + m.f2)


def test_a_frame_with_text_or_int_columns_scores_as_its_float_columns_alone():
    # metrics() reads a numeric frame as one array and any other column by column: both ways must
    # give the same values, bit for bit
    rng = np.random.default_rng(5)
    base = dict(theta=rng.standard_normal(len(T)), alpha=rng.standard_normal(len(T)),
                u=rng.standard_normal(len(T)), v_cmd=rng.standard_normal(len(T)))
    plain = metrics(_result(T, **base))
    assert metrics(_result(T, **base, mode=np.array(["a"] * len(T), dtype=object))) == plain
    assert metrics(_result(T, **base, count=np.arange(len(T)))) == plain
    ints = dict(base, u=rng.integers(-5, 5, len(T)))
    as_float = dict(ints, u=ints["u"].astype(float))
    assert metrics(_result(T, **ints)) == metrics(_result(T, **as_float))
    # a float32 column keeps its own arithmetic: its f2 is the float32 computation, not float64's
    single = dict(base, v_cmd=base["v_cmd"].astype(np.float32))
    u32 = np.abs(single["v_cmd"])
    assert metrics(_result(T, **single)).f2 == float(np.sum(u32[:-1] * np.diff(T)) + u32.max())


def test_unfinished_runs_are_penalised():
    r = _result(T[:10], theta=T[:10], alpha=T[:10])
    r.status = Status.DIVERGED
    m = metrics(r)
    assert m.penalised and m.f1 == m.f2 == m.f3 == PENALTY and math.isnan(m.settling_time_theta)


def _same_metrics(a, b):
    for x, y in zip(a.as_dict().values(), b.as_dict().values()):
        assert x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y))


@pytest.mark.parametrize("controller, values", [
    ("arsmc-fbl", dict(k1=315.7167, k2=558.7352, k3=34.8271, k4=13.0941, lam=9.4526, K0=4678.4326, phi0=49.6325,
                       gamma1=275.2667, gamma2=42.5641)),
    ("fbl", dict(k1=200.0, k2=300.0, k3=30.0, k4=8.0)),
    ("none", {}),
])
def test_a_study_run_records_only_what_the_metrics_read_and_scores_the_same(controller, values):
    """Studies record theta, alpha and the commands only (a third of the batch's time per step): the
    metrics must equal those of the fully recorded run, field for field."""
    from dataclasses import replace

    from pyco.runners import run_many
    from pyco.dfjm.scenario import Scenario

    sc = replace(Scenario(controller=controller), stop_time=2.0)
    lean, full = sc.spec(values), sc.spec(values, keep_data=True)
    assert lean.settings.record == (["theta", "alpha", "v_cmd", "u"] if controller != "none" else ["theta", "alpha"])
    assert full.settings.record is None
    a, b = run_many([lean, full], progress=False)
    assert b.data.shape[1] > 5 and a.status is b.status
    _same_metrics(a.summary, b.summary)
