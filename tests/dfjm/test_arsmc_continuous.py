"""ARSMC-FBL's adaptive states K(t) and phi(t) against references typed in again from the paper.

* The **sampled reference**: the controller of Sections 4-5 (ERRATA reading) written out here, its
  output held over each communication step while scipy integrates Eq. 9, K and phi advanced by
  one Euler step: the discretisation the master promises, so the match is tight (1e-8).
* The **continuous reference**: plant, K and phi as one ODE solved by scipy; the master's sampled
  loop converges to it at first order as the step shrinks.

phi0 is chosen small enough that sigma leaves the boundary layer (sat = +/-1, dsat = 0) and comes
back, and the Eq. 75 push on the link is on, so both branches of sat and dsat are exercised.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pyco import Master, Plant, RunSettings, SineBurst
from pyco.batch import BatchMaster
from pyco.dfjm import ARSMCController
from reference import DFJM_PARAMS, DFJM_X0, dfjm_constants, dfjm_rhs

POINT_B = dict(k1=315.7167, k2=558.7352, k3=34.8271, k4=13.0941, lam=9.4526, K0=4678.4326, phi0=49.6325,
               gamma1=275.2667, gamma2=42.5641)
PUSH_START = 0.3  # Eq. 75's push, moved from 8 s into a 1 s horizon
STEP, N = 1e-3, 1000
RECORD = ["theta", "alpha", "theta_dot", "alpha_dot", "u", "K", "phi", "d"]


def push(t: float) -> float:
    """Eq. 75: 0.7 sin(pi (t - t0) / 0.1) for t0 < t < t0 + 0.2."""
    return 0.7 * np.sin(np.pi * (t - PUSH_START) / 0.1) if PUSH_START < t < PUSH_START + 0.2 else 0.0


def control(d: dict, x, K: float, phi: float, reading: str = "errata"):
    """Eqs. 37-61 (ERRATA reading by default): voltage, K', phi' and sigma/phi."""
    p = DFJM_PARAMS
    n1, n2, n3 = dfjm_constants(p)
    c = p["m"] * p["g"] * p["h"] / p["J_l"]
    ks = p["K_s"] / p["J_l"]
    beta = ks * n3
    lam = d["lam"]
    A, B = c * np.cos(x[0] + x[1]), c * np.sin(x[0] + x[1])
    z = [x[0] + x[1], x[2] + x[3], B - ks * x[1], A * (x[2] + x[3]) - ks * x[3]]
    alpha = A * B - B * z[1] ** 2 - ks * (A + n1) * x[1] - ks * n2 * x[2] - ks * B
    sigma = z[3] + 3 * lam * z[2] + 3 * lam ** 2 * z[1] + lam ** 3 * z[0]
    big_lam = 3 * lam * z[3] + 3 * lam ** 2 * z[2] + lam ** 3 * z[1]
    r = sigma / phi
    sat = min(1.0, max(-1.0, r))
    dsat = 1.0 if -1.0 < r < 1.0 else 0.0
    v = -(d["k1"] * z[0] + d["k2"] * z[1] + d["k3"] * z[2] + d["k4"] * z[3])
    u_fbl = (v - alpha) / beta
    if reading == "errata":
        return u_fbl - (big_lam + K * sat) / beta, d["gamma1"] * sigma * sat, d["gamma2"] * K * dsat * r * r, r
    # the literal readings: Eqs. 60-61 as printed (b = beta not cancelled)
    if reading == "eq49+65":
        u = u_fbl - (alpha + big_lam) / beta + K * sat
    else:  # eq50-double-alpha
        u = u_fbl - (alpha + big_lam + K * sat) / beta
    return u, -d["gamma1"] * sigma * beta * sat, d["gamma2"] * K * beta * dsat * r * r, r


def sampled_reference(d: dict, step: float = STEP, n: int = N, reading: str = "errata") -> np.ndarray:
    """Rows t_0..t_n of [x1..x4, u, K, phi, d, sigma/phi]: u and d held over each step, Euler on K, phi
    (phi kept at or above 1e-9, the controller's floor)."""
    x, K, phi = DFJM_X0.copy(), d["K0"], d["phi0"]
    rows = []
    for k in range(n + 1):
        t = k * step
        u, dK, dphi, r = control(d, x, K, phi, reading)
        dist = push(t)
        rows.append([*x, u, K, phi, dist, r])
        if k == n:
            break
        x = solve_ivp(lambda _t, y: dfjm_rhs(y, u, dist, DFJM_PARAMS), (t, t + step), x, method="DOP853",
                      rtol=1e-12, atol=1e-14).y[:, -1]
        K, phi = K + step * dK, max(phi + step * dphi, 1e-9)
    return np.array(rows)


def continuous_reference(d: dict, t: np.ndarray) -> np.ndarray:
    """[x1..x4, K, phi] at ``t``, plant and adaptation as one ODE (no sampling)."""
    def rhs(tt, y):
        u, dK, dphi, _ = control(d, y[:4], y[4], y[5])
        return [*dfjm_rhs(y[:4], u, push(tt), DFJM_PARAMS), dK, dphi]

    sol = solve_ivp(rhs, (t[0], t[-1]), [*DFJM_X0, d["K0"], d["phi0"]], method="LSODA", rtol=1e-10, atol=1e-12,
                    t_eval=t, max_step=t[1] - t[0])
    assert sol.success, sol.message
    return sol.y.T


@pytest.fixture(scope="module")
def plant(dfjm_fmu):
    p = Plant(dfjm_fmu)
    yield p
    p.close()


def _blocks(d):
    return [ARSMCController(**d, expose_states=True), SineBurst("d", start=PUSH_START)]


def _compare(data, ref):
    got = data[RECORD].to_numpy()
    scale = np.abs(ref[:, :8]).max(axis=0)
    err = np.abs(got - ref[:, :8]).max(axis=0) / np.where(scale > 0, scale, 1.0)
    assert err.max() < 1e-8, dict(zip(RECORD, err))


@pytest.mark.parametrize("phi0", [POINT_B["phi0"], 1.0, 0.2], ids=["inside-the-layer", "phi0=1", "phi0=0.2"])
def test_k_and_phi_follow_the_sampled_reference(plant, phi0):
    d = dict(POINT_B, phi0=phi0)
    ref = sampled_reference(d)
    res = Master(plant, _blocks(d)).run(RunSettings(stop_time=N * STEP, step=STEP, record=RECORD))
    assert res.ok, res.message
    _compare(res.data, ref)
    r = ref[:, 8]
    if phi0 < 2:
        # sigma leaves the layer (sat saturates, phi frozen) and comes back (phi adapts)
        assert (np.abs(r) >= 1).any() and (np.abs(r) < 1).any()
    assert np.abs(ref[:, 7]).max() == pytest.approx(0.7, rel=1e-3)  # the push is in the reference and the run
    assert ref[-1, 5] > d["K0"] and ref[-1, 6] > phi0  # K and phi did adapt


def test_batched_k_and_phi_follow_the_sampled_reference(plant):
    # the stacked controller computes sat and dsat on arrays: the same two branches, batched
    designs = [dict(POINT_B, phi0=0.2), dict(POINT_B, phi0=1.0, gamma1=200.0, gamma2=60.0), dict(POINT_B)]
    results = BatchMaster(plant, [_blocks(d) for d in designs]).run(
        [RunSettings(stop_time=N * STEP, step=STEP, record=RECORD)] * len(designs))
    for d, res in zip(designs, results):
        assert res.ok, res.message
        _compare(res.data, sampled_reference(d))


def test_sampled_loop_converges_to_the_continuous_reference(plant):
    d = dict(POINT_B)
    fine = 2.5e-4
    ref = continuous_reference(d, np.arange(round(1.0 / fine) + 1) * fine)
    errors = []
    for step in (1e-3, 5e-4, 2.5e-4):
        res = Master(plant, _blocks(d)).run(RunSettings(stop_time=1.0, step=step, record=["theta", "K", "phi"]))
        assert res.ok, res.message
        every = round(step / fine)
        got = res.data[["theta", "K", "phi"]].to_numpy()
        want = ref[::every][:, [0, 4, 5]]
        errors.append(np.abs(got - want).max(axis=0) / np.abs(want).max(axis=0))
    errors = np.array(errors)
    # first order: each halving of the step at least 1.6x closer; on the finest step within 2 %
    assert (errors[:-1] / errors[1:] > 1.6).all(), errors
    assert errors[-1].max() < 0.02, errors


@pytest.mark.parametrize("reading", ["eq49+65", "eq50-double-alpha"])
def test_literal_readings_follow_their_equations_while_they_last(plant, reading):
    # ill-posed (ERRATA.md): they blow up, so a short horizon with a wide bound; phi0 small so that
    # both branches of sat and dsat are met
    d = dict(POINT_B, phi0=0.2)
    n = 4  # eq49+65 leaves 1e12 at the fifth point
    ref = sampled_reference(d, n=n, reading=reading)
    res = Master(plant, [ARSMCController(**d, reading=reading, expose_states=True),
                         SineBurst("d", start=PUSH_START)]).run(
        RunSettings(stop_time=n * STEP, step=STEP, record=RECORD, bound=1e12))
    assert res.ok, res.message
    _compare(res.data, ref)
    assert np.abs(ref[:, 4]).max() > 10  # far beyond what the errata reading asks


def test_sigma_and_the_command_are_output(plant):
    d = dict(POINT_B, phi0=0.2)
    ref = sampled_reference(d, n=50)
    res = Master(plant, [ARSMCController(**d), SineBurst("d", start=PUSH_START)]).run(
        RunSettings(stop_time=0.05, step=STEP))
    assert list(res.data.columns) == ["time", "theta", "alpha", "theta_dot", "alpha_dot", "tip", "u", "v_cmd",
                                      "sigma", "d"]
    p = DFJM_PARAMS
    beta = p["K_s"] / p["J_l"] * dfjm_constants(p)[2]
    np.testing.assert_allclose(res.data["v_cmd"], beta * ref[:, 4], rtol=1e-8)
    np.testing.assert_allclose(res.data["sigma"], ref[:, 8] * ref[:, 6], rtol=1e-8)


def test_controller_arguments():
    with pytest.raises(ValueError, match=r"^phi0 must be positive, got 0.0$"):
        ARSMCController(**dict(POINT_B, phi0=0.0))
    with pytest.raises(ValueError, match=r"^unknown ARSMC reading 'x'; choose one of errata, gradient, eq49\+65, eq50-double-alpha$"):
        ARSMCController(**POINT_B, reading="x")
    vec = [POINT_B[k] for k in ("k1", "k2", "k3", "k4", "gamma1", "gamma2", "lam", "K0", "phi0")]
    c = ARSMCController.from_vector(vec, reading="eq49+65", phi_min=0.5)
    assert c.k == (POINT_B["k1"], POINT_B["k2"], POINT_B["k3"], POINT_B["k4"]) and c.reading == "eq49+65"
    assert (c.lam, c.K0, c.phi0, c.gamma1, c.gamma2, c.phi_min) == (
        POINT_B["lam"], POINT_B["K0"], POINT_B["phi0"], POINT_B["gamma1"], POINT_B["gamma2"], 0.5)
    assert c.initial_state() == [POINT_B["K0"], POINT_B["phi0"]]
    assert c._constrain([1.0, 0.1]) == [1.0, 0.5] and c._constrain([1.0, 0.7]) == [1.0, 0.7]
    kept = c._constrain([np.array([1.0, 2.0]), np.array([0.1, 0.9])])
    np.testing.assert_array_equal(kept[1], [0.5, 0.9])
    assert ARSMCController(**POINT_B, output="volts").outputs == ("volts", "v_cmd", "sigma")
