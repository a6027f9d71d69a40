"""Linear feedback blocks: the simplest controllers, used by tests, examples and benchmarks."""

from __future__ import annotations

from typing import Sequence

from .base import Block

__all__ = ["StateFeedback", "Gain"]


class StateFeedback(Block):
    """``u = -sum(k_i * x_i) + offset`` over the measured signals ``measured``."""

    def __init__(self, measured: Sequence[str], gains: Sequence[float], output: str = "u", offset: float = 0.0):
        if len(measured) != len(gains):
            raise ValueError("StateFeedback: one gain per measured signal")
        self.inputs = tuple(measured)
        self.outputs = (output,)
        self.gains = [float(k) for k in gains]
        self.offset = float(offset)

    def _outputs(self, t, x, u):
        acc = self.offset
        for k, v in zip(self.gains, u):
            acc = acc - k * v
        return (acc,)


class Gain(Block):
    """``output = k * input``: a proportional controller."""

    def __init__(self, input: str, output: str, k: float):
        self.inputs = (input,)
        self.outputs = (output,)
        self.k = float(k)

    def _outputs(self, t, x, u):
        return (self.k * u[0],)
