"""Blocks that fail on purpose, importable by worker processes (Dask and forkserver unpickle them by name)."""

from __future__ import annotations

import ctypes
import math
import time

import numpy as np

from pyco import Block

STATES = ("theta", "alpha", "theta_dot", "alpha_dot")


class Feedback(Block):
    """``u = -(k . x) / divisor``; raises ``RuntimeError`` from ``trip`` seconds on.

    With ``divisor = 0`` the scalar master's float division raises ZeroDivisionError, while the
    stacked block divides arrays (inf): the two paths must still agree on the run's status.
    """

    inputs = STATES
    outputs = ("u",)

    def __init__(self, gains, divisor: float = 1.0, trip: float = math.inf):
        self.gains = [float(g) for g in gains]
        self.divisor = float(divisor)
        self.trip = float(trip)

    def _outputs(self, t, x, u):
        if np.any(t >= self.trip):  # on arrays: any run of the batch trips the whole batch
            raise RuntimeError(f"tripped at t = {t:.3g}")
        acc = 0.0
        for k, v in zip(self.gains, u):
            acc = acc - k * v
        return (acc / self.divisor,)


class Sleepy(Block):
    """Sleeps ``per_run`` seconds per step for every run it computes (a stacked one sleeps N times as long)."""

    outputs = ("u",)

    def __init__(self, per_run: float):
        self.per_run = float(per_run)

    def _outputs(self, t, x, u):
        time.sleep(float(np.sum(self.per_run)))
        return (0.0,)


class Hang(Block):
    """Never returns from its first step, like an FMU stuck in native code (no check can run)."""

    outputs = ("u",)

    def _outputs(self, t, x, u):
        time.sleep(3600)
        return (0.0,)


class Diagnosed(Block):
    """``u = -(k . x)``, plus a recorded-only diagnostic ``ratio = (k . x) / divisor`` the plant never sees.

    With ``divisor = 0`` the scalar master raises ZeroDivisionError in the diagnostic alone; on
    arrays it is inf in a signal no plant input carries.
    """

    inputs = STATES
    outputs = ("u", "ratio")
    recorded = ("ratio",)

    def __init__(self, gains, divisor: float = 1.0):
        self.gains = [float(g) for g in gains]
        self.divisor = float(divisor)

    def _outputs(self, t, x, u):
        acc = 0.0
        for k, v in zip(self.gains, u):
            acc = acc + k * v
        return (-acc, acc / self.divisor)


class HangAt(Block):
    """``u = 0`` until ``at`` (s), then never returns (stacked: the whole batch hangs once one run does)."""

    outputs = ("u",)

    def __init__(self, at: float = math.inf):
        self.at = float(at)

    def _outputs(self, t, x, u):
        if np.any(t >= self.at):
            time.sleep(3600)
        return (0.0,)


class Segfault(Block):
    """A block that crashes its process, as a broken FMU would."""

    outputs = ("u",)

    def _outputs(self, t, x, u):
        ctypes.string_at(0)
        return (0.0,)
