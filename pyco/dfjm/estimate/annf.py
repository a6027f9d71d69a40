"""ANNF: a one-hidden-layer neural network fitted by Levenberg-Marquardt (Section 6.2, Eq. 69).

``y = W2 tanh(W1 x + b1) + b2`` with 10 hidden neurons, all outputs sharing the hidden layer, fitted
by ``scipy.optimize.least_squares(method="lm")`` with the analytic Jacobian of the residuals.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from .base import Estimator

__all__ = ["ANNF"]


class ANNF(Estimator):
    """Parameters: ``hidden`` neurons, ``seed`` of the initial weights, ``max_nfev`` for LM."""

    def __init__(self, hidden: int = 10, seed: int = 0, max_nfev: int = 2000, weight_decay: float = 1e-2):
        self.hidden, self.seed, self.max_nfev = hidden, seed, max_nfev
        self.weight_decay = weight_decay

    def _unpack(self, theta, n_in, n_out):
        H = self.hidden
        i = 0
        W1 = theta[i:i + H * n_in].reshape(H, n_in); i += H * n_in
        b1 = theta[i:i + H]; i += H
        W2 = theta[i:i + n_out * H].reshape(n_out, H); i += n_out * H
        b2 = theta[i:i + n_out]
        return W1, b1, W2, b2

    def initial(self, n_in: int, n_out: int) -> np.ndarray:
        rng = np.random.default_rng(self.seed)
        H = self.hidden
        return np.concatenate([rng.normal(0, 1.0, H * n_in), rng.normal(0, 0.5, H),
                               rng.normal(0, 1.0 / np.sqrt(H), n_out * H), np.zeros(n_out)])

    def residuals(self, theta, X, Y):
        W1, b1, W2, b2 = self._unpack(theta, X.shape[1], Y.shape[1])
        A = np.tanh(X @ W1.T + b1)
        r = (A @ W2.T + b2 - Y).ravel()
        # weight decay (1e-2 on scaled data) keeps 10 neurons on 60 samples from fitting the noise:
        # measured on a known function, 1e-4 gave 2-3x the noise level between samples, 1e-2 gave 0.6x
        return np.concatenate([r, np.sqrt(self.weight_decay) * theta])

    def jacobian(self, theta, X, Y):
        n, n_in = X.shape
        n_out = Y.shape[1]
        H = self.hidden
        W1, b1, W2, b2 = self._unpack(theta, n_in, n_out)
        A = np.tanh(X @ W1.T + b1)  # (n, H)
        D = 1 - A * A
        J = np.zeros((n * n_out + len(theta), len(theta)))
        for o in range(n_out):
            rows = slice(o, n * n_out, n_out)  # residual index = sample * n_out + o
            G = D * W2[o]  # d y_o / d pre-activation, (n, H)
            J[rows, 0:H * n_in] = (G[:, :, None] * X[:, None, :]).reshape(n, H * n_in)
            J[rows, H * n_in:H * n_in + H] = G
            off = H * n_in + H
            J[rows, off + o * H:off + (o + 1) * H] = A
            J[rows, off + n_out * H + o] = 1.0
        J[n * n_out:, :] = np.sqrt(self.weight_decay) * np.eye(len(theta))
        return J

    def _fit(self, Xs, Ys):
        theta0 = self.initial(Xs.shape[1], Ys.shape[1])
        sol = least_squares(self.residuals, theta0, jac=self.jacobian, method="lm", args=(Xs, Ys),
                            max_nfev=self.max_nfev)
        self.theta, self.result = sol.x, sol

    def _predict(self, Xs):
        W1, b1, W2, b2 = self._unpack(self.theta, Xs.shape[1], self.n_outputs)
        return np.tanh(Xs @ W1.T + b1) @ W2.T + b2
