"""Front indicators against hand-worked cases and pymoo's own hypervolume."""

from __future__ import annotations

import numpy as np
import pytest

from pyco.dfjm.fronts import bounds_of, coverage, hypervolume_2d, normalised_hypervolume, strict_dominated_share


def test_hypervolume_of_two_points_by_hand():
    # [1,4]x[3,4] (3) + [2,4]x[1,4] (6) - overlap [2,4]x[3,4] (2) = 7
    assert hypervolume_2d(np.array([[1.0, 3.0], [2.0, 1.0]]), np.array([4.0, 4.0])) == 7.0
    assert hypervolume_2d(np.array([[5.0, 1.0]]), np.array([4.0, 4.0])) == 0.0  # outside the box


def test_hypervolume_agrees_with_pymoo():
    from pymoo.indicators.hv import HV

    rng = np.random.default_rng(3)
    F = rng.random((40, 2))
    ref = np.array([1.1, 1.1])
    assert hypervolume_2d(F, ref) == pytest.approx(HV(ref_point=ref)(F), rel=1e-12)


def test_coverage_is_two_way_and_weak():
    a = np.array([[1.0, 2.0], [2.0, 1.0]])
    b = np.array([[1.0, 2.0], [3.0, 3.0], [0.5, 5.0]])
    assert coverage(a, b) == pytest.approx(2 / 3)  # (1,2) is covered by its equal, (3,3) dominated
    assert coverage(b, a) == pytest.approx(1 / 2)
    assert strict_dominated_share(a, b) == pytest.approx(1 / 3)  # an equal point is not dominated


def test_normalised_hypervolume_uses_the_unions_bounds():
    a, b = np.array([[0.0, 10.0], [1.0, 0.0]]), np.array([[2.0, 5.0]])
    ideal, nadir = bounds_of(a, b)
    assert list(ideal) == [0.0, 0.0] and list(nadir) == [2.0, 10.0]
    # a in [0,1]^2 scaled: (0, 1) and (0.5, 0); ref 1.05: 1.05*0.05 + (1.05-0.5)*1.0
    assert normalised_hypervolume(a, ideal, nadir) == pytest.approx(1.05 * 0.05 + 0.55 * 1.0)
