"""One PSO step against the update rule typed in again, with the same random draws."""

from __future__ import annotations

import numpy as np
import pytest

from pyco.optim.pso import PSOState, minimise_pso, pso_init, pso_step, pso_tell

LO, HI = np.array([-1.0, 0.0, 2.0]), np.array([1.0, 4.0, 3.0])


def _state(seed, iteration):
    rng = np.random.default_rng(seed)
    X = np.array([[0.99, 0.01, 2.99], [-0.99, 3.99, 2.01], [0.0, 2.0, 2.5], [0.5, 1.0, 2.2]])
    V = np.array([[0.5, -0.9, 0.3], [-0.6, 0.9, -0.3], [0.01, 0.0, -0.02], [0.0, 0.3, 0.1]])
    P = X + np.array([[-0.1, 0.2, -0.1], [0.3, -0.2, 0.1], [0.0, 0.0, 0.0], [0.2, 0.1, 0.0]])
    PF = np.array([1.0, 2.0, 5.0, 3.0])
    return PSOState(X.copy(), V.copy(), P.copy(), PF.copy(), LO.copy(), HI.copy(), rng, iteration=iteration)


def _expected(seed, iteration, iterations, w_start=0.9, w_end=0.4, c1=1.5, c2=1.5, vmax=0.2):
    s = _state(seed, iteration)
    rng = np.random.default_rng(seed)
    frac = min(1.0, iteration / max(iterations - 1, 1))  # inertia falls linearly, then stays at w_end
    w = w_start + (w_end - w_start) * frac
    g = s.P[0]  # the best personal best (PF = 1)
    r1, r2 = rng.random(s.X.shape), rng.random(s.X.shape)
    V = w * s.V + c1 * r1 * (s.P - s.X) + c2 * r2 * (g - s.X)
    V = np.minimum(np.maximum(V, -vmax * (HI - LO)), vmax * (HI - LO))
    return V, np.minimum(np.maximum(s.X + V, LO), HI)


@pytest.mark.parametrize("iteration, iterations", [(0, 10), (2, 5), (1, 2), (7, 3)])
def test_step_is_the_update_rule(iteration, iterations):
    s = _state(5, iteration)
    X = pso_step(s, iterations)
    V, want = _expected(5, iteration, iterations)
    np.testing.assert_allclose(s.V, V, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(X, want, rtol=1e-14, atol=1e-15)
    assert X is s.X
    # the case is one where the clamps act: some velocity at its limit, some position at a bound
    assert np.isclose(np.abs(V), 0.2 * (HI - LO)).any() and ((want == LO) | (want == HI)).any()


def test_step_weights_are_used():
    s = _state(9, 3)
    X = pso_step(s, 6, w_start=0.7, w_end=0.1, c1=0.5, c2=2.5, vmax=0.5)
    np.testing.assert_allclose(X, _expected(9, 3, 6, 0.7, 0.1, 0.5, 2.5, 0.5)[1], rtol=1e-14, atol=1e-15)


def test_tell_keeps_strictly_better_positions_only():
    s = _state(1, 0)
    s.X = s.X + 0.01
    before_P = s.P.copy()
    pso_tell(s, [0.5, 2.0, 6.0, 3.0])  # better, equal, worse, equal
    np.testing.assert_array_equal(s.P[0], s.X[0])
    np.testing.assert_array_equal(s.P[1:], before_P[1:])
    np.testing.assert_array_equal(s.PF, [0.5, 2.0, 5.0, 3.0])
    assert s.iteration == 1


def test_minimise_is_init_then_step_and_tell():
    def f(X):
        return ((X - 0.3) ** 2).sum(axis=1)

    x, fx = minimise_pso(f, LO, HI, pop=7, iterations=12, seed=3, c1=0.8, w_start=0.5)
    rng = np.random.default_rng(3)
    X0 = LO + rng.random((7, 3)) * (HI - LO)  # a uniform swarm inside the bounds
    s = pso_init(X0, f(X0), LO, HI, rng)
    np.testing.assert_array_equal(s.V, np.zeros((7, 3)))
    for _ in range(12):
        pso_tell(s, f(pso_step(s, 12, c1=0.8, w_start=0.5)))
    np.testing.assert_array_equal(x, s.best[0])
    assert fx == s.best[1]
    assert minimise_pso(f, LO, HI, pop=7, iterations=12, seed=3)[1] != fx  # the weights given were used
    x0, f0 = minimise_pso(f, LO, HI, pop=7, iterations=0, seed=3)
    assert f0 == f(X0).min() and ((X0 >= LO) & (X0 <= HI)).all()


def test_minimise_defaults_are_a_swarm_of_40_for_100_iterations_from_seed_0():
    calls = []

    def f(X):
        calls.append(len(X))
        return ((X - 0.3) ** 2).sum(axis=1)

    x, fx = minimise_pso(f, LO, HI)
    assert calls == [40] * 101  # the initial swarm, then one evaluation per iteration
    x_explicit, fx_explicit = minimise_pso(f, LO, HI, pop=40, iterations=100, seed=0)
    np.testing.assert_array_equal(x, x_explicit)
    assert fx == fx_explicit
