"""What the estimators share: ``fit(X, Y)`` / ``predict(X)`` on scaled data, and RMSE (Eq. 67).

Inputs are scaled to [0, 1] by their training range and outputs to zero mean and unit spread, per
column, so one estimator fits k1 (hundreds) and lambda (units) alike; predictions come back in the
original units.
"""

from __future__ import annotations

import numpy as np

__all__ = ["Estimator", "rmse"]


def rmse(y_true, y_pred, axis=0) -> np.ndarray:
    """Root mean square error (Eq. 67), per column by default."""
    d = np.asarray(y_true, float) - np.asarray(y_pred, float)
    return np.sqrt(np.mean(d * d, axis=axis))


class Estimator:
    """Maps inputs (rows of ``X``, e.g. (m, h)) to outputs (rows of ``Y``, e.g. 9 coefficients)."""

    def fit(self, X, Y) -> "Estimator":
        X, Y = np.atleast_2d(np.asarray(X, float)), np.asarray(Y, float)
        if Y.ndim == 1:
            Y = Y[:, None]
        self._xlo, self._xspan = X.min(axis=0), np.where(np.ptp(X, axis=0) > 0, np.ptp(X, axis=0), 1.0)
        self._ymean, self._ystd = Y.mean(axis=0), np.where(Y.std(axis=0) > 0, Y.std(axis=0), 1.0)
        self.n_outputs = Y.shape[1]
        self._fit((X - self._xlo) / self._xspan, (Y - self._ymean) / self._ystd)
        return self

    def predict(self, X) -> np.ndarray:
        X = np.atleast_2d(np.asarray(X, float))
        return self._predict((X - self._xlo) / self._xspan) * self._ystd + self._ymean

    def _fit(self, Xs: np.ndarray, Ys: np.ndarray) -> None:
        raise NotImplementedError

    def _predict(self, Xs: np.ndarray) -> np.ndarray:
        raise NotImplementedError
