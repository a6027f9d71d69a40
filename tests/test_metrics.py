"""The generic measures against hand-computed trapezoids and the issue's definitions."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from pyco.metrics import (PENALTY, effort, iae, ise, itae, overshoot, peak_u, settling_time, tracking_metrics,
                          trapezoid)

T = np.array([0.0, 1.0, 2.0])
E = np.array([1.0, -1.0, 0.5])


def test_integrals_are_trapezoids_by_hand():
    assert iae(T, E) == 1.75  # (1 + 1)/2 + (1 + 0.5)/2
    assert ise(T, E) == 1.625  # (1 + 1)/2 + (1 + 0.25)/2
    assert itae(T, E) == 1.5  # t|e| = 0, 1, 1
    assert effort(T, np.array([2.0, -2.0, 0.0])) == 3.0
    assert peak_u(np.array([0.5, -2.5, 1.0])) == 2.5
    assert trapezoid(np.array([3.0]), np.array([0.0])) == 0.0


def test_a_linear_error_integrates_exactly():
    t = np.linspace(0, 4, 9)
    assert iae(t, 1 - t / 4) == pytest.approx(2.0, rel=1e-15)


def test_overshoot_is_a_fraction_of_the_step_beyond_the_final_reference():
    t = np.arange(4.0)
    assert overshoot(t, np.array([0.0, 1.2, 0.9, 1.0]), final=1.0, step=1.0) == pytest.approx(0.2)
    assert overshoot(t, np.array([0.0, 1.2, 0.9, 1.0]), final=1.0, step=2.0) == pytest.approx(0.1)
    # a step down overshoots below the final value
    assert overshoot(t, np.array([1.0, -0.1, 0.05, 0.0]), final=0.0, step=-1.0) == pytest.approx(0.1)
    assert overshoot(t, np.array([0.0, 0.5, 0.9, 1.0]), final=1.0, step=1.0) == 0.0
    # before the step nothing counts
    assert overshoot(t, np.array([5.0, 0.5, 0.9, 1.0]), final=1.0, step=1.0, at=1.0) == 0.0


def test_settling_time_within_two_percent_of_the_step():
    t = np.arange(6.0)
    e = np.array([1.0, 0.5, 0.03, 0.01, 0.019, 0.0])
    assert settling_time(t, e, step=1.0) == 3.0  # last outside |e| <= 0.02 at t = 2
    assert settling_time(t, e, step=2.0) == 2.0  # band 0.04
    assert settling_time(t, e, step=1.0, at=1.0) == 2.0  # measured from the step
    assert settling_time(t, np.array([1.0, 0.5, 0.0, 0.0, 0.0, 0.03]), step=1.0) == math.inf
    assert settling_time(t, np.zeros(6), step=1.0) == 0.0


def test_tracking_metrics_use_e_equal_r_minus_y_and_penalise_failures():
    t = np.array([0.0, 1.0, 2.0])
    r = np.array([1.0, 1.0, 1.0])
    y = r - E
    m = tracking_metrics(t, r, y, np.array([2.0, -2.0, 0.0]), final=1.0, step=1.0)
    assert (m.iae, m.ise, m.itae, m.effort, m.peak_u) == (1.75, 1.625, 1.5, 3.0, 2.0)
    assert m.overshoot == pytest.approx(1.0) and m.settling_time == math.inf and not m.penalised
    bad = tracking_metrics([], [], [], [], status="diverged", stop_time=0.3, message="left the bound")
    assert bad.penalised and bad.status == "diverged"
    assert all(getattr(bad, k) == PENALTY for k in ("iae", "ise", "itae", "effort", "peak_u", "overshoot",
                                                    "settling_time"))


def test_tracking_metrics_as_a_dict_are_every_field_by_name():
    m = tracking_metrics(np.array([0.0, 1.0, 2.0]), np.ones(3), 1.0 - E, np.array([2.0, -2.0, 0.0]), final=1.0, step=1.0)
    d = m.as_dict()
    assert list(d) == [f.name for f in dataclasses.fields(m)]
    assert all(d[k] == getattr(m, k) or (d[k] != d[k] and getattr(m, k) != getattr(m, k)) for k in d)  # NaN too
    assert (d["iae"], d["peak_u"]) == (1.75, 2.0)


def test_a_regulation_measures_overshoot_and_settling_against_the_initial_deviation():
    t = np.arange(5.0)
    y = np.array([-0.1, -0.02, 0.01, 0.001, 0.0])  # from -0.1 back to the constant reference 0
    m = tracking_metrics(t, np.zeros(5), y, np.zeros(5), final=0.0)
    assert m.overshoot == pytest.approx(0.1)  # 0.01 beyond 0, a tenth of the initial 0.1
    assert m.settling_time == 3.0  # |e| <= 0.002 from t = 3 on
    on = tracking_metrics(t, np.zeros(5), np.zeros(5), np.zeros(5), final=0.0)
    assert math.isnan(on.overshoot) and math.isnan(on.settling_time)


def test_overshoot_and_settling_count_the_point_at_the_step_and_the_band_edge():
    # the largest excursion sits exactly at the step time: it counts (t >= at)
    t = np.array([0.0, 1.0, 2.0, 3.0])
    assert overshoot(t, np.array([0.0, 1.5, 1.2, 1.0]), final=1.0, step=1.0, at=1.0) == 0.5
    # |e| exactly on the band's edge is inside it: band 0.25 of a step of 2 is 0.5
    e = np.array([1.0, 0.5, 0.5, 0.0])
    assert settling_time(t, e, step=2.0, band=0.25) == 1.0  # outside only at t = 0; settled from t = 1
    assert settling_time(t, np.array([1.0, 0.6, 0.5, 0.0]), step=2.0, band=0.25) == 2.0


def test_a_failed_run_is_penalised_even_with_data_and_final_is_the_reference_given():
    t = np.array([0.0, 1.0, 2.0])
    bad = tracking_metrics(t, np.ones(3), np.zeros(3), np.zeros(3), status="timeout", stop_time=2.0)
    assert bad.penalised and bad.iae == PENALTY and bad.status == "timeout"
    # overshoot against final = 2 (given), not the recorded reference's last value 1: y = 1.5 stays below 2
    m = tracking_metrics(t, np.ones(3), np.array([0.0, 1.5, 1.5]), np.zeros(3), final=2.0, step=1.0)
    assert m.overshoot == 0.0
    m_default = tracking_metrics(t, np.ones(3), np.array([0.0, 1.5, 1.5]), np.zeros(3), step=1.0)
    assert m_default.overshoot == 0.5
