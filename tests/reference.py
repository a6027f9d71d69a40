"""Independent reference models for the tests: the paper's equations typed in again by hand.

Nothing here imports pyco: these are what the FMU and the master are checked against.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

# Table 1
DFJM_PARAMS = dict(m=0.403, h=0.06, g=-9.81, eta_g=0.9, eta_m=0.69, R_m=2.6, K_g=70.0, K_t=7.67e-3,
                   K_m=7.67e-3, J_l=0.0035, K_s=1.2485, B_eq=0.004, J_eq=0.0026)
DFJM_X0 = np.array([-np.pi / 180, 0.0, 0.0, 0.0])


def dfjm_constants(p: dict) -> tuple[float, float, float]:
    """N1, N2, N3 of Eqs. 10-12."""
    n1 = -p["K_s"] * (p["J_eq"] + p["J_l"]) / (p["J_eq"] * p["J_l"])
    n2 = (p["eta_m"] * p["eta_g"] * p["K_t"] * p["K_m"] * p["K_g"] ** 2 + p["B_eq"] * p["R_m"]) / (p["R_m"] * p["J_eq"])
    n3 = p["eta_m"] * p["eta_g"] * p["K_g"] * p["K_t"] / (p["R_m"] * p["J_eq"])
    return n1, n2, n3


def dfjm_rhs(x, u: float, d: float, p: dict) -> np.ndarray:
    """Eq. 9: x = [theta, alpha, theta_dot, alpha_dot]; d enters the link's angular acceleration."""
    n1, n2, n3 = dfjm_constants(p)
    x1, x2, x3, x4 = x
    return np.array([
        x3,
        x4,
        p["K_s"] / p["J_eq"] * x2 - n2 * x3 + n3 * u,
        n1 * x2 + n2 * x3 + p["m"] * p["g"] * p["h"] / p["J_l"] * np.sin(x1 + x2) - n3 * u + d,
    ])


def integrate(rhs, x0, t_grid, **kw) -> np.ndarray:
    """States on ``t_grid`` (rows = times) by DOP853 at tight tolerances."""
    sol = solve_ivp(lambda t, x: rhs(t, x), (t_grid[0], t_grid[-1]), x0, method="DOP853",
                    rtol=1e-13, atol=1e-15, t_eval=t_grid, **kw)
    assert sol.success, sol.message
    return sol.y.T


def pendulum_rhs(x, tau: float, p: dict) -> np.ndarray:
    m, l, b, g = p["m"], p["l"], p["b"], p["g"]
    return np.array([x[1], (tau - b * x[1] - m * g * l * np.sin(x[0])) / (m * l * l)])


PENDULUM_PARAMS = dict(m=0.5, l=0.3, b=0.02, g=9.81)


def zoh_closed_loop(rhs, control, x0, step: float, n: int, params=lambda t: None, z0=()):
    """Sampled closed loop written independently of pyco: at each t_k the controller sees x(t_k)
    (and its own states z_k), its output is held over [t_k, t_k + step] while scipy integrates the
    plant, and its states advance by one Euler step.

    ``rhs(x, u, p)`` is the plant, ``control(t, x, z, p) -> (u, dz)``, ``params(t)`` the plant
    parameters in force on the interval starting at ``t``.  Returns the states at t_0..t_n
    (rows) and the controls u_0..u_n.
    """
    xs = [np.asarray(x0, float)]
    us = []
    z = np.asarray(z0, float)
    for k in range(n + 1):
        t = k * step
        p = params(t)
        u, dz = control(t, xs[-1], z, p)
        us.append(u)
        if k == n:
            break
        sol = solve_ivp(lambda _t, x: rhs(x, u, p), (t, t + step), xs[-1], method="DOP853", rtol=1e-12, atol=1e-14)
        xs.append(sol.y[:, -1])
        z = z + step * np.asarray(dz, float)
    return np.array(xs), np.array(us)
