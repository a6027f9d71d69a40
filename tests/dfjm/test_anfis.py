"""ANFIS-PSO's first-order Takagi-Sugeno system against its equations typed in again (Eqs. 70-71)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from pyco.dfjm.estimate import ANFISPSO


def firing_strengths(x, centres, widths):
    """Normalised rule strengths for one input vector: products of Gaussian memberships, summed to 1."""
    mfs = len(centres[0])
    w = []
    for rule in itertools.product(range(mfs), repeat=len(x)):
        w.append(math.prod(math.exp(-((x[i] - centres[i][j]) ** 2) / widths[i][j] ** 2) for i, j in enumerate(rule)))
    total = sum(w)
    return [v / total for v in w]


@pytest.mark.parametrize("mfs", [2, 3])
def test_design_matrix_is_normalised_firing_strengths_times_inputs(mfs):
    rng = np.random.default_rng(7)
    n_in = 2
    centres = rng.uniform(-0.5, 1.5, (n_in, mfs))
    widths = rng.uniform(0.1, 2.0, (n_in, mfs))
    premise = np.r_[centres.ravel(), widths.ravel()]
    X = rng.uniform(0, 1, (12, n_in))
    A = ANFISPSO(mfs=mfs)._design(premise, X)
    rules = mfs ** n_in
    assert A.shape == (12, rules * (n_in + 1))
    for row, x in zip(A, X):
        wn = firing_strengths(x, centres, widths)
        want = np.concatenate([[v, v * x[0], v * x[1]] for v in wn])
        np.testing.assert_allclose(row, want, rtol=1e-12, atol=1e-15)
        assert sum(wn) == pytest.approx(1.0, abs=1e-14)
        assert min(wn) > 0 and max(wn) < 1  # every rule fires a little: the normalisation is not trivial
    # the strengths (every (n_in + 1)-th column) sum to one on each row
    np.testing.assert_allclose(A[:, :: n_in + 1].sum(axis=1), 1.0, rtol=0, atol=1e-14)


def test_prediction_is_the_strength_weighted_sum_of_the_rule_consequents():
    rng = np.random.default_rng(3)
    X = np.column_stack([rng.uniform(0.38, 0.42, 20), rng.uniform(0.057, 0.063, 20)])
    Y = np.column_stack([100 + 2000 * X[:, 0] ** 2 + 3000 * X[:, 1], 5 + 0.1 / X[:, 0]])
    est = ANFISPSO(pop=6, iterations=4, seed=0).fit(X, Y)
    Xt = np.column_stack([rng.uniform(0.38, 0.42, 5), rng.uniform(0.057, 0.063, 5)])
    got = est.predict(Xt)
    for j in range(2):
        p, c = est.premises[j], est.consequents[j]
        centres, widths = p[:4].reshape(2, 2), p[4:].reshape(2, 2)
        for x, y in zip((Xt - est._xlo) / est._xspan, got[:, j]):
            wn = firing_strengths(x, centres, widths)
            fs = sum(w * (c[3 * r] + c[3 * r + 1] * x[0] + c[3 * r + 2] * x[1]) for r, w in enumerate(wn))
            assert y == pytest.approx(fs * est._ystd[j] + est._ymean[j], rel=1e-12)
