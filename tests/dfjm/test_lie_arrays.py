"""The linearising coordinates on arrays (a batch) are the scalar ones, element by element."""

from __future__ import annotations

import math

import numpy as np
import pytest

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


def test_fbl_outputs_the_voltage_and_the_command_beta_u():
    from pyco.dfjm import FBLController

    p = DFJM_PARAMS
    n1, n2, n3 = dfjm_constants(p)
    ctrl = FBLController(40.0, 90.0, 60.0, 12.0, output="volts")
    assert ctrl.outputs == ("volts", "v_cmd") and ctrl.gains == (40.0, 90.0, 60.0, 12.0)
    x = [0.1, -0.02, 0.3, -0.4]
    u, cmd = ctrl.outputs_at(0.0, [], x)  # the states: its plant constants are its own (nominal) model
    assert u * p["K_s"] / p["J_l"] * n3 == pytest.approx(cmd, rel=1e-14)  # v_cmd = beta u, beta = K_s N3 / J_l
