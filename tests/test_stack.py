"""Stacking N blocks into one: numbers become arrays (one entry per block), everything else must agree."""

from __future__ import annotations

import numpy as np
import pytest

from pyco import Constant, Schedule, StateFeedback
from pyco.blocks import EstimatorBlock
from pyco.blocks.stack import StackError, batch_signature, stack_blocks
from pyco.dfjm import ARSMCController

POINT_B = dict(k1=315.7167, k2=558.7352, k3=34.8271, k4=13.0941, lam=9.4526, K0=4678.4326, phi0=49.6325,
               gamma1=275.2667, gamma2=42.5641)


def test_numbers_and_tuples_of_numbers_become_arrays():
    a = StateFeedback(["theta", "alpha"], [1.0, 2.0], offset=0.5)
    b = StateFeedback(["theta", "alpha"], [3.0, 4.0], offset=-1.0)
    s = stack_blocks([a, b])
    assert type(s) is StateFeedback and s is not a
    assert type(s.gains) is list and [list(g) for g in s.gains] == [[1.0, 3.0], [2.0, 4.0]]
    np.testing.assert_array_equal(s.offset, [0.5, -1.0])
    assert s.inputs == a.inputs and s.outputs == a.outputs
    assert a.gains == [1.0, 2.0] and a.offset == 0.5  # the originals are left alone
    c = stack_blocks([ARSMCController(**POINT_B), ARSMCController(**dict(POINT_B, k2=1.0))])
    assert type(c.k) is tuple and [list(k) for k in c.k][1] == [558.7352, 1.0]
    # the four states (the controller's plant constants are its own model, not inputs)
    out = c.outputs_at(0.0, [np.array([1.0, 2.0]), np.array([3.0, 4.0])], [np.zeros(2)] * 4)
    assert out[0].shape == (2,)


def test_what_cannot_become_an_array_must_be_equal():
    with pytest.raises(StackError) as info:
        stack_blocks([ARSMCController(**POINT_B), ARSMCController(**POINT_B, reading="eq49+65")])
    assert str(info.value) == ("ARSMCController differs from ARSMCController in a non-numeric attribute or its "
                               "signals; run them in separate batches")
    # a flag is not a number: online and offline controllers do not stack
    with pytest.raises(StackError):
        stack_blocks([ARSMCController(**POINT_B), ARSMCController(**POINT_B, online=True)])
    with pytest.raises(StackError):
        stack_blocks([Constant("u", 1.0), Constant("d", 1.0)])  # other signals
    with pytest.raises(StackError):
        stack_blocks([StateFeedback(["theta"], [1.0]), Constant("u", 1.0)])  # other classes
    assert batch_signature(Constant("u", 1.0)) == batch_signature(Constant("u", 2.0))
    assert batch_signature(StateFeedback(["a"], [1.0])) == batch_signature(StateFeedback(["a"], [5.0]))
    assert batch_signature(Schedule({"m": [(0, 1.0)]})) != batch_signature(Schedule({"m": [(0, 2.0)]}))


class Identity:
    def predict(self, X):
        return X


def test_scratch_attributes_do_not_stop_stacking():
    est = Identity()
    a, b = EstimatorBlock(est, ("p", "q")), EstimatorBlock(est, ("p", "q"))
    a._key = ("used",)  # per-run scratch differs
    assert batch_signature(a) == batch_signature(b)
    assert stack_blocks([a, b]).estimator is est


def test_a_used_block_stacks_with_a_fresh_one():
    # a used EstimatorBlock holds _cache = [floats], a fresh one None: stacking goes by what the
    # blocks are (__getstate__ clears the cache), and the stacked block computes both runs anew
    est = Identity()
    a, b = EstimatorBlock(est, ("p", "q")), EstimatorBlock(est, ("p", "q"))
    a.outputs_at(0.0, [], [0.4, 0.06])  # fills a's cache
    stacked = stack_blocks([a, b])
    assert stacked._cache is None and a._cache == [0.4, 0.06]
    out = stacked.outputs_at(0.0, [], [np.array([0.4, 0.5]), np.array([0.06, 0.07])])
    np.testing.assert_array_equal(np.asarray(out), [[0.4, 0.5], [0.06, 0.07]])
    assert stacked.estimator is est
