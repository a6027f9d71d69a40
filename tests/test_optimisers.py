"""GA, PSO and GA-PSO find the minima of standard test functions."""

from __future__ import annotations

import numpy as np
import pytest

from pyco.optim.ga import minimise_ga
from pyco.optim.gapso import GAPSO, minimise_gapso
from pyco.optim.pso import minimise_pso


def rosenbrock(X):
    return np.sum(100 * (X[:, 1:] - X[:, :-1] ** 2) ** 2 + (1 - X[:, :-1]) ** 2, axis=1)


def rastrigin(X):
    return 10 * X.shape[1] + np.sum(X ** 2 - 10 * np.cos(2 * np.pi * X), axis=1)


@pytest.mark.parametrize("minimise, kw, tol", [
    (minimise_ga, dict(pop=60, generations=200), 2e-2),
    (minimise_pso, dict(pop=40, iterations=200), 1e-4),
    (minimise_gapso, dict(pop=40, ga_generations=50, pso_iterations=150), 1e-3),
], ids=["ga", "pso", "gapso"])
def test_rosenbrock(minimise, kw, tol):
    x, f = minimise(rosenbrock, [-2, -2], [2, 2], seed=0, **kw)
    assert np.allclose(x, [1, 1], atol=tol) and f < 1e-3


@pytest.mark.parametrize("minimise, kw", [
    (minimise_ga, dict(pop=80, generations=200)),
    (minimise_pso, dict(pop=60, iterations=200)),
    (minimise_gapso, dict(pop=60, ga_generations=100, pso_iterations=100)),
], ids=["ga", "pso", "gapso"])
def test_rastrigin_global_minimum(minimise, kw):
    x, f = minimise(rastrigin, [-5.12] * 3, [5.12] * 3, seed=0, **kw)
    assert f < 0.1 and np.abs(x).max() < 0.05  # the global minimum, not one of the many local ones


def test_gapso_hands_the_ga_population_to_the_swarm():
    opt = GAPSO([-2, -2], [2, 2], pop=10, ga_generations=3, pso_iterations=2, seed=1)
    seen, handed_over = [], False
    while not opt.done:
        X = opt.ask()
        seen.append(X.copy())
        F = rosenbrock(X)
        was_ga = opt.pso is None
        opt.tell(F)
        if was_ga and opt.pso is not None:  # the hand-over
            handed_over = True
            # the swarm starts where the GA's last population was, with its values as personal bests ...
            assert np.array_equal(opt.pso.P, X) and np.array_equal(opt.pso.PF, F)
            # ... and at rest: its first move is pulled by the global best only (no inertia, no
            # personal pull while P = X), so the best particle stays put and no coordinate moves away
            g = X[np.argmin(F)]
            move = opt.ask() - X
            assert np.array_equal(move[np.argmin(F)], np.zeros(2))
            assert (move * (g - X) >= 0).all() and np.abs(move).max() > 0
    assert handed_over and len(seen) == opt.total_steps == 6
    assert opt.pso is not None and opt.pso.iteration == 2
    best_history = np.array(opt.history)
    assert np.all(np.diff(best_history) <= 1e-12)  # the best never gets worse
