"""Lockstep kernels of the DFJM's controllers (:mod:`pyco.lockstep`): FBL and ARSMC-FBL, per instance.

They repeat :func:`pyco.dfjm.lie.linearise`, :class:`~pyco.dfjm.fbl.FBLController` and
:class:`~pyco.dfjm.arsmc.ARSMCController` operation for operation (same order, so the same
rounding); ``tests/test_lockstep.py`` compares them with the interpreted blocks to 1e-12, which catches a
change in those modules that is not repeated here. Supported: every reading, with or without
``expose_states``, the controller's own model (its constants are kernel parameters: with nothing
measured, the five products and quotients the linearisation forms from them, formed once) and
``measured`` constants (read from the plant's parameters each step, as inputs: the kernel's
parameters say which input holds which); ``online=True`` (coefficients read as signals each step)
runs interpreted.
numba is imported on first use, so importing the case does not need it.
"""

from __future__ import annotations

import numpy as np

from ..lockstep import Kernel, register_kernel
from .arsmc import READINGS, ARSMCController
from .fbl import FBLController

__all__: list[str] = []

_FNS: dict[str, object] = {}


def _compiled() -> dict:
    if _FNS:
        return _FNS
    import numba

    @numba.njit(inline="always")
    def believed(u, p, o, j):
        # constant j: the model's p[o + j], or read from the plant (measured) at u[p[o + 8 + j]]
        s = p[o + 8 + j]
        return u[int(s)] if s >= 0.0 else p[o + j]

    @numba.njit(inline="always")
    def linearise_with(x1, x2, x3, x4, c, ks, N1, ksN2, beta):
        # lie.linearise from c = m g h / J_l, ks = K_s / J_l, N1, ks N2 and beta = ks N3 (each
        # product in the order lie.linearise forms it, so the same rounding)
        q = x1 + x2
        a = c * np.cos(q)
        b = c * np.sin(q)
        z2 = x3 + x4
        z3 = b - ks * x2
        z4 = a * z2 - ks * x4
        alpha = a * b - b * z2 * z2 - ks * (a + N1) * x2 - ksN2 * x3 - ks * b
        return q, z2, z3, z4, alpha, beta

    @numba.njit(inline="always")  # inlined: a call would pass (and reference-count) two arrays per step
    def linearise(u, p, o):
        # the states from the inputs, the believed constants (m g h J_l K_s N1 N2 N3) from p[o:o + 8]
        # or, for the measured ones, from the inputs (p[o + 8:o + 16] says where)
        m, g, hh, J_l = believed(u, p, o, 0), believed(u, p, o, 1), believed(u, p, o, 2), believed(u, p, o, 3)
        K_s, N1, N2, N3 = believed(u, p, o, 4), believed(u, p, o, 5), believed(u, p, o, 6), believed(u, p, o, 7)
        ks = K_s / J_l
        return linearise_with(u[0], u[1], u[2], u[3], m * g * hh / J_l, ks, N1, ks * N2, ks * N3)

    @numba.njit(inline="always")
    def linearise_fixed(u, p, o):
        # nothing measured: p[o:o + 5] holds c, ks, N1, ks N2, beta, formed once (_FIXED) as
        # linearise forms them each step, so the same values without two divisions a step
        return linearise_with(u[0], u[1], u[2], u[3], p[o], p[o + 1], p[o + 2], p[o + 3], p[o + 4])

    def fbl_with(lin):
        @numba.njit
        def fbl(t, h, x, u, p, y, dx):  # p: k1..k4, then the constants as lin reads them from p[4:]
            z1, z2, z3, z4, alpha, beta = lin(u, p, 4)
            v = -(p[0] * z1 + p[1] * z2 + p[2] * z3 + p[3] * z4)
            cmd = v - alpha
            y[0] = cmd / beta
            y[1] = cmd
        return fbl

    def arsmc_with(lin):
        @numba.njit
        def arsmc(t, h, x, u, p, y, dx):
            # p: k1..k4, c1, c2, c3, gamma1, gamma2, phi_min, reading (READINGS' index: 0 errata,
            # 1 gradient, 2 eq49+65, 3 eq50-double-alpha), expose, then the constants as lin reads
            # them from p[12:]
            z1, z2, z3, z4, alpha, beta = lin(u, p, 12)
            K, phi = x[0], x[1]
            c1, c2, c3 = p[4], p[5], p[6]
            big_lam = c1 * z4 + c2 * z3 + c3 * z2
            sigma = z4 + c1 * z3 + c2 * z2 + c3 * z1
            ratio = sigma / phi
            sat = -1.0 if ratio < -1.0 else (1.0 if ratio > 1.0 else ratio)
            v = -(p[0] * z1 + p[1] * z2 + p[2] * z3 + p[3] * z4)
            u_fbl = (v - alpha) / beta
            reading = p[10]
            if reading == 0.0 or reading == 1.0:
                volts = u_fbl - (big_lam + K * sat) / beta
            elif reading == 2.0:
                volts = u_fbl - (alpha + big_lam) / beta + K * sat
            else:
                volts = u_fbl - (alpha + big_lam + K * sat) / beta
            y[0] = volts
            y[1] = beta * volts
            y[2] = sigma
            if p[11] > 0.5:
                y[3] = K
                y[4] = phi
            dsat = 1.0 if (ratio > -1.0 and ratio < 1.0) else 0.0
            g1, g2 = p[7], p[8]
            if reading == 0.0:
                dx[0] = g1 * sigma * sat
                dx[1] = g2 * K * dsat * ratio * ratio
            elif reading == 1.0:
                dx[0] = g1 * sigma * sat
                dx[1] = -g2 * K * dsat * ratio * ratio
            else:
                dx[0] = -g1 * sigma * beta * sat
                dx[1] = g2 * K * beta * dsat * ratio * ratio
        return arsmc

    @numba.njit
    def arsmc_constrain(x, p):
        if x[1] < p[9]:
            x[1] = p[9]

    _FNS.update(fbl=fbl_with(linearise), arsmc=arsmc_with(linearise), fbl_fixed=fbl_with(linearise_fixed),
                arsmc_fixed=arsmc_with(linearise_fixed), arsmc_constrain=arsmc_constrain)
    return _FNS


def _col(n: int, *values) -> np.ndarray:
    return np.column_stack([np.broadcast_to(np.asarray(v, float), (n,)) for v in values])


def _constants(b) -> tuple[str, list]:
    """The kernel's variant and its constants: with nothing measured (the default) ``_fixed``, the
    five numbers ``linearise_fixed`` reads, formed here once as ``linearise`` forms them each step
    (the same operations in the same order on float64, so the same values); else the eight believed
    constants and, per constant, the input index it is measured at (``_measured_at``) or -1."""
    if not b._measured_at:
        m, g, hh, J_l, K_s, N1, N2, N3 = (np.asarray(v, float) for v in b._constants)
        ks = K_s / J_l
        return "_fixed", [m * g * hh / J_l, ks, N1, ks * N2, ks * N3]
    return "", [*b._constants, *(float(b._measured_at.get(j, -1)) for j in range(len(b._constants)))]


def _fbl_kernel(b: FBLController, n: int):
    variant, constants = _constants(b)
    return Kernel(_compiled()["fbl" + variant], _col(n, *b.k, *constants))


def _arsmc_kernel(b: ARSMCController, n: int):
    if b.online:
        return "ARSMCController(online=True) reads its coefficients as signals: interpreted only"
    if b.reading not in READINGS:
        return f"ARSMCController reading {b.reading!r} has no kernel"
    f = _compiled()
    variant, constants = _constants(b)
    return Kernel(f["arsmc" + variant], _col(n, *b.k, b._c1, b._c2, b._c3, b.gamma1, b.gamma2, b.phi_min,
                                             float(READINGS.index(b.reading)), 1.0 if b.expose_states else 0.0,
                                             *constants),
                  constrain=f["arsmc_constrain"])


register_kernel(FBLController, _fbl_kernel)
register_kernel(ARSMCController, _arsmc_kernel)
