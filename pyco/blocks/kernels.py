"""Lockstep kernels of the generic blocks (:mod:`pyco.lockstep`): the same arithmetic, one instance at a time.

Each kernel repeats its block's ``_outputs``/``_derivatives`` operation for operation (same order, so
the same rounding), reading the stacked block's numbers as one row ``p`` per instance. Blocks or
settings without a kernel here (a typed ``Constant``, ``Schedule``, whose changes go to plant
parameters set from Python anyway, the estimator, LQR's design step) run interpreted.
"""

from __future__ import annotations

import math

import numpy as np
import numba

from ..lockstep import Kernel, register_kernel
from .linear import Gain, StateFeedback
from .pid import PID
from .sources import Constant, SineBurst, Step

__all__: list[str] = []


def _col(n: int, *values) -> np.ndarray:
    """``(n, len(values))``: each value (a number or a stacked array) as one column."""
    return np.column_stack([np.broadcast_to(np.asarray(v, float), (n,)) for v in values]) if values else np.zeros((n, 1))


@numba.njit
def _clip(v, lo, hi):
    # np.clip's minimum(maximum(v, lo), hi), NaN passed through
    if v < lo:
        return lo
    if v > hi:
        return hi
    return v


@numba.njit
def _constant(t, h, x, u, p, y, dx):
    y[0] = p[0]


@numba.njit
def _step(t, h, x, u, p, y, dx):  # p: time, after, before
    y[0] = p[1] if t >= p[0] - 1e-12 else p[2]


@numba.njit
def _sine_burst(t, h, x, u, p, y, dx):  # p: amplitude, start, half_period, duration
    if p[1] < t and t < p[1] + p[3]:
        y[0] = p[0] * np.sin((t - p[1]) * math.pi / p[2])
    else:
        y[0] = 0.0


@numba.njit
def _gain(t, h, x, u, p, y, dx):
    y[0] = p[0] * u[0]


@numba.njit
def _state_feedback(t, h, x, u, p, y, dx):
    # p: offset, lower, upper, limited, n, then n gains, n setpoints, n reference indices (-1: setpoint)
    n = int(p[4])
    acc = p[0]
    for i in range(n):
        j = int(p[5 + 2 * n + i])
        ref = u[j] if j >= 0 else p[5 + n + i]
        acc = acc - p[5 + i] * (u[i] - ref)
    if p[3] > 0.5:
        acc = _clip(acc, p[1], p[2])
    y[0] = acc


@numba.njit
def _pid(t, h, x, u, p, y, dx):  # p: kp, ki, kd, h (the block's), lower, upper
    I, e_prev, started = x[0], x[1], x[2]
    e = u[0] - u[1]
    de = (e - e_prev) / p[3] if started > 0.5 else 0.0
    raw = p[0] * e + p[1] * I + p[2] * de
    y[0] = _clip(raw, p[4], p[5])
    hold = (raw > p[5] and e > 0) or (raw < p[4] and e < 0)
    dx[0] = 0.0 if hold else e
    dx[1] = (e - e_prev) / p[3]
    dx[2] = (1.0 - started) / p[3]


def _constant_kernel(b: Constant, n: int):
    if isinstance(b.value, (bool, int, str, bytes)):
        return "Constant with a typed (non-float) value"
    return Kernel(_constant, _col(n, b.value))


def _state_feedback_kernel(b: StateFeedback, n: int):
    m = len(b.gains)
    refs = [float(b._ref_index.get(i, -1)) for i in range(m)]
    limited = 1.0 if b._limited else 0.0
    return Kernel(_state_feedback, _col(n, b.offset, b.lower, b.upper, limited, float(m), *b.gains, *b.setpoints, *refs))


register_kernel(Constant, _constant_kernel)
register_kernel(Step, lambda b, n: Kernel(_step, _col(n, b.time, b.after, b.before)))
register_kernel(SineBurst, lambda b, n: Kernel(_sine_burst, _col(n, b.amplitude, b.start, b.half_period, b.duration)))
register_kernel(Gain, lambda b, n: Kernel(_gain, _col(n, b.k)))
register_kernel(StateFeedback, _state_feedback_kernel)
register_kernel(PID, lambda b, n: Kernel(_pid, _col(n, b.kp, b.ki, b.kd, b.h, b.lower, b.upper)))
