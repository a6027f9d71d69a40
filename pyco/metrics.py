"""Performance measures any study can name, as pure functions of a run's recorded data.

This module holds what is not about one plant. A case's own objectives (the DFJM's f1/f2/f3) live
with the case (:mod:`pyco.dfjm.metrics`) and build on these.
"""

from __future__ import annotations

import numpy as np

__all__ = ["PENALTY", "trapezoid"]

PENALTY = 1e9  # objective value of a run that did not finish: an optimiser ranks it last


def trapezoid(y: np.ndarray, t: np.ndarray) -> float:
    """Integral of ``y`` over ``t`` by the trapezoid rule (0 for fewer than two points).

    Parameters
    ----------
    y:
        Samples of the integrand.
    t:
        Their times, increasing.
    """
    if len(t) < 2:
        return 0.0
    return float(np.sum((y[1:] + y[:-1]) * np.diff(t)) / 2)
