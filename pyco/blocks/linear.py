"""Linear feedback blocks: state feedback (the law of ``state-feedback`` and ``lqr``) and a gain."""

from __future__ import annotations

import math
from typing import Mapping, Sequence

import numpy as np

from .base import Block

__all__ = ["StateFeedback", "Gain"]


class StateFeedback(Block):
    """``u = clip(offset - sum_i k_i (x_i - x_ref_i), lower, upper)`` over the measured signals.

    Parameters
    ----------
    measured:
        The signals fed back (plant outputs, by role), in the order of ``gains``.
    gains:
        One gain per measured signal.
    output:
        The signal written (a plant input role).
    offset:
        Added to the feedback (the input at the operating point, for a linearised design).
    setpoints:
        Constant ``x_ref_i``, one per measured signal (default: zeros).
    references:
        ``{measured: signal}``: those ``x_ref_i`` are read from a signal instead (a reference
        source), replacing their setpoints.
    lower, upper:
        Actuator limits (default: none).
    """

    def __init__(self, measured: Sequence[str], gains: Sequence[float], output: str = "u", offset: float = 0.0,
                 setpoints: Sequence[float] | None = None, references: Mapping[str, str] | None = None,
                 lower: float = -math.inf, upper: float = math.inf):
        if len(measured) != len(gains):
            raise ValueError("StateFeedback: one gain per measured signal")
        if setpoints is not None and len(setpoints) != len(measured):
            raise ValueError("StateFeedback: one setpoint per measured signal")
        references = dict(references or {})
        unknown = [m for m in references if m not in measured]
        if unknown:
            raise ValueError(f"StateFeedback: references for {unknown}, which are not measured ({list(measured)})")
        if not (lower < upper):
            raise ValueError(f"StateFeedback: the lower limit {lower} must be below the upper limit {upper}")
        ref_signals = list(dict.fromkeys(references.values()))
        self.inputs = tuple(measured) + tuple(ref_signals)
        self.outputs = (output,)
        self.gains = [float(k) for k in gains]
        self.offset = float(offset)
        self.setpoints = [float(v) for v in setpoints] if setpoints is not None else [0.0] * len(self.gains)
        # names (not numbers) so that blocks batched together share them (pyco.blocks.stack); the
        # index of each measured signal's reference among the inputs, if it has one
        self.references = tuple(sorted(references.items()))
        # (a dict: pyco.blocks.stack turns sequences of numbers into arrays, this must stay as it is)
        n = len(self.gains)
        self._ref_index = {i: n + ref_signals.index(references[m]) for i, m in enumerate(measured) if m in references}
        self.lower, self.upper = float(lower), float(upper)
        self._limited = math.isfinite(self.lower) or math.isfinite(self.upper)

    def _outputs(self, t, x, u):
        acc = self.offset
        for i, (k, v) in enumerate(zip(self.gains, u)):
            j = self._ref_index.get(i)
            acc = acc - k * (v - (u[j] if j is not None else self.setpoints[i]))
        if self._limited:
            if isinstance(acc, float):
                acc = min(max(acc, self.lower), self.upper)
            else:
                acc = np.clip(acc, self.lower, self.upper)
        return (acc,)


class Gain(Block):
    """``output = k * input``: a proportional controller."""

    def __init__(self, input: str, output: str, k: float):
        self.inputs = (input,)
        self.outputs = (output,)
        self.k = float(k)

    def _outputs(self, t, x, u):
        return (self.k * u[0],)
