"""An estimator on the one input the physics allows: the product m*h.

The DFJM sees m and h only through the gravity torque ``m g h sin(theta + alpha) / J_l``, so the
optimal coefficients can depend on (m, h) only through m*h (a test shows two (m, h) with equal
product give the same trajectory). Fitting on (m, h) lets an estimator invent a second direction
the data cannot support; this wrapper keeps the (m, h) interface (the online block passes both) and
fits the wrapped estimator on m*h alone.
"""

from __future__ import annotations

import numpy as np

from .base import Estimator

__all__ = ["OnProduct"]


class OnProduct:
    """``fit(X, Y)`` / ``predict(X)`` with X's columns (m, h), the wrapped ``inner`` seeing m*h only.

    Parameters
    ----------
    inner:
        An estimator that accepts a one-column input (ANNF, ANFIS-PSO; not the weighting function,
        whose Eq. 68 is written in m and h).
    """

    def __init__(self, inner: Estimator):
        self.inner = inner

    @staticmethod
    def _product(X) -> np.ndarray:
        X = np.atleast_2d(np.asarray(X, float))
        if X.shape[1] != 2:
            raise ValueError(f"OnProduct takes the columns (m, h), got {X.shape[1]} columns")
        return X[:, [0]] * X[:, [1]]

    def fit(self, X, Y) -> "OnProduct":
        self.inner.fit(self._product(X), Y)
        return self

    def predict(self, X) -> np.ndarray:
        return self.inner.predict(self._product(X))
