"""Particle swarm optimisation for batch objectives, with explicit state (see :mod:`pyco.optim.ga`).

Standard global-best PSO: inertia falling linearly from ``w_start`` to ``w_end``, cognitive and
social weights ``c1``, ``c2``, velocities clamped to a fraction of the bounds, positions clipped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PSOState", "pso_init", "pso_step", "pso_tell", "minimise_pso"]


@dataclass
class PSOState:
    X: np.ndarray
    V: np.ndarray
    P: np.ndarray  # personal bests
    PF: np.ndarray  # their values
    lower: np.ndarray
    upper: np.ndarray
    rng: np.random.Generator
    iteration: int = 0

    @property
    def best(self) -> tuple[np.ndarray, float]:
        i = int(np.argmin(self.PF))
        return self.P[i].copy(), float(self.PF[i])


def pso_init(X: np.ndarray, F: np.ndarray, lower, upper, rng: np.random.Generator) -> PSOState:
    """A swarm starting at ``X`` (already evaluated as ``F``) at rest: how GA-PSO hands over."""
    X = np.array(X, float)
    return PSOState(X, np.zeros_like(X), X.copy(), np.array(F, float), np.asarray(lower, float),
                    np.asarray(upper, float), rng)


def pso_step(state: PSOState, iterations: int, w_start: float = 0.9, w_end: float = 0.4, c1: float = 1.5,
             c2: float = 1.5, vmax: float = 0.2) -> np.ndarray:
    """Move the swarm; returns the new positions, to be evaluated and passed to :func:`pso_tell`."""
    rng = state.rng
    frac = min(1.0, state.iteration / max(iterations - 1, 1))
    w = w_start + (w_end - w_start) * frac
    g = state.P[np.argmin(state.PF)]
    r1, r2 = rng.random(state.X.shape), rng.random(state.X.shape)
    span = state.upper - state.lower
    V = w * state.V + c1 * r1 * (state.P - state.X) + c2 * r2 * (g - state.X)
    V = np.clip(V, -vmax * span, vmax * span)
    X = np.clip(state.X + V, state.lower, state.upper)
    state.V = V
    state.X = X
    return X


def pso_tell(state: PSOState, F: np.ndarray) -> None:
    F = np.asarray(F, float)
    better = F < state.PF
    state.P[better] = state.X[better]
    state.PF[better] = F[better]
    state.iteration += 1


def minimise_pso(f, lower, upper, pop: int = 40, iterations: int = 100, seed: int = 0, **kw) -> tuple[np.ndarray, float]:
    """Minimise ``f(X) -> (n,)`` by PSO from a uniform random swarm."""
    rng = np.random.default_rng(seed)
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    X = lower + rng.random((pop, len(lower))) * (upper - lower)
    state = pso_init(X, f(X), lower, upper, rng)
    for _ in range(iterations):
        pso_tell(state, f(pso_step(state, iterations, **kw)))
    return state.best
