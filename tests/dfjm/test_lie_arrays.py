"""The linearising coordinates on arrays (a batch) are the scalar ones, element by element."""

from __future__ import annotations

import math

import numpy as np

from pyco.dfjm.lie import ARRAY, SCALAR, linearise, ops_for
from reference import DFJM_PARAMS, dfjm_constants


def test_array_coordinates_are_the_scalar_ones():
    p = DFJM_PARAMS
    n1, n2, n3 = dfjm_constants(p)
    rng = np.random.default_rng(2)
    x = rng.normal(scale=[0.5, 0.2, 2.0, 2.0], size=(6, 4))
    m = rng.uniform(0.38, 0.42, 6)
    arrays = linearise(*x.T, m, p["g"], p["h"], p["J_l"], p["K_s"], n1, n2, n3, ops=ARRAY)
    for i in range(6):
        scalar = linearise(*map(float, x[i]), float(m[i]), p["g"], p["h"], p["J_l"], p["K_s"], n1, n2, n3)
        for a, s in zip(arrays, scalar):
            assert np.broadcast_to(a, (6,))[i] == s or math.isclose(np.broadcast_to(a, (6,))[i], s, rel_tol=1e-14)
    assert ops_for(1.0) is SCALAR and ops_for(np.zeros(3)) is ARRAY
    assert [SCALAR.clip(v, -1.0, 1.0) for v in (-3.0, -1.0, 0.5, 1.0, 2.0)] == [-1.0, -1.0, 0.5, 1.0, 1.0]
    np.testing.assert_array_equal(ARRAY.clip(np.array([-3.0, 0.5, 2.0]), -1.0, 1.0), [-1.0, 0.5, 1.0])
