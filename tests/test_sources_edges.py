"""Signal sources at their edges, scalar and stacked, against their definitions typed in."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pyco import Constant, Schedule, SineBurst, Step
from pyco.blocks.stack import stack_blocks


def test_schedule_at_and_around_its_change_times():
    s = Schedule({"m": [(0.2, 0.5), (0.1, 0.4)], "h": [(0.0, 0.06), (0.3, 0.05)]})
    assert s.outputs == ("m", "h")
    assert s.outputs_at(0.0, [], []) == [0.4, 0.06]  # before the first time: the first value
    assert s.outputs_at(0.1 - 1e-9, [], []) == [0.4, 0.06]
    assert s.outputs_at(0.2 - 1e-13, [], []) == [0.5, 0.06]  # a grid point a rounding error early counts
    assert s.outputs_at(0.2, [], []) == [0.5, 0.06]
    assert s.outputs_at(0.3, [], []) == [0.5, 0.05]
    assert s.outputs_at(99.0, [], []) == [0.5, 0.05]
    assert s.change_times() == [0.0, 0.1, 0.2, 0.3]
    with pytest.raises(ValueError, match=r"^Schedule: no values for 'm'$"):
        Schedule({"m": []})


def test_step_at_its_time():
    s = Step("u", time=0.3, after=2.0)
    assert s.outputs_at(0.3 - 1e-13, [], []) == [2.0] and s.outputs_at(0.3 - 1e-9, [], []) == [0.0]
    stacked = stack_blocks([Step("u", time=0.1, after=1.0, before=-1.0), Step("u", time=0.2, after=3.0, before=-3.0)])
    for t, want in [(0.0, [-1, -3]), (0.1, [1, -3]), (0.15, [1, -3]), (0.2 - 1e-13, [1, 3]), (0.5, [1, 3])]:
        np.testing.assert_array_equal(stacked.outputs_at(t, [], [])[0], want)


def test_sine_burst_scalar_and_stacked():
    b = SineBurst(amplitude=2.0, start=1.0, half_period=0.5, duration=0.75)
    assert b.outputs == ("d",)
    for t in (1.0, 1.75, 0.9, 2.0):
        assert b.outputs_at(t, [], []) == [0.0]  # open interval: zero at both ends
    for t in (1.1, 1.25, 1.5, 1.7):
        assert b.outputs_at(t, [], [])[0] == pytest.approx(2.0 * math.sin((t - 1.0) * math.pi / 0.5), abs=1e-15)
    stacked = stack_blocks([SineBurst("d", 1.0, 0.0, 0.1, 0.2), SineBurst("d", -2.0, 0.5, 0.25, 0.3)])
    for t in (0.0, 0.05, 0.2, 0.55, 0.8, 0.7):
        want = [1.0 * math.sin(t * math.pi / 0.1) if 0.0 < t < 0.2 else 0.0,
                -2.0 * math.sin((t - 0.5) * math.pi / 0.25) if 0.5 < t < 0.8 else 0.0]
        np.testing.assert_allclose(stacked.outputs_at(t, [], [])[0], want, rtol=0, atol=1e-15)


def test_constant_scalar_and_stacked():
    assert Constant("u", -2).outputs_at(1.0, [], []) == [-2.0]
    np.testing.assert_array_equal(stack_blocks([Constant("u", 1), Constant("u", 2)]).outputs_at(0.0, [], [])[0], [1, 2])
