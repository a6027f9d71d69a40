"""Signal sources: blocks without inputs (constants, steps, the paper's disturbance, schedules)."""

from __future__ import annotations

import math
from typing import Mapping, Sequence

import numpy as np

from .base import Block

__all__ = ["Constant", "Step", "SineBurst", "Schedule"]


class Constant(Block):
    """``signal = value`` at every step (an int, bool or str value stays typed, for such plant inputs)."""

    def __init__(self, signal: str, value: float | int | bool | str):
        self.outputs = (signal,)
        self.value = value if isinstance(value, (bool, int, str, bytes)) else float(value)

    def _outputs(self, t, x, u):
        return (self.value,)


class Step(Block):
    """``before`` until ``time``, ``after`` from it on (the step is taken at the first t >= time)."""

    def __init__(self, signal: str, time: float, after: float, before: float = 0.0):
        self.outputs = (signal,)
        self.time, self.after, self.before = float(time), float(after), float(before)

    def _outputs(self, t, x, u):
        if isinstance(self.time, float):
            return (self.after if t >= self.time - 1e-12 else self.before,)
        return (np.where(t >= self.time - 1e-12, self.after, self.before),)  # a stacked batch


class SineBurst(Block):
    """Eq. 75: ``amplitude * sin(pi (t - start) / half_period)`` for start < t < start + duration.

    The paper's push on the link: amplitude 0.7, start 8 s, half period 0.1 s, duration 0.2 s.
    """

    def __init__(self, signal: str = "d", amplitude: float = 0.7, start: float = 8.0,
                 half_period: float = 0.1, duration: float = 0.2):
        self.outputs = (signal,)
        self.amplitude, self.start = float(amplitude), float(start)
        self.half_period, self.duration = float(half_period), float(duration)

    def _outputs(self, t, x, u):
        if isinstance(self.start, float):
            if self.start < t < self.start + self.duration:
                return (self.amplitude * math.sin((t - self.start) * math.pi / self.half_period),)
            return (0.0,)
        on = (self.start < t) & (t < self.start + self.duration)  # a stacked batch
        return (np.where(on, self.amplitude * np.sin((t - self.start) * math.pi / self.half_period), 0.0),)


class Schedule(Block):
    """Piecewise-constant signals, e.g. plant parameters ``m`` and ``h`` changing during a run.

    Parameters
    ----------
    changes:
        ``{signal: [(t0, v0), (t1, v1), ...]}`` with increasing times; the signal is ``v_i`` from
        ``t_i`` on (and ``v0`` before ``t0``).  Written to a tunable plant parameter, a change takes
        effect for the communication step that starts at the first ``t_k >= t_i``.
    """

    def __init__(self, changes: Mapping[str, Sequence[tuple[float, float]]]):
        self.outputs = tuple(changes)
        self.times = []
        self.values = []
        for sig, points in changes.items():
            pts = sorted((float(a), float(b)) for a, b in points)
            if not pts:
                raise ValueError(f"Schedule: no values for {sig!r}")
            self.times.append(np.array([p[0] for p in pts]))
            self.values.append([p[1] for p in pts])

    def _outputs(self, t, x, u):
        out = []
        for times, values in zip(self.times, self.values):
            i = int(np.searchsorted(times, t + 1e-12, side="right")) - 1
            out.append(values[max(i, 0)])
        return out

    def change_times(self) -> list[float]:
        return sorted({float(t) for ts in self.times for t in ts})
