"""The GA's generation step against its definition typed in again, with the same random draws."""

from __future__ import annotations

import numpy as np
import pytest

from pyco.optim.ga import GAState, ga_init, ga_step, minimise_ga

LO, HI = np.array([-1.0, 0.0, 2.0]), np.array([1.0, 4.0, 3.0])


def _population(seed):
    rng = np.random.default_rng(seed)
    X = LO + rng.random((7, 3)) * (HI - LO)
    F = np.array([5.0, 1.0, 3.0, 0.5, 4.0, 2.0, 6.0])
    return X, F


def _expected(X, F, seed, mutation, alpha, elite, tournament):
    """Elitism, tournament selection, BLX-alpha crossover, Gaussian mutation of each gene with
    probability 1/dim + 0.1 scaled to the bounds, clipped to them."""
    rng = np.random.default_rng(seed)
    pop, dim = X.shape
    out = [X[i] for i in np.argsort(F)[:elite]]
    while len(out) < pop:
        picks = rng.integers(0, pop, size=(2, tournament))
        parents = [X[p[np.argmin(F[p])]] for p in picks]
        lo, hi = np.minimum(*parents), np.maximum(*parents)
        child = rng.uniform(lo - alpha * (hi - lo), hi + alpha * (hi - lo))
        genes = rng.random(dim) < 1.0 / dim + 0.1
        child = child + genes * rng.normal(0.0, mutation, dim) * (HI - LO)
        out.append(np.minimum(np.maximum(child, LO), HI))
    return np.array(out)


@pytest.mark.parametrize("kw", [dict(), dict(mutation=0.5, alpha=0.2, elite=1, tournament=2)])
def test_step_is_the_definition(kw):
    X, F = _population(1)
    state = GAState(X.copy(), F.copy(), LO, HI, np.random.default_rng(8))
    children = ga_step(state, **kw)
    args = dict(mutation=0.1, alpha=0.5, elite=2, tournament=3) | kw
    want = _expected(X, F, 8, **args)
    np.testing.assert_allclose(children, want, rtol=1e-14, atol=1e-15)
    np.testing.assert_array_equal(children[: args["elite"]], X[np.argsort(F)[: args["elite"]]])  # elite unchanged
    if args["mutation"] >= 0.5:
        assert ((children == LO) | (children == HI)).any()  # a case where the clip acts


def test_init_is_uniform_in_the_bounds_and_unevaluated():
    s = ga_init([-1, 0, 2], [1, 4, 3], 9, np.random.default_rng(4))
    rng = np.random.default_rng(4)
    np.testing.assert_array_equal(s.X, LO + rng.random((9, 3)) * (HI - LO))
    assert s.X.dtype == np.float64 and (s.F == np.inf).all() and s.generation == 0
    s.F = np.arange(9.0)[::-1]
    x, f = s.best
    assert f == 0.0 and np.array_equal(x, s.X[8])


def test_minimise_is_init_then_steps():
    def f(X):
        return ((X - 0.5) ** 2).sum(axis=1)

    x, fx = minimise_ga(f, LO, HI, pop=6, generations=3, seed=2, mutation=0.3)
    s = ga_init(LO, HI, 6, np.random.default_rng(2))
    s.F = f(s.X)
    for _ in range(3):
        s.X = ga_step(s, mutation=0.3)
        s.F = f(s.X)
    assert fx == s.best[1] and np.array_equal(x, s.best[0])


def test_minimise_defaults_are_the_documented_40_by_100_from_seed_0():
    """The signature's defaults are API (the weighting function's GA relies on them when not told):
    40 rows per call, 1 + 100 calls, and the stream of seed 0."""
    calls = []

    def f(X):
        calls.append(len(X))
        return ((X - 0.5) ** 2).sum(axis=1)

    x, fx = minimise_ga(f, LO, HI)
    assert calls == [40] * 101
    x0, f0 = minimise_ga(lambda X: ((X - 0.5) ** 2).sum(axis=1), LO, HI, pop=40, generations=100, seed=0)
    assert fx == f0 and np.array_equal(x, x0)
