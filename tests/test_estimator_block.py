"""The estimator block: each run (and each batch instance) gets the estimate at its own (m, h)."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from pyco import Master, Plant, RunSettings, Step
from pyco.batch import BatchMaster
from pyco.blocks import EstimatorBlock

NAMES = ("a", "b")


def _recorded(block):
    """Nothing reads the estimates here: declare them recorded-only, as strict wiring asks."""
    block.recorded = tuple(block.outputs)
    return block


class Linear:
    """a = 1000 m + 1, b = 10 h - 2 m (a fixed map, typed in again in the test)."""

    calls = 0

    def predict(self, X):
        Linear.calls += 1
        X = np.asarray(X, float)
        return np.column_stack([1000 * X[:, 0] + 1, 10 * X[:, 1] - 2 * X[:, 0]])


def _want(m, h):
    return 1000 * m + 1, 10 * h - 2 * m


@pytest.fixture(scope="module")
def plant(dfjm_fmu):
    p = Plant(dfjm_fmu)
    yield p
    p.close()


def test_scalar_run_follows_m_and_recomputes_only_on_a_change(plant):
    est = Linear()
    Linear.calls = 0
    res = Master(plant, [_recorded(EstimatorBlock(est, NAMES)), Step("m", time=0.05, after=0.42, before=0.39)]).run(
        RunSettings(stop_time=0.1, step=1e-3, record=["a", "b", "m"]))
    assert res.ok
    for _, row in res.data.iterrows():
        assert (row["a"], row["b"]) == pytest.approx(_want(row["m"], 0.06), rel=1e-14)
    assert Linear.calls == 2  # once for m = 0.39, once for m = 0.42


def test_batched_instances_get_their_own_estimates(plant):
    est = Linear()
    ms = [0.385, 0.40, 0.415]
    runs = [[_recorded(EstimatorBlock(est, NAMES)), Step("m", time=0.02 * (i + 1), after=0.42, before=m)]
            for i, m in enumerate(ms)]
    settings = [RunSettings(stop_time=0.1, step=1e-3, record=["a", "b", "m", "h"], parameters={"h": 0.057 + 0.002 * i})
                for i in range(3)]
    results = BatchMaster(plant, runs).run(settings)
    for i, res in enumerate(results):
        d = res.data
        assert (d["h"] == 0.057 + 0.002 * i).all()
        np.testing.assert_allclose(d["a"], [_want(m, 0)[0] for m in d["m"]], rtol=1e-14)
        np.testing.assert_allclose(d["b"], [_want(m, h)[1] for m, h in zip(d["m"], d["h"])], rtol=1e-12)
        np.testing.assert_allclose(d[["a", "b"]].to_numpy(),
                                   Master(plant, runs[i]).run(settings[i]).data[["a", "b"]].to_numpy(), rtol=1e-14)


def test_a_pickled_block_carries_no_cache(plant):
    blk = EstimatorBlock(Linear(), NAMES)
    assert blk.outputs_at(0.0, [], [0.4, 0.06]) == pytest.approx(list(_want(0.4, 0.06)), rel=1e-14)
    copy = pickle.loads(pickle.dumps(blk))
    assert copy._key is None and copy._cache is None and blk._cache is not None
    assert copy.outputs == NAMES and copy.inputs == ("m", "h")
    assert copy.outputs_at(0.0, [], [0.41, 0.06]) == pytest.approx(list(_want(0.41, 0.06)), rel=1e-14)
