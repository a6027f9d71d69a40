"""Controllers: the Lie algebra re-derived with sympy, closed loops against independent scipy
references, and FBL's closed-loop poles against its characteristic polynomial."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pyco import Master, Plant, RunSettings
from pyco.dfjm import ARSMCController, FBLController, linearise
from pyco.dfjm.metrics import metrics
from dfjm.controller_reference import arsmc, continuous_arsmc, lie, zoh_arsmc
from reference import DFJM_PARAMS, DFJM_X0, dfjm_constants, dfjm_rhs

sympy = pytest.importorskip("sympy")

POINT_B = dict(k1=315.7167, k2=558.7352, k3=34.8271, k4=13.0941, lam=9.4526, K0=4678.4326, phi0=49.6325,
               gamma1=275.2667, gamma2=42.5641)
POINT_C = dict(k1=329.6447, k2=169.6146, k3=34.1281, k4=15.2735, lam=8.3397, K0=5214.3991, phi0=60.4122,
               gamma1=263.6551, gamma2=45.4168)


def _params():
    n1, n2, n3 = dfjm_constants(DFJM_PARAMS)
    p = DFJM_PARAMS
    return (p["m"], p["g"], p["h"], p["J_l"], p["K_s"], n1, n2, n3)


def test_lie_derivatives_match_sympy():
    """Derive L_f^i h and L_G L_f^3 h of Eq. 9 symbolically and compare with pyco's closed forms."""
    x1, x2, x3, x4, u = sympy.symbols("x1:5 u")
    m, g, h, Jl, Ks, Jeq, N1, N2, N3 = sympy.symbols("m g h J_l K_s J_eq N1 N2 N3")
    X = sympy.Matrix([x1, x2, x3, x4])
    # N1 is tied to Ks, Jeq, Jl by Eq. 10; that identity is what makes z3 come out in the errata's form
    n1 = -Ks * (Jeq + Jl) / (Jeq * Jl)
    f = sympy.Matrix([x3, x4, Ks / Jeq * x2 - N2 * x3, n1 * x2 + N2 * x3 + m * g * h / Jl * sympy.sin(x1 + x2)])
    G = sympy.Matrix([0, 0, N3, -N3])
    lie = [x1 + x2]
    for _ in range(4):
        lie.append((sympy.Matrix([lie[-1]]).jacobian(X) * f)[0])
    LG = [(sympy.Matrix([e]).jacobian(X) * G)[0] for e in lie[:4]]
    assert [sympy.simplify(e) for e in LG[:3]] == [0, 0, 0]  # relative degree 4
    p = DFJM_PARAMS
    subs = {m: p["m"], g: p["g"], h: p["h"], Jl: p["J_l"], Ks: p["K_s"], Jeq: p["J_eq"]}
    n1v, n2v, n3v = dfjm_constants(p)
    subs.update({N2: n2v, N3: n3v})
    fns = [sympy.lambdify((x1, x2, x3, x4), e.subs(subs)) for e in lie[1:]]
    beta_fn = sympy.lambdify((x1, x2, x3, x4), LG[3].subs(subs))
    rng = np.random.default_rng(0)
    for x in rng.normal(scale=[0.5, 0.2, 2.0, 2.0], size=(20, 4)):
        lin = linearise(*map(float, x), *_params())
        assert lin.z2 == pytest.approx(fns[0](*x), rel=1e-12, abs=1e-12)
        assert lin.z3 == pytest.approx(fns[1](*x), rel=1e-10, abs=1e-10)
        assert lin.z4 == pytest.approx(fns[2](*x), rel=1e-10, abs=1e-10)
        assert lin.alpha == pytest.approx(fns[3](*x), rel=1e-10, abs=1e-8)
        assert lin.beta == pytest.approx(beta_fn(*x), rel=1e-12)
    assert lin.beta == pytest.approx(17594, rel=1e-3)  # ERRATA.md


@pytest.mark.parametrize("point", [POINT_B, POINT_C], ids=["B", "C"])
def test_arsmc_through_the_fmu_matches_a_continuous_scipy_reference(dfjm_fmu, point):
    with Plant(dfjm_fmu) as plant:
        res = Master(plant, [ARSMCController(**point)]).run(RunSettings(stop_time=15.0, step=1e-3))
    assert res.ok, res.message
    m = metrics(res)
    f1, f2, _ = continuous_arsmc(point)
    assert m.f1 == pytest.approx(f1, rel=0.01)
    assert m.f2 == pytest.approx(f2, rel=0.01)


def test_fbl_closed_loop_poles_are_the_roots_of_its_polynomial():
    k = (40.0, 90.0, 60.0, 12.0)
    ctrl = FBLController(*k)

    def closed(x):
        u = ctrl.outputs_at(0.0, [], [*map(float, x)])[0]
        return dfjm_rhs(x, u, 0.0, DFJM_PARAMS)

    eps = 1e-6
    J = np.column_stack([(closed(eps * e) - closed(-eps * e)) / (2 * eps) for e in np.eye(4)])
    got = np.sort_complex(np.linalg.eigvals(J))
    want = np.sort_complex(np.roots([1, k[3], k[2], k[1], k[0]]))
    assert np.allclose(got, want, rtol=1e-5, atol=1e-5)


POINT_A = dict(k1=57.5019, k2=843.9626, k3=217.6351, k4=18.7381, lam=1.5563, K0=3789.6495, phi0=1.118144,
               gamma1=146.0856, gamma2=31.9456)
STATES = ["theta", "alpha", "theta_dot", "alpha_dot"]


def test_literal_readings_are_selectable_and_ill_posed(dfjm_fmu):
    """ERRATA: read literally, Eq. 49+65 asks for thousands of volts at t = 0 and both literal
    readings throw the link out of any bound within a second."""
    z, alpha, beta = lie(DFJM_X0, DFJM_PARAMS)
    d = POINT_B
    lam = d["lam"]
    sigma0 = z[3] + 3 * lam * z[2] + 3 * lam ** 2 * z[1] + lam ** 3 * z[0]
    big_lam0 = 3 * lam * z[3] + 3 * lam ** 2 * z[2] + lam ** 3 * z[1]
    v0 = -(d["k1"] * z[0] + d["k2"] * z[1] + d["k3"] * z[2] + d["k4"] * z[3])
    u0_eq49 = (v0 - alpha) / beta - (alpha + big_lam0) / beta + d["K0"] * min(1.0, sigma0 / d["phi0"])
    with Plant(dfjm_fmu) as plant:
        for reading in ("eq49+65", "eq50-double-alpha"):
            res = Master(plant, [ARSMCController(**POINT_B, reading=reading)]).run(RunSettings(stop_time=1.0))
            assert res.status.value == "diverged" and res.stop_time < 1.0, (reading, res.status, res.stop_time)
            if reading == "eq49+65":
                assert res.data["u"].iloc[0] == pytest.approx(u0_eq49, rel=1e-12)
                assert res.data["u"].iloc[0] > 1000  # volts, for a servo that needs well under 1 V
    with pytest.raises(ValueError, match="unknown ARSMC reading"):
        ARSMCController(**POINT_B, reading="nope")


def test_phi_floor_holds_under_the_literal_reading(dfjm_fmu):
    """The printed phi' drives phi negative within steps; the floor keeps it at phi_min instead."""
    with Plant(dfjm_fmu) as plant:
        res = Master(plant, [ARSMCController(**POINT_B, reading="eq49+65", phi_min=1e-6, expose_states=True)]).run(
            RunSettings(stop_time=0.5, bound=1e12))
    phi = res.data["phi"].to_numpy()
    assert phi.min() == 1e-6 and (phi >= 1e-6).all()


@pytest.mark.parametrize("floor", [1e-9, 1e-3])
def test_gradient_reading_matches_the_sampled_loop_typed_in_again(dfjm_fmu, floor):
    """phi' = -gamma2 K dsat (sigma/phi)^2 (Eqs. 55-59 for this law): phi falls to its floor at once
    and stays there (ERRATA's correction); the FMU loop equals the scipy loop step for step."""
    step, n = 1e-3, 500
    with Plant(dfjm_fmu) as plant:
        res = Master(plant, [ARSMCController(**POINT_B, reading="gradient", phi_min=floor, expose_states=True)]).run(
            RunSettings(stop_time=n * step, step=step))
    assert res.ok, res.message
    xs, cmd, phis = zoh_arsmc(POINT_B, DFJM_PARAMS, DFJM_PARAMS, step, n, sign=-1.0, floor=floor)
    assert np.abs(res.data[STATES].to_numpy() - xs).max() < 1e-9
    assert np.abs(res.data["v_cmd"].to_numpy() - cmd).max() < 1e-9 * np.abs(cmd).max()
    phi = res.data["phi"].to_numpy()
    assert phi.min() == floor and (phi >= floor).all()
    assert (phi[5:] == floor).all() and (phis[5:] == floor).all()
    # the errata reading's phi instead only grows
    with Plant(dfjm_fmu) as plant:
        plus = Master(plant, [ARSMCController(**POINT_B, expose_states=True)]).run(RunSettings(stop_time=n * step))
    assert (np.diff(plus.data["phi"].to_numpy()) >= 0).all() and plus.data["phi"].iloc[-1] > POINT_B["phi0"]


def test_point_a_fails_in_continuous_time_too(dfjm_fmu):
    """The corrected explanation of A: its phi only grows (1.1 -> ~55) and K/phi collapses; that, not
    the 1 ms sampling, is why it fails. A continuous scipy reference is as bad as the sampled loop."""
    f1_cont, _, sol = continuous_arsmc(POINT_A)
    with Plant(dfjm_fmu) as plant:
        res = Master(plant, [ARSMCController(**POINT_A, expose_states=True)]).run(RunSettings(stop_time=15.0))
        zero = Master(plant, []).run(RunSettings(stop_time=15.0))
    f1_sampled = metrics(res).f1
    f1_zero = metrics(zero).f1
    assert f1_cont > 20 * f1_zero and f1_sampled > 20 * f1_zero  # both far worse than u = 0
    assert f1_cont > f1_sampled  # sampling is not what breaks it
    assert sol.y[5, -1] > 40 * POINT_A["phi0"] and res.data["phi"].iloc[-1] > 40 * POINT_A["phi0"]


def test_nested_design_space_arsmc_with_lam_k0_gamma1_zero_is_fbl_bit_for_bit(dfjm_fmu):
    """Why "the ARSMC-FBL front dominates the FBL front" is nearly guaranteed: FBL is inside it."""
    k = dict(k1=360.961, k2=940.895, k3=264.895, k4=12.5703)
    with Plant(dfjm_fmu) as plant:
        a = Master(plant, [ARSMCController(**k, lam=0.0, K0=0.0, phi0=1.0, gamma1=0.0, gamma2=42.0)]).run(
            RunSettings(stop_time=2.0))
        f = Master(plant, [FBLController(**k)]).run(RunSettings(stop_time=2.0))
    for col in STATES + ["u"]:  # the loop itself, bit for bit
        assert (a.data[col].to_numpy() == f.data[col].to_numpy()).all(), col
    # the reported command is beta*u in ARSMC and v - alpha in FBL: equal up to rounding
    np.testing.assert_allclose(a.data["v_cmd"], f.data["v_cmd"], rtol=1e-12, atol=1e-9)
    assert np.abs(f.data["u"]).max() > 0
