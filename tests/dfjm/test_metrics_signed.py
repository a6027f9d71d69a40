"""The metrics on short signed, asymmetric signals, against values worked out by hand.

Each signal changes sign and has its largest magnitude on the negative side, and theta, alpha, u and
v_cmd all differ, so a dropped ``abs``, a swapped signal or an off-by-one index changes the number.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from pyco.dfjm.metrics import effort, iae, metrics, overshoot, settling_time
from pyco.metrics import PENALTY
from pyco.result import Result, Status

T = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
THETA = np.array([-2.0, 1.0, -3.0, 0.5, 0.0])
ALPHA = np.array([0.0, 0.5, -1.0, 0.25, 0.0])
U = np.array([-1.0, 2.0, -3.0, 0.5, -4.0])
V_CMD = np.array([10.0, -20.0, 5.0, 0.0, 1.0])


def _data():
    return pd.DataFrame({"time": T, "theta": THETA, "alpha": ALPHA, "u": U, "v_cmd": V_CMD})


def test_iae_is_the_trapezoid_of_the_magnitude():
    # |theta| = 2, 1, 3, 0.5, 0: (2+1)/2 + (1+3)/2 + (3+0.5)/2 + (0.5+0)/2
    assert iae(_data(), "theta") == 1.5 + 2.0 + 1.75 + 0.25
    # |alpha| = 0, 0.5, 1, 0.25, 0: 0.25 + 0.75 + 0.625 + 0.125
    assert iae(_data(), "alpha") == 1.75


def test_effort_holds_the_magnitude_over_each_step_and_adds_the_peak():
    # |u| held over [t_k, t_k+1): 1 + 2 + 3 + 0.5, the last sample only in the peak, max |u| = 4
    assert effort(_data(), "u") == 6.5 + 4.0
    assert effort(_data(), "v_cmd") == (10 + 20 + 5 + 0) + 20
    assert effort(_data().iloc[:1], "u") == 1.0  # one point: no interval, only the peak
    assert effort(_data().iloc[:0], "u") == 0.0


def test_effort_with_uneven_steps():
    d = pd.DataFrame({"time": [0.0, 0.5, 2.0], "u": [-4.0, 1.0, -6.0]})
    assert effort(d, "u") == 4.0 * 0.5 + 1.0 * 1.5 + 6.0


def test_settling_time_is_the_point_after_the_last_one_outside_the_band():
    # |theta| > 0.6 at t = 0, 1, 2; inside from t = 3 on
    assert settling_time(_data(), "theta", band=0.6) == 3.0
    # |theta| > 0.4 also at t = 3 (0.5): settles at t = 4
    assert settling_time(_data(), "theta", band=0.4) == 4.0
    # still outside at the end: the stop time
    assert settling_time(_data(), "u", band=0.6) == 4.0
    assert settling_time(_data(), "alpha", band=2.0) == 0.0  # never outside


def test_overshoot_is_the_excursion_past_zero_opposite_the_start():
    assert overshoot(_data(), "theta") == 1.0  # starts negative: the largest positive value
    assert overshoot(_data(), "v_cmd") == 20.0  # starts positive: the largest negative magnitude
    # alpha starts at 0: its peak magnitude, which is on the negative side
    assert overshoot(_data(), "alpha") == 1.0
    mono = pd.DataFrame({"time": T, "theta": [-2.0, -1.0, -0.5, -0.1, 0.0]})
    assert overshoot(mono, "theta") == 0.0  # never past zero
    assert overshoot(mono.iloc[:0], "theta") == 0.0


def test_metrics_of_a_run_combine_them():
    r = Result(status=Status.OK, stop_time=4.0, data=_data(), step=1.0)
    m = metrics(r, band=0.6)
    assert m.f1 == 5.5 + 1.75
    assert m.f2 == 55.0 and m.f2_volts == 10.5
    assert m.f3 == 5.5 + 1.75 + 55.0
    assert (m.settling_time_theta, m.settling_time_alpha) == (3.0, 3.0)
    assert (m.overshoot_theta, m.overshoot_alpha) == (1.0, 1.0)
    assert m.status == "ok" and m.stop_time == 4.0 and not m.penalised
    # other command names, and no control recorded at all: zero effort
    assert metrics(r, command="u", voltage="v_cmd").f2 == 10.5
    bare = Result(status=Status.OK, stop_time=4.0, data=_data()[["time", "theta", "alpha"]], step=1.0)
    assert metrics(bare).f2 == 0.0 and metrics(bare).f2_volts == 0.0 and metrics(bare).f3 == 7.25


@pytest.mark.parametrize("status", [Status.DIVERGED, Status.TIMEOUT, Status.FMU_ERROR])
def test_unfinished_runs_get_the_penalty(status):
    m = metrics(Result(status=status, stop_time=2.0, data=_data(), step=1.0))
    assert m.penalised and m.status == status.value and m.stop_time == 2.0
    assert (m.f1, m.f2, m.f2_volts, m.f3) == (PENALTY,) * 4 and PENALTY == 1e9
    assert all(math.isnan(v) for v in (m.settling_time_theta, m.settling_time_alpha, m.overshoot_theta,
                                      m.overshoot_alpha))



def test_the_default_band_is_two_percent_of_the_initial_offset():
    from pyco.dfjm.metrics import DEFAULT_BAND

    assert DEFAULT_BAND == pytest.approx(0.02 * math.pi / 180, rel=1e-15)  # 3.49e-4 rad
    d = pd.DataFrame({"time": T, "theta": [-0.0174, 0.001, -0.0004, 0.0003, 0.0],
                      "alpha": [0.0, 0.0004, -0.00036, 0.0, 0.0]})
    assert settling_time(d, "theta") == 3.0  # |theta| = 4e-4 > 3.49e-4 at t = 2, 3e-4 inside from t = 3
    assert settling_time(d, "alpha") == 3.0
    m = metrics(Result(status=Status.OK, stop_time=4.0, data=d, step=1.0))
    assert (m.settling_time_theta, m.settling_time_alpha) == (3.0, 3.0)
    assert m.as_dict()["settling_time_theta"] == 3.0 and set(m.as_dict()) == {
        "f1", "f2", "f2_volts", "f3", "settling_time_theta", "settling_time_alpha", "overshoot_theta",
        "overshoot_alpha", "status", "stop_time"}


def test_a_sample_on_the_band_is_inside_it():
    # |theta| = 0.5 at t = 3 equals the band: inside ("exceeds" is strict)
    assert settling_time(_data(), "theta", band=0.5) == 3.0
