"""The lockstep batch master gives the scalar master's results, run by run, and isolates failures."""

from __future__ import annotations

import numpy as np
import pytest

from pyco import Constant, Master, Plant, RunSettings, Schedule, SineBurst, StateFeedback, Status
from pyco.batch import BatchMaster
from pyco.blocks.stack import StackError, stack_blocks
from pyco.dfjm import ARSMCController, FBLController
from pyco.runners import RunSpec, SerialRunner

POINT_B = dict(k1=315.7167, k2=558.7352, k3=34.8271, k4=13.0941, lam=9.4526, K0=4678.4326, phi0=49.6325,
               gamma1=275.2667, gamma2=42.5641)


@pytest.fixture(scope="module")
def plant(dfjm_fmu):
    p = Plant(dfjm_fmu)
    yield p
    p.close()


def _population(n, seed=0):
    rng = np.random.default_rng(seed)
    runs = []
    for _ in range(n):
        d = {k: abs(v * (1 + 0.3 * rng.standard_normal())) for k, v in POINT_B.items()}
        runs.append([ARSMCController(**d), SineBurst("d", start=0.5), Schedule({"m": [(0.0, 0.403), (1.0, 0.42)]})])
    # one whose switching gain throws the link out of the bound at once
    runs[2] = [ARSMCController(**dict(POINT_B, K0=1e8, phi0=1e-3)), SineBurst("d", start=0.5),
               Schedule({"m": [(0.0, 0.403), (1.0, 0.42)]})]
    return runs


def _assert_same(scalar, batched, tol=1e-12):
    for a, b in zip(scalar, batched):
        assert a.status == b.status and a.stop_time == b.stop_time
        assert list(a.data.columns) == list(b.data.columns) and a.data.shape == b.data.shape
        np.testing.assert_allclose(b.data.to_numpy(), a.data.to_numpy(), rtol=tol, atol=tol)
        for k in a.block_states:
            np.testing.assert_allclose(b.block_states[k], a.block_states[k], rtol=tol, atol=0)


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled-helper", "python-loop"])
def test_batch_equals_scalar_run_by_run(plant, compiled):
    runs = _population(6)
    settings = [RunSettings(stop_time=2.0, bound=100.0, parameters={"h": 0.057 + 0.001 * i}) for i in range(6)]
    scalar = [Master(plant, r).run(s) for r, s in zip(runs, settings)]
    batched = BatchMaster(plant, runs).run(settings, compiled=compiled)
    assert scalar[2].status is Status.DIVERGED and all(r.ok for i, r in enumerate(scalar) if i != 2)
    _assert_same(scalar, batched)


def test_one_failing_instance_stops_only_itself(plant):
    runs = [[StateFeedback(["theta", "alpha", "theta_dot", "alpha_dot"], [1, 2, 0.1, 0.05])] for _ in range(4)]
    settings = [RunSettings(stop_time=1.0) for _ in range(4)]
    settings[1] = RunSettings(stop_time=1.0, parameters={"J_eq": 1e-300})  # the FMU fails its first step
    results = BatchMaster(plant, runs).run(settings, tags=list("abcd"))
    assert [r.tag for r in results] == list("abcd")
    assert results[1].status is Status.FMU_ERROR and "non-finite" in results[1].message
    assert all(r.ok and len(r.data) == 1001 for i, r in enumerate(results) if i != 1)
    _assert_same([Master(plant, r).run(s) for r, s in zip(runs, settings)], results)


def test_fbl_batch_equals_scalar(plant):
    runs = [[FBLController(40 + i, 90, 60, 12)] for i in range(5)]
    settings = [RunSettings(stop_time=1.0)] * 5
    _assert_same([Master(plant, r).run(s) for r, s in zip(runs, settings)], BatchMaster(plant, runs).run(settings))


def test_stacking_needs_equal_non_numeric_settings():
    with pytest.raises(StackError, match="non-numeric"):
        stack_blocks([ARSMCController(**POINT_B), ARSMCController(**POINT_B, reading="eq49+65")])
    s = stack_blocks([Constant("u", 1.0), Constant("u", 2.0)])
    assert list(s.value) == [1.0, 2.0]


def test_run_many_batches_by_default_and_matches_one_by_one(dfjm_fmu):
    specs = [RunSpec(str(dfjm_fmu), r, RunSettings(stop_time=1.0, bound=100.0), tag=i)
             for i, r in enumerate(_population(5, seed=3))]
    with SerialRunner() as batched, SerialRunner(batch_size=1) as single:
        _assert_same(single.run(specs, progress=False), batched.run(specs, progress=False))


def test_results_of_one_batch_do_not_share_a_mutable_column_index(plant):
    results = BatchMaster(plant, [[Constant("u", 0.0)], [Constant("u", 0.1)]]).run([RunSettings(stop_time=0.01)] * 2)
    results[0].data.columns.name = "renamed"
    assert results[1].data.columns.name is None
