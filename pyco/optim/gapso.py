"""GA-PSO: genetic exploration followed by particle-swarm refinement of the same population.

The hybrid implemented (the paper cites one without details): ``ga_generations`` generations of
the GA of :mod:`pyco.optim.ga` explore the bounds; its final population, already evaluated, becomes
the swarm (at rest, personal bests = the GA's individuals) and ``pso_iterations`` iterations of
:mod:`pyco.optim.pso` refine it. Sequential, sharing a population: the GA finds basins, the swarm
converges within them, and no evaluation is spent twice at the hand-over.

:class:`GAPSO` is ask/tell, so many independent searches (one per (m, h) sample) can be advanced in
lockstep and their candidates simulated as one batch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .ga import ga_init, ga_step
from .pso import pso_init, pso_step, pso_tell

__all__ = ["GAPSO", "minimise_gapso"]


@dataclass
class GAPSO:
    lower: np.ndarray
    upper: np.ndarray
    pop: int = 20
    ga_generations: int = 15
    pso_iterations: int = 15
    seed: int = 0

    def __post_init__(self):
        self.lower, self.upper = np.asarray(self.lower, float), np.asarray(self.upper, float)
        self.rng = np.random.default_rng(self.seed)
        self.ga = ga_init(self.lower, self.upper, self.pop, self.rng)
        self.pso = None
        self.step = 0  # 0: initial population; then GA generations; then PSO iterations
        self.pending = self.ga.X
        self.history: list[float] = []

    @property
    def total_steps(self) -> int:
        return 1 + self.ga_generations + self.pso_iterations

    @property
    def done(self) -> bool:
        return self.step >= self.total_steps

    def ask(self) -> np.ndarray:
        """Candidates to evaluate next."""
        return self.pending

    def tell(self, F: np.ndarray) -> None:
        F = np.asarray(F, float)
        if self.pso is None:
            self.ga.X, self.ga.F = self.pending, F
            self.step += 1
            if self.step <= self.ga_generations:
                self.pending = ga_step(self.ga)
            else:
                self.pso = pso_init(self.ga.X, self.ga.F, self.lower, self.upper, self.rng)
                self.pending = pso_step(self.pso, self.pso_iterations)
        else:
            pso_tell(self.pso, F)
            self.step += 1
            self.pending = pso_step(self.pso, self.pso_iterations)
        self.history.append(self.best[1])

    @property
    def best(self) -> tuple[np.ndarray, float]:
        return self.pso.best if self.pso is not None else self.ga.best


def minimise_gapso(f, lower, upper, **kw) -> tuple[np.ndarray, float]:
    """Minimise ``f(X) -> (n,)`` with GA-PSO; returns the best point and value."""
    opt = GAPSO(lower, upper, **kw)
    while not opt.done:
        opt.tell(f(opt.ask()))
    return opt.best
