"""The DFJM controllers typed in again from ERRATA's equations, with the controller's model and the
plant's truth as separate parameter sets. Nothing here imports pyco."""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from reference import DFJM_PARAMS, DFJM_X0, dfjm_constants, dfjm_rhs


def lie(x, p: dict):
    """z1..z4, alpha, beta of the model ``p`` at state x."""
    n1, n2, n3 = dfjm_constants(p)
    c = p["m"] * p["g"] * p["h"] / p["J_l"]
    ks = p["K_s"] / p["J_l"]
    A, B = c * np.cos(x[0] + x[1]), c * np.sin(x[0] + x[1])
    z = [x[0] + x[1], x[2] + x[3], B - ks * x[1], A * (x[2] + x[3]) - ks * x[3]]
    alpha = A * B - B * z[1] ** 2 - ks * (A + n1) * x[1] - ks * n2 * x[2] - ks * B
    return z, alpha, ks * n3


def fbl(x, d: dict, p: dict) -> float:
    z, alpha, beta = lie(x, p)
    v = -(d["k1"] * z[0] + d["k2"] * z[1] + d["k3"] * z[2] + d["k4"] * z[3])
    return (v - alpha) / beta


def arsmc(x, K, phi, d: dict, p: dict, sign: float = 1.0):
    """u, K', phi' of ARSMC-FBL; ``sign`` +1 is the errata reading, -1 the gradient one."""
    z, alpha, beta = lie(x, p)
    lam = d["lam"]
    s = z[3] + 3 * lam * z[2] + 3 * lam ** 2 * z[1] + lam ** 3 * z[0]
    L = 3 * lam * z[3] + 3 * lam ** 2 * z[2] + lam ** 3 * z[1]
    r = s / phi
    sat = min(1.0, max(-1.0, r))
    v = -(d["k1"] * z[0] + d["k2"] * z[1] + d["k3"] * z[2] + d["k4"] * z[3])
    u = (v - alpha) / beta - (L + K * sat) / beta
    return u, beta, d["gamma1"] * s * sat, sign * d["gamma2"] * K * (1.0 if abs(r) < 1 else 0.0) * r * r


def zoh_arsmc(d: dict, plant: dict, model: dict, step: float, n: int, sign: float = 1.0, floor: float = 1e-9,
              x0=DFJM_X0):
    """The sampled loop as on hardware: u held over each step, K and phi by Euler, phi kept >= floor.
    Returns states (rows t_0..t_n), beta*u and phi at each t_k."""
    xs, cmd, phis = [np.asarray(x0, float)], [], []
    K, phi = d["K0"], d["phi0"]
    for k in range(n + 1):
        u, beta, dK, dphi = arsmc(xs[-1], K, phi, d, model, sign)
        cmd.append(beta * u)
        phis.append(phi)
        if k == n:
            break
        sol = solve_ivp(lambda _t, x: dfjm_rhs(x, u, 0.0, plant), (0, step), xs[-1], method="DOP853", rtol=1e-12,
                        atol=1e-14)
        xs.append(sol.y[:, -1])
        K, phi = K + step * dK, max(floor, phi + step * dphi)
    return np.array(xs), np.array(cmd), np.array(phis)


def zoh_fbl(d: dict, plant: dict, model: dict, step: float, n: int, x0=DFJM_X0):
    xs, us = [np.asarray(x0, float)], []
    for k in range(n + 1):
        u = fbl(xs[-1], d, model)
        us.append(u)
        if k == n:
            break
        sol = solve_ivp(lambda _t, x: dfjm_rhs(x, u, 0.0, plant), (0, step), xs[-1], method="DOP853", rtol=1e-12,
                        atol=1e-14)
        xs.append(sol.y[:, -1])
    return np.array(xs), np.array(us)


def continuous_arsmc(d: dict, plant: dict = DFJM_PARAMS, model: dict = DFJM_PARAMS, stop: float = 15.0,
                     sign: float = 1.0, floor: float = 1e-9, method: str = "LSODA"):
    """Plant, K and phi as one continuous-time ODE (no sampling); f1, f2 (integral + peak of |beta u|)."""

    def rhs(t, y):
        u, _, dK, dphi = arsmc(y[:4], y[4], max(y[5], floor), d, model, sign)
        if y[5] <= floor and dphi < 0:
            dphi = 0.0
        return [*dfjm_rhs(y[:4], u, 0.0, plant), dK, dphi]

    t = np.linspace(0, stop, int(round(stop / 1e-3)) + 1)
    sol = solve_ivp(rhs, (0, stop), [*DFJM_X0, d["K0"], d["phi0"]], method=method, rtol=1e-9, atol=1e-12,
                    t_eval=t, max_step=1e-3)
    assert sol.success, sol.message
    c = np.array([abs(arsmc(sol.y[:4, k], sol.y[4, k], sol.y[5, k], d, model, sign)[0]
                      * arsmc(sol.y[:4, k], sol.y[4, k], sol.y[5, k], d, model, sign)[1]) for k in range(len(t))])
    f1 = np.trapezoid(np.abs(sol.y[0]), t) + np.trapezoid(np.abs(sol.y[1]), t)
    return f1, np.trapezoid(c, t) + c.max(), sol
