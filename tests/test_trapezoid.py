"""The generic trapezoid rule against sums worked out by hand (uneven steps, signed values)."""

from __future__ import annotations

import numpy as np

from pyco.metrics import trapezoid


def test_trapezoid_on_uneven_times():
    assert trapezoid(np.array([1.0, -3.0, 2.0]), np.array([0.0, 0.5, 2.0])) == (1 - 3) / 2 * 0.5 + (-3 + 2) / 2 * 1.5
    assert trapezoid(np.array([5.0, 7.0]), np.array([1.0, 3.0])) == 12.0
    assert trapezoid(np.array([5.0]), np.array([1.0])) == 0.0
    assert trapezoid(np.array([]), np.array([])) == 0.0
