"""ANFIS-PSO: a first-order Takagi-Sugeno system tuned by PSO and least squares (Section 6.3, Eqs. 70-71).

Two Gaussian membership functions per input (``exp(-(x - m_ij)^2 / c_ij^2)``), so 4 rules for
(m, h); each rule's consequent is ``a0 + a1 x1 + a2 x2``. The premise parameters (centres and widths)
are tuned by PSO (:mod:`pyco.optim.pso`) minimising the training RMSE; for every candidate premise
the consequents are solved exactly by linear least squares (a small ridge term, 1e-4 on scaled
data, keeps 12 consequents on 60 samples from chasing the noise), as in ANFIS's hybrid learning.
One system per output coefficient.
"""

from __future__ import annotations

import itertools

import numpy as np

from ...optim.pso import minimise_pso
from .base import Estimator

__all__ = ["ANFISPSO"]


class ANFISPSO(Estimator):
    def __init__(self, mfs: int = 2, pop: int = 30, iterations: int = 60, seed: int = 0, ridge: float = 1e-4):
        self.mfs, self.pop, self.iterations, self.seed, self.ridge = mfs, pop, iterations, seed, ridge

    def _design(self, premise, Xs):
        """Normalised firing strengths times [1, x]: the least-squares design matrix (n, rules * (n_in + 1))."""
        n, n_in = Xs.shape
        centres = premise[: n_in * self.mfs].reshape(n_in, self.mfs)
        widths = premise[n_in * self.mfs:].reshape(n_in, self.mfs)
        mu = np.exp(-((Xs[:, :, None] - centres[None]) ** 2) / widths[None] ** 2)  # (n, n_in, mfs)
        rules = list(itertools.product(range(self.mfs), repeat=n_in))
        w = np.stack([np.prod([mu[:, i, r[i]] for i in range(n_in)], axis=0) for r in rules], axis=1)
        wn = w / np.maximum(w.sum(axis=1, keepdims=True), 1e-300)
        Xa = np.column_stack([np.ones(n), Xs])
        return (wn[:, :, None] * Xa[:, None, :]).reshape(n, -1)

    def _solve(self, A, y):
        k = A.shape[1]
        return np.linalg.solve(A.T @ A + self.ridge * np.eye(k), A.T @ y)

    def _fit(self, Xs, Ys):
        n_in = Xs.shape[1]
        # centres in [-0.5, 1.5] of the scaled inputs, widths in [0.1, 2]
        lower = np.r_[np.full(n_in * self.mfs, -0.5), np.full(n_in * self.mfs, 0.1)]
        upper = np.r_[np.full(n_in * self.mfs, 1.5), np.full(n_in * self.mfs, 2.0)]
        self.premises, self.consequents = [], []
        for j in range(Ys.shape[1]):
            y = Ys[:, j]

            def rmse_of(P):
                out = np.empty(len(P))
                for i, p in enumerate(P):
                    A = self._design(p, Xs)
                    out[i] = np.sqrt(np.mean((A @ self._solve(A, y) - y) ** 2))
                return out

            p, _ = minimise_pso(rmse_of, lower, upper, pop=self.pop, iterations=self.iterations, seed=self.seed + j)
            A = self._design(p, Xs)
            self.premises.append(p)
            self.consequents.append(self._solve(A, y))

    def _predict(self, Xs):
        return np.column_stack([self._design(p, Xs) @ c for p, c in zip(self.premises, self.consequents)])
