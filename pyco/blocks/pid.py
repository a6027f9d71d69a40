"""A sampled PID controller with actuator limits and anti-windup by clamping.

At every communication point ``t_k`` (step ``h``), with ``e_k = r_k - y_k``::

    u*_k    = kp e_k + ki I_k + kd (e_k - e_{k-1}) / h        e_{-1} = e_0, I_0 = 0
    u_k     = clip(u*_k, lower, upper)
    I_{k+1} = I_k            if u*_k > upper and e_k > 0, or u*_k < lower and e_k < 0
              I_k + h e_k    otherwise

so the integrator is held while the output is clipped and the error pushes further into the limit
(for ``ki >= 0``, which the bounds of a study should keep).

The master advances block states by ``x_{k+1} = x_k + h dx/dt`` (:mod:`pyco.blocks.base`): the
integrator is such a state with ``dI/dt = e_k`` (or 0 while clamped), which is exactly the sum
above. The previous error is a state driven to ``e_k`` in one step (``d/dt = (e_k - e_prev)/h``,
exact up to rounding), and a third state marks that the first step has happened, so the first
derivative term is 0 (``e_{-1} = e_0``).
"""

from __future__ import annotations

import math

import numpy as np

from .base import Block

__all__ = ["PID"]


class PID(Block):
    """Parameters
    ----------
    reference:
        Signal read as the reference ``r``.
    measured:
        Signal read as the measured output ``y``.
    output:
        Signal written as the control ``u`` (a plant input role).
    kp, ki, kd:
        Proportional, integral and derivative gains.
    step:
        The communication step ``h`` of the runs it is used in (s); a run of another step is
        refused (``sample_step``).
    lower, upper:
        Actuator limits (default: none, ``-inf`` and ``inf``).
    """

    states = ("I", "e_prev", "started")

    def __init__(self, reference: str, measured: str, output: str, kp: float = 0.0, ki: float = 0.0, kd: float = 0.0,
                 step: float = 1e-3, lower: float = -math.inf, upper: float = math.inf):
        if not (step > 0):
            raise ValueError(f"PID: the step must be positive, got {step}")
        if not (lower < upper):
            raise ValueError(f"PID: the lower limit {lower} must be below the upper limit {upper}")
        self.inputs = (reference, measured)
        self.outputs = (output,)
        self.kp, self.ki, self.kd = float(kp), float(ki), float(kd)
        self.h = float(step)
        self.lower, self.upper = float(lower), float(upper)

    @property
    def sample_step(self):
        """The step the law is built for (the contract's name for ``h``: the masters check it)."""
        return self.h

    def _law(self, x, u):
        I, e_prev, started = x
        e = u[0] - u[1]
        if isinstance(started, float):
            de = (e - e_prev) / self.h if started > 0.5 else 0.0
        else:  # a stacked batch: arrays of shape (N,)
            de = np.where(started > 0.5, (e - e_prev) / self.h, 0.0)
        raw = self.kp * e + self.ki * I + self.kd * de
        return e, raw

    def _outputs(self, t, x, u):
        _, raw = self._law(x, u)
        if isinstance(raw, float):
            return (min(max(raw, self.lower), self.upper),)
        return (np.clip(raw, self.lower, self.upper),)

    def _derivatives(self, t, x, u):
        e, raw = self._law(x, u)
        _, e_prev, started = x
        if isinstance(raw, float):
            hold = (raw > self.upper and e > 0) or (raw < self.lower and e < 0)
            dI = 0.0 if hold else e
        else:
            hold = ((raw > self.upper) & (e > 0)) | ((raw < self.lower) & (e < 0))
            dI = np.where(hold, 0.0, e)
        return (dI, (e - e_prev) / self.h, (1.0 - started) / self.h)
