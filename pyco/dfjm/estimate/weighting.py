"""The weighting-function estimator, Eq. 68: ``y = w1 + w2 m^w3 + w4 h^w5`` per coefficient.

The weights minimise the RMSE (Eq. 67) found by a single-objective GA (:mod:`pyco.optim.ga`), as in
the paper. The GA searches the exponents ``(w3, w5)``; for each candidate the linear weights
``(w1, w2, w4)`` are solved exactly by least squares, so the GA's effort goes where the problem is
non-linear. Inputs are used unscaled (the equation is about m and h themselves) and outputs scaled.
"""

from __future__ import annotations

import numpy as np

from ...optim.ga import minimise_ga
from .base import Estimator

__all__ = ["WeightingFunction"]


class WeightingFunction(Estimator):
    """Eq. 68 per output. ``exponent_bounds``: the GA's range for w3 and w5."""

    def __init__(self, exponent_bounds=(-6.0, 6.0), pop: int = 40, generations: int = 60, seed: int = 0):
        self.exponent_bounds = exponent_bounds
        self.pop, self.generations, self.seed = pop, generations, seed

    def fit(self, X, Y) -> "WeightingFunction":
        X = np.atleast_2d(np.asarray(X, float))
        Y = np.asarray(Y, float)
        Y = Y[:, None] if Y.ndim == 1 else Y
        self.n_outputs = Y.shape[1]
        m, h = X[:, 0], X[:, 1]
        self._ymean, self._ystd = Y.mean(axis=0), np.where(Y.std(axis=0) > 0, Y.std(axis=0), 1.0)
        Ys = (Y - self._ymean) / self._ystd
        lo, hi = self.exponent_bounds
        self.weights = np.zeros((self.n_outputs, 5))
        for j in range(self.n_outputs):
            y = Ys[:, j]

            def rmse_of(E):
                out = np.empty(len(E))
                for i, (w3, w5) in enumerate(E):
                    A = np.column_stack([np.ones_like(m), m ** w3, h ** w5])
                    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
                    out[i] = np.sqrt(np.mean((A @ coef - y) ** 2))
                return out

            (w3, w5), _ = minimise_ga(rmse_of, [lo, lo], [hi, hi], pop=self.pop, generations=self.generations,
                                      seed=self.seed + j)
            A = np.column_stack([np.ones_like(m), m ** w3, h ** w5])
            (w1, w2, w4), *_ = np.linalg.lstsq(A, y, rcond=None)
            self.weights[j] = (w1, w2, w3, w4, w5)
        return self

    def predict(self, X) -> np.ndarray:
        X = np.atleast_2d(np.asarray(X, float))
        m, h = X[:, [0]], X[:, [1]]
        w = self.weights.T
        ys = w[0] + w[1] * m ** w[2] + w[3] * h ** w[4]
        return ys * self._ystd + self._ymean
