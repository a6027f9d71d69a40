"""Adaptive robust sliding mode on top of feedback linearisation (ARSMC-FBL, Sections 4-5).

With ``sigma = z4 + 3 lam z3 + 3 lam^2 z2 + lam^3 z1`` and ``Lam = 3 lam z4 + 3 lam^2 z3 + lam^3 z2``,
three readings of the paper's equations are selectable by name (``ERRATA.md``):

``"errata"`` (default; the reading that is stable for the paper's points B and C)
    ``u = (v - alpha)/beta - (Lam + K sat(sigma/phi))/beta``  (Eq. 50 with alpha cancelled once),
    ``K' = gamma1 sigma sat(sigma/phi)``, ``phi' = gamma2 K dsat (sigma/phi)^2`` (Eqs. 60-61, b cancelled).
``"eq49+65"`` (literal)
    ``u = u_FBL + u_eq + K sat(sigma/phi)`` with ``u_eq = -(alpha + Lam)/beta`` and K in volts,
    ``K' = -gamma1 sigma beta sat``, ``phi' = gamma2 K beta dsat (sigma/phi)^2`` (Eqs. 60-61 as printed).
``"eq50-double-alpha"`` (literal)
    ``u = u_FBL - (alpha + Lam + K sat)/beta`` (Eq. 65 + Eq. 50: alpha counted twice), Eqs. 60-61 as printed.

K and phi are the block's states (``K(0) = K0``, ``phi(0) = phi0``); phi is kept at or above
``phi_min`` so the boundary layer never closes or turns negative.
"""

from __future__ import annotations

from ..blocks.base import Block
from .fbl import STATE_ROLES
from .lie import PLANT_PARAMETERS, linearise, ops_for

__all__ = ["ARSMCController", "READINGS", "DESIGN_VARIABLES", "ONLINE_COEFFICIENTS"]

READINGS = ("errata", "eq49+65", "eq50-double-alpha")
# the paper's design vector, in its order (Section 7)
DESIGN_VARIABLES = ("k1", "k2", "k3", "k4", "gamma1", "gamma2", "lam", "K0", "phi0")
# what an online controller reads each step (K0 and phi0 only start the states)
ONLINE_COEFFICIENTS = ("k1", "k2", "k3", "k4", "lam", "gamma1", "gamma2")
_N_FIXED = 12  # state roles + plant parameters, before the online coefficients


class ARSMCController(Block):
    """ARSMC-FBL controller of the DFJM.

    Parameters
    ----------
    k1, k2, k3, k4:
        FBL gains (Eq. 37).
    lam:
        Slope of the sliding surface (Eq. 39).
    K0, phi0:
        Initial switching gain and boundary-layer width.
    gamma1, gamma2:
        Adaptation rates of K and phi (Eqs. 60-61).
    reading:
        One of :data:`READINGS` (default ``"errata"``).
    phi_min:
        Floor of the boundary-layer width.
    expose_states:
        Also output ``K`` and ``phi`` as signals, so they are recorded (Figs. 16-17).
    online:
        Read ``k1..k4, lam, gamma1, gamma2`` as input signals each step (from an estimator block)
        instead of the constructor's values; K and phi carry on undisturbed when they change (K0
        and phi0 set only the initial state).

    Inputs: state roles and plant parameters (as :class:`~pyco.dfjm.fbl.FBLController`).
    Outputs: ``u`` (V), ``v_cmd = beta * u``, ``sigma``. States: ``K``, ``phi``.
    """

    states = ("K", "phi")

    def __init__(self, k1, k2, k3, k4, lam, K0, phi0, gamma1, gamma2, reading: str = "errata",
                 phi_min: float = 1e-9, output: str = "u", online: bool = False, expose_states: bool = False):
        if reading not in READINGS:
            raise ValueError(f"unknown ARSMC reading {reading!r}; choose one of {', '.join(READINGS)}")
        if not phi0 > 0:
            raise ValueError(f"phi0 must be positive, got {phi0}")
        self.k = (float(k1), float(k2), float(k3), float(k4))
        self.lam, self.K0, self.phi0 = float(lam), float(K0), float(phi0)
        self.gamma1, self.gamma2 = float(gamma1), float(gamma2)
        self.reading = reading
        self.phi_min = float(phi_min)
        self.online = bool(online)
        self.inputs = STATE_ROLES + PLANT_PARAMETERS + (ONLINE_COEFFICIENTS if self.online else ())
        self.expose_states = bool(expose_states)
        self.outputs = (output, "v_cmd", "sigma") + (("K", "phi") if self.expose_states else ())
        self._last = None
        # the sliding surface's coefficients, once (arrays when stacked into a batch)
        self._c1, self._c2, self._c3 = 3 * self.lam, 3 * self.lam ** 2, self.lam ** 3

    @classmethod
    def from_vector(cls, x, **kw) -> "ARSMCController":
        """From the paper's design vector ``[k1, k2, k3, k4, gamma1, gamma2, lam, K0, phi0]``."""
        d = dict(zip(DESIGN_VARIABLES, map(float, x)))
        return cls(d["k1"], d["k2"], d["k3"], d["k4"], d["lam"], d["K0"], d["phi0"], d["gamma1"], d["gamma2"], **kw)

    def initial_state(self):
        return [self.K0, self.phi0]

    def _outputs(self, t, x, u):
        ops = ops_for(u[0])
        lin = linearise(*u[:_N_FIXED], ops=ops)
        K, phi = x
        if self.online:
            k1, k2, k3, k4, lam, g1, g2 = u[_N_FIXED:]
            c1, c2, c3 = 3 * lam, 3 * lam ** 2, lam ** 3
            self._gammas = (g1, g2)
        else:
            c1, c2, c3 = self._c1, self._c2, self._c3
            k1, k2, k3, k4 = self.k
        big_lam = c1 * lin.z4 + c2 * lin.z3 + c3 * lin.z2
        sigma = lin.z4 + c1 * lin.z3 + c2 * lin.z2 + c3 * lin.z1
        ratio = sigma / phi
        sat = ops.clip(ratio, -1.0, 1.0)
        v = -(k1 * lin.z1 + k2 * lin.z2 + k3 * lin.z3 + k4 * lin.z4)
        beta = lin.beta
        u_fbl = (v - lin.alpha) / beta
        if self.reading == "errata":
            volts = u_fbl - (big_lam + K * sat) / beta
        elif self.reading == "eq49+65":
            volts = u_fbl - (lin.alpha + big_lam) / beta + K * sat
        else:  # eq50-double-alpha
            volts = u_fbl - (lin.alpha + big_lam + K * sat) / beta
        self._last = (sigma, sat, ratio, beta)
        if self.expose_states:
            return (volts, beta * volts, sigma, K, phi)
        return (volts, beta * volts, sigma)

    def _derivatives(self, t, x, u):
        sigma, sat, ratio, beta = self._last
        K = x[0]
        dsat = (ratio > -1.0) * (ratio < 1.0) if not isinstance(ratio, float) else (1.0 if -1.0 < ratio < 1.0 else 0.0)
        g1, g2 = self._gammas if self.online else (self.gamma1, self.gamma2)
        if self.reading == "errata":
            return (g1 * sigma * sat, g2 * K * dsat * ratio * ratio)
        return (-g1 * sigma * beta * sat, g2 * K * beta * dsat * ratio * ratio)

    def _constrain(self, x):
        if isinstance(x[1], float):
            if x[1] < self.phi_min:
                x[1] = self.phi_min
        else:
            import numpy as np

            x[1] = np.maximum(x[1], self.phi_min)
        return x
