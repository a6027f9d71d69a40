"""Controllers: the Lie algebra re-derived with sympy, closed loops against independent scipy
references, and FBL's closed-loop poles against its characteristic polynomial."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pyco import Master, Plant, RunSettings
from pyco.dfjm import ARSMCController, FBLController, linearise
from pyco.dfjm.metrics import metrics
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


def _arsmc_reference(d, stop=15.0):
    """ARSMC-FBL (ERRATA reading) typed in again, as one continuous-time ODE of plant + K + phi."""
    p = DFJM_PARAMS
    n1, n2, n3 = dfjm_constants(p)
    c = p["m"] * p["g"] * p["h"] / p["J_l"]
    ks = p["K_s"] / p["J_l"]
    beta = ks * n3
    lam = d["lam"]

    def control(x, K, phi):
        A, B = c * np.cos(x[0] + x[1]), c * np.sin(x[0] + x[1])
        z = [x[0] + x[1], x[2] + x[3], B - ks * x[1], A * (x[2] + x[3]) - ks * x[3]]
        alpha = A * B - B * z[1] ** 2 - ks * (A + n1) * x[1] - ks * n2 * x[2] - ks * B
        s = z[3] + 3 * lam * z[2] + 3 * lam ** 2 * z[1] + lam ** 3 * z[0]
        L = 3 * lam * z[3] + 3 * lam ** 2 * z[2] + lam ** 3 * z[1]
        r = s / phi
        sat = min(1.0, max(-1.0, r))
        v = -(d["k1"] * z[0] + d["k2"] * z[1] + d["k3"] * z[2] + d["k4"] * z[3])
        u = (v - alpha) / beta - (L + K * sat) / beta
        return u, d["gamma1"] * s * sat, d["gamma2"] * K * (1.0 if abs(r) < 1 else 0.0) * r * r

    def rhs(t, y):
        u, dK, dphi = control(y[:4], y[4], y[5])
        return [*dfjm_rhs(y[:4], u, 0.0, p), dK, dphi]

    t = np.linspace(0, stop, int(round(stop / 1e-3)) + 1)
    sol = solve_ivp(rhs, (0, stop), [*DFJM_X0, d["K0"], d["phi0"]], method="LSODA", rtol=1e-9, atol=1e-12,
                    t_eval=t, max_step=1e-3)
    assert sol.success
    us = np.array([control(sol.y[:4, k], sol.y[4, k], sol.y[5, k])[0] for k in range(len(t))])
    f1 = np.trapezoid(np.abs(sol.y[0]), t) + np.trapezoid(np.abs(sol.y[1]), t)
    f2 = np.trapezoid(np.abs(beta * us), t) + np.abs(beta * us).max()
    return f1, f2


@pytest.mark.parametrize("point", [POINT_B, POINT_C], ids=["B", "C"])
def test_arsmc_through_the_fmu_matches_a_continuous_scipy_reference(dfjm_fmu, point):
    with Plant(dfjm_fmu) as plant:
        res = Master(plant, [ARSMCController(**point)]).run(RunSettings(stop_time=15.0, step=1e-3))
    assert res.ok, res.message
    m = metrics(res)
    f1, f2 = _arsmc_reference(point)
    assert m.f1 == pytest.approx(f1, rel=0.01)
    assert m.f2 == pytest.approx(f2, rel=0.01)


def test_fbl_closed_loop_poles_are_the_roots_of_its_polynomial():
    k = (40.0, 90.0, 60.0, 12.0)
    ctrl = FBLController(*k)
    params = _params()

    def closed(x):
        u = ctrl.outputs_at(0.0, [], [*map(float, x), *params])[0]
        return dfjm_rhs(x, u, 0.0, DFJM_PARAMS)

    eps = 1e-6
    J = np.column_stack([(closed(eps * e) - closed(-eps * e)) / (2 * eps) for e in np.eye(4)])
    got = np.sort_complex(np.linalg.eigvals(J))
    want = np.sort_complex(np.roots([1, k[3], k[2], k[1], k[0]]))
    assert np.allclose(got, want, rtol=1e-5, atol=1e-5)


def test_literal_readings_are_selectable_and_ill_posed(dfjm_fmu):
    with Plant(dfjm_fmu) as plant:
        for reading in ("eq49+65", "eq50-double-alpha"):
            res = Master(plant, [ARSMCController(**POINT_B, reading=reading)]).run(RunSettings(stop_time=1.0))
            ok = res.ok and abs(res.data["u"]).max() < 10
            assert not ok, f"{reading}: the literal reading was expected to fail (ERRATA.md)"
    with pytest.raises(ValueError, match="unknown ARSMC reading"):
        ARSMCController(**POINT_B, reading="nope")


def test_phi_is_kept_positive(dfjm_fmu):
    with Plant(dfjm_fmu) as plant:
        res = Master(plant, [ARSMCController(**POINT_B, reading="eq49+65")]).run(RunSettings(stop_time=0.5, bound=1e12))
    assert res.block_states[0][1] > 0
