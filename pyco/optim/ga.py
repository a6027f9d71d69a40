"""A real-coded genetic algorithm for batch objectives (a whole population evaluated at once).

Tournament selection, blend crossover (BLX-alpha), Gaussian mutation scaled to the bounds, and
elitism. ``ask``/``tell`` keep the state explicit so populations of many independent searches can be
evaluated together in one batch of simulations (see :mod:`pyco.optim.gapso`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["GAState", "ga_init", "ga_step", "minimise_ga"]


@dataclass
class GAState:
    X: np.ndarray  # (pop, dim) current population
    F: np.ndarray  # (pop,) its objective values (inf until evaluated)
    lower: np.ndarray
    upper: np.ndarray
    rng: np.random.Generator
    generation: int = 0

    @property
    def best(self) -> tuple[np.ndarray, float]:
        i = int(np.argmin(self.F))
        return self.X[i].copy(), float(self.F[i])


def ga_init(lower, upper, pop: int, rng: np.random.Generator) -> GAState:
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    X = lower + rng.random((pop, len(lower))) * (upper - lower)
    return GAState(X, np.full(pop, np.inf), lower, upper, rng)


def ga_step(state: GAState, mutation: float = 0.1, alpha: float = 0.5, elite: int = 2, tournament: int = 3) -> np.ndarray:
    """Offspring of the evaluated population (the elite carried over unchanged), to be evaluated."""
    rng, X, F = state.rng, state.X, state.F
    pop, dim = X.shape
    order = np.argsort(F)
    children = [X[i].copy() for i in order[:elite]]
    span = state.upper - state.lower
    while len(children) < pop:
        picks = rng.integers(0, pop, size=(2, tournament))
        a, b = (X[p[np.argmin(F[p])]] for p in picks)
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        d = hi - lo
        child = rng.uniform(lo - alpha * d, hi + alpha * d)
        mutate = rng.random(dim) < 1.0 / dim + 0.1
        child = child + mutate * rng.normal(0.0, mutation, dim) * span
        children.append(np.clip(child, state.lower, state.upper))
    return np.array(children)


def minimise_ga(f, lower, upper, pop: int = 40, generations: int = 100, seed: int = 0, **kw) -> tuple[np.ndarray, float]:
    """Minimise ``f(X) -> (n,)`` (vectorised over rows) by the GA; returns the best point and value."""
    state = ga_init(lower, upper, pop, np.random.default_rng(seed))
    state.F = np.asarray(f(state.X), float)
    for _ in range(generations):
        children = ga_step(state, **kw)
        state.X, state.F, state.generation = children, np.asarray(f(children), float), state.generation + 1
    return state.best
