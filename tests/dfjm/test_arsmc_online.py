"""Online ARSMC (coefficients read as signals each step) with a constant estimator is offline ARSMC.

The two paths compute the same floating-point operations from the same numbers, so they agree
bit for bit on u, K and phi (gamma1 != gamma2 and phi0 small enough to leave the boundary layer,
so a swapped or missing coefficient shows). The offline run is held to a typed-in reference in
``test_arsmc_continuous.py``.
"""

from __future__ import annotations

import numpy as np
import pytest

from pyco import Master, Plant, RunSettings, SineBurst
from pyco.batch import BatchMaster
from pyco.blocks import EstimatorBlock
from pyco.dfjm import DESIGN_VARIABLES, ARSMCController

POINT_B = dict(k1=315.7167, k2=558.7352, k3=34.8271, k4=13.0941, lam=9.4526, K0=4678.4326, phi0=49.6325,
               gamma1=275.2667, gamma2=42.5641)
RECORD = ["u", "v_cmd", "sigma", "K", "phi", "theta", "k1", "gamma1", "gamma2"]


class ConstantEstimator:
    """Predicts the same design vector at every (m, h)."""

    def __init__(self, design: dict):
        self.row = np.array([design[v] for v in DESIGN_VARIABLES])

    def predict(self, X):
        return np.tile(self.row, (len(X), 1))


def _online(design, estimator=None):
    return [EstimatorBlock(estimator or ConstantEstimator(design), DESIGN_VARIABLES),
            ARSMCController(**design, online=True, expose_states=True), SineBurst("d", start=0.3)]


def _offline(design):
    return [ARSMCController(**design, expose_states=True), SineBurst("d", start=0.3)]


@pytest.fixture(scope="module")
def plant(dfjm_fmu):
    p = Plant(dfjm_fmu)
    yield p
    p.close()


DESIGNS = [dict(POINT_B, phi0=0.2), dict(POINT_B, gamma1=150.0, gamma2=90.0, phi0=1.0)]


@pytest.mark.parametrize("design", DESIGNS, ids=["point-B-phi0=0.2", "gammas-changed"])
def test_online_with_a_constant_estimator_is_offline_bit_for_bit(plant, design):
    settings = RunSettings(stop_time=1.0, step=1e-3)
    on = Master(plant, _online(design)).run(RunSettings(stop_time=1.0, step=1e-3, record=RECORD))
    off = Master(plant, _offline(design)).run(settings)
    assert on.ok and off.ok, (on.message, off.message)
    for sig in ("u", "v_cmd", "sigma", "K", "phi", "theta"):
        np.testing.assert_array_equal(on.data[sig].to_numpy(), off.data[sig].to_numpy(), err_msg=sig)
    assert on.block_states[1] == off.block_states[0]
    # the estimator's coefficients are what the controller read
    assert (on.data["gamma1"] == design["gamma1"]).all() and (on.data["gamma2"] == design["gamma2"]).all()
    # and the run is one where the gammas matter: K and phi both adapted
    assert off.data["K"].iloc[-1] > design["K0"] and off.data["phi"].iloc[-1] > design["phi0"]


def test_online_reads_its_coefficients_not_its_constructors(plant):
    # the online controller is built with other k, lam and gammas: only K0 and phi0 may count
    design = DESIGNS[1]
    decoy = dict(design, k1=1.0, k2=2.0, k3=3.0, k4=4.0, lam=5.0, gamma1=6.0, gamma2=7.0)
    blocks = [EstimatorBlock(ConstantEstimator(design), DESIGN_VARIABLES),
              ARSMCController(**decoy, online=True, expose_states=True), SineBurst("d", start=0.3)]
    on = Master(plant, blocks).run(RunSettings(stop_time=0.5, step=1e-3))
    off = Master(plant, _offline(design)).run(RunSettings(stop_time=0.5, step=1e-3))
    for sig in ("u", "K", "phi"):
        np.testing.assert_array_equal(on.data[sig].to_numpy(), off.data[sig].to_numpy(), err_msg=sig)


def test_online_batch_is_offline_batch_bit_for_bit(plant):
    # one estimator for the batch (a block's estimator cannot differ within a batch); K0 and phi0
    # only start the states, so they can
    designs = [dict(POINT_B, phi0=0.2), dict(POINT_B, phi0=1.0, K0=3000.0)]
    shared = ConstantEstimator(designs[0])
    settings = [RunSettings(stop_time=0.5, step=1e-3)] * len(designs)
    on = BatchMaster(plant, [_online(d, shared) for d in designs]).run(settings)
    off = BatchMaster(plant, [_offline(d) for d in designs]).run(settings)
    for a, b in zip(on, off):
        assert a.ok and b.ok
        for sig in ("u", "K", "phi"):
            np.testing.assert_array_equal(a.data[sig].to_numpy(), b.data[sig].to_numpy(), err_msg=sig)
    assert not np.array_equal(off[0].data["K"].to_numpy(), off[1].data["K"].to_numpy())
