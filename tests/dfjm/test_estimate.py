"""The three estimators on a known smooth function of (m, h), and LM against gradient descent."""

from __future__ import annotations

import numpy as np
import pytest

from pyco import Master, Plant, RunSettings, Schedule
from pyco.blocks import EstimatorBlock
from pyco.dfjm import DESIGN_VARIABLES, ARSMCController
from pyco.dfjm.estimate import ANFISPSO, ANNF, WeightingFunction, rmse

M, H = (0.38285, 0.42315), (0.057, 0.063)


def truth(X):
    m, h = X[:, 0], X[:, 1]
    return np.column_stack([100 + 2000 * m ** 2 + 3000 * h, 5 + 0.1 / m + 200 * h ** 2])


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(4)
    X = np.column_stack([rng.uniform(*M, 60), rng.uniform(*H, 60)])
    noise = np.array([1.0, 0.002])
    Y = truth(X) + rng.normal(size=(60, 2)) * noise
    Xt = np.column_stack([rng.uniform(*M, 300), rng.uniform(*H, 300)])
    return X, Y, Xt, noise


@pytest.mark.parametrize("make", [lambda: WeightingFunction(seed=0), lambda: ANNF(seed=0), lambda: ANFISPSO(seed=0)],
                         ids=["weighting", "annf", "anfis-pso"])
def test_recovers_a_smooth_function_to_the_noise_level(data, make):
    X, Y, Xt, noise = data
    est = make().fit(X, Y)
    train = rmse(Y, est.predict(X)) / noise
    held_out = rmse(truth(Xt), est.predict(Xt)) / noise
    assert np.all(train > 0.5) and np.all(train < 1.3), train  # fits the signal, not the noise
    assert np.all(held_out < 1.0), held_out  # and recovers the function between the samples


def test_levenberg_marquardt_beats_gradient_descent_from_the_same_start(data):
    X, Y, _, _ = data
    net = ANNF(seed=3).fit(X, Y)
    Xs = (X - net._xlo) / net._xspan
    Ys = (Y - net._ymean) / net._ystd
    theta = net.initial(2, 2)
    n_evals = net.result.nfev
    lr = 0.05
    for _ in range(max(n_evals, 2000)):  # at least as many steps as LM had function evaluations
        r = net.residuals(theta, Xs, Ys)
        theta = theta - lr * net.jacobian(theta, Xs, Ys).T @ r / len(Xs)
    gd = np.sqrt(np.mean(net.residuals(theta, Xs, Ys)[: Ys.size] ** 2))
    lm = np.sqrt(np.mean(net.residuals(net.theta, Xs, Ys)[: Ys.size] ** 2))
    assert lm < 0.75 * gd  # measured: 0.050 against 0.095


def test_annf_jacobian_is_the_derivative_of_its_residuals(data):
    X, Y, _, _ = data
    net = ANNF(seed=1)
    Xs, Ys = (X - X.min(0)) / np.ptp(X, 0), (Y - Y.mean(0)) / Y.std(0)
    theta = net.initial(2, 2)
    J = net.jacobian(theta, Xs, Ys)
    eps = 1e-6
    for k in range(0, len(theta), 7):
        e = np.zeros_like(theta)
        e[k] = eps
        fd = (net.residuals(theta + e, Xs, Ys) - net.residuals(theta - e, Xs, Ys)) / (2 * eps)
        assert np.allclose(J[:, k], fd, atol=1e-6)


class _Linear:
    """A stand-in estimator: coefficients as a fixed linear map of (m, h)."""

    def predict(self, X):
        base = np.array([315.7, 558.7, 34.8, 13.1, 275.3, 42.6, 9.45, 4678.4, 49.6])
        return base + (X[:, [0]] - 0.403) * 1000 + (X[:, [1]] - 0.06) * 5000


def test_online_block_changes_coefficients_exactly_when_the_schedule_does(dfjm_fmu):
    sched = Schedule({"m": [(0.0, 0.403), (0.3, 0.42)], "h": [(0.0, 0.06), (0.6, 0.058)]})
    start = dict(zip(DESIGN_VARIABLES, _Linear().predict(np.array([[0.403, 0.06]]))[0]))
    ctrl = ARSMCController.from_vector([start[v] for v in DESIGN_VARIABLES], online=True)
    with Plant(dfjm_fmu) as plant:
        res = Master(plant, [EstimatorBlock(_Linear(), DESIGN_VARIABLES), ctrl, sched]).run(
            RunSettings(stop_time=1.0, record=["k1", "lam", "m", "h", "theta"]))
    assert res.ok
    changes = np.nonzero(np.diff(res.data["k1"].to_numpy()))[0] + 1
    assert list(res.data["time"].iloc[changes]) == pytest.approx([0.3, 0.6])
    assert res.data["k1"].iloc[-1] == pytest.approx(_Linear().predict(np.array([[0.42, 0.058]]))[0, 0])
