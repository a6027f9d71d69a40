"""Signal sources and the block contract, against their definitions."""

from __future__ import annotations

import math

import pytest

from pyco import Block, BlockContractError, Constant, Schedule, SineBurst, Step


def test_sine_burst_is_eq_75():
    burst = SineBurst()
    for t in (0.0, 7.99, 8.0, 8.2, 8.3, 15.0):
        assert burst.outputs_at(t, [], []) == [0.0]
    for t in (8.01, 8.05, 8.1, 8.15, 8.19):
        assert burst.outputs_at(t, [], [])[0] == pytest.approx(math.sin((t - 8) * math.pi / 0.1) * 0.7, abs=1e-15)
    assert burst.outputs_at(8.05, [], [])[0] == pytest.approx(0.7)  # the peak of the push
    assert burst.outputs_at(8.15, [], [])[0] == pytest.approx(-0.7)


def test_step_and_constant():
    s = Step("u", time=1.0, after=2.0, before=-1.0)
    assert s.outputs_at(0.999, [], []) == [-1.0] and s.outputs_at(1.0, [], []) == [2.0]
    assert Constant("u", 3).outputs_at(5.0, [], []) == [3.0]


def test_schedule_is_piecewise_constant_from_each_change_time():
    sched = Schedule({"m": [(5.0, 0.42), (0.0, 0.40), (10.0, 0.39)], "h": [(0.0, 0.06)]})
    assert sched.outputs == ("m", "h")
    assert sched.outputs_at(0.0, [], []) == [0.40, 0.06]
    assert sched.outputs_at(4.999, [], []) == [0.40, 0.06]
    assert sched.outputs_at(5.0, [], []) == [0.42, 0.06]
    assert sched.outputs_at(12.0, [], []) == [0.39, 0.06]
    assert sched.change_times() == [0.0, 5.0, 10.0]


def test_contract_checks_counts():
    class Two(Block):
        inputs = ("a", "b")
        outputs = ("c",)
        states = ("z",)

        def _outputs(self, t, x, u):
            return (u[0] + u[1] + x[0],)

        def _derivatives(self, t, x, u):
            return (1.0, 2.0)

    blk = Two()
    assert blk.outputs_at(0.0, [1.0], [2.0, 3.0]) == [6.0]
    with pytest.raises(BlockContractError, match="1 inputs where it declares 2"):
        blk.outputs_at(0.0, [1.0], [2.0])
    with pytest.raises(BlockContractError, match="2 state derivatives where it declares 1"):
        blk.derivatives_at(0.0, [1.0], [2.0, 3.0])
