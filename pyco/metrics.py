"""Performance measures any study can name, as pure functions of a run's recorded data.

Every measure is computed on the communication grid ``t_0 < t_1 < ... < t_n`` the master records
(one row per step; record with ``decimation=1`` for exact values). With the tracking error
``e_k = r_k - y_k`` (reference minus measured output) and the control signal ``u_k`` (what the
controller wrote to the plant's input over ``[t_k, t_k + h]``):

========================  ===================================================================
``iae``                   ``int |e| dt``
``ise``                   ``int e^2 dt``
``itae``                  ``int t |e| dt`` (``t`` from the start of the run)
``effort``                ``int |u| dt``
``peak_u``                ``max_k |u_k|``
``overshoot``             how far ``y`` goes beyond the final reference, on the far side of the
                          step, as a fraction of the step size: ``max(0, max_k s (y_k - r_f)) /
                          |step|`` over ``t_k >= t_step``, with ``s`` the sign of the step;
                          ``>= 0``
``settling_time``         time from the step after which ``|e|`` stays within 2 % of ``|step|``
                          until the end of the run; ``inf`` if it never does (it is outside at
                          the last point)
========================  ===================================================================

For a constant reference (a regulation), the "step" of overshoot and settling time is the
deviation the output starts with, ``e_0``.

Integrals use the trapezoid rule on the grid (:func:`trapezoid`). A run that did not finish has no
measures: :func:`tracking_metrics` gives it :data:`PENALTY` on every measure and counts it as
failed (``penalised``), so an optimiser ranks it behind every finished run.

This module holds what is not about one plant. A case's own objectives (the DFJM's f1/f2/f3) live
with the case (:mod:`pyco.dfjm.metrics`) and build on these.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["PENALTY", "SETTLING_BAND", "MEASURES", "trapezoid", "iae", "ise", "itae", "effort", "peak_u", "overshoot",
           "settling_time", "TrackingMetrics", "tracking_metrics"]

PENALTY = 1e9  # objective value of a run that did not finish: an optimiser ranks it last
SETTLING_BAND = 0.02  # settling band, as a fraction of the step size


def trapezoid(y: np.ndarray, t: np.ndarray, dt: np.ndarray | None = None) -> float:
    """Integral of ``y`` over ``t`` by the trapezoid rule (0 for fewer than two points).

    Parameters
    ----------
    y:
        Samples of the integrand.
    t:
        Their times, increasing.
    dt:
        ``np.diff(t)``, when the caller integrates several signals over the same times and has
        it already (the same result, one difference fewer per integral).
    """
    if len(t) < 2:
        return 0.0
    return float(np.sum((y[1:] + y[:-1]) * (np.diff(t) if dt is None else dt)) / 2)


def iae(t: np.ndarray, e: np.ndarray) -> float:
    """Integral of absolute error ``int |e| dt``.

    Parameters
    ----------
    t:
        Grid times.
    e:
        Tracking error ``r - y`` at those times.
    """
    return trapezoid(np.abs(np.asarray(e, float)), np.asarray(t, float))


def ise(t: np.ndarray, e: np.ndarray) -> float:
    """Integral of squared error ``int e^2 dt``.

    Parameters
    ----------
    t:
        Grid times.
    e:
        Tracking error ``r - y`` at those times.
    """
    e = np.asarray(e, float)
    return trapezoid(e * e, np.asarray(t, float))


def itae(t: np.ndarray, e: np.ndarray) -> float:
    """Integral of time-weighted absolute error ``int t |e| dt`` (``t`` as recorded).

    Parameters
    ----------
    t:
        Grid times.
    e:
        Tracking error ``r - y`` at those times.
    """
    t = np.asarray(t, float)
    return trapezoid(t * np.abs(np.asarray(e, float)), t)


def effort(t: np.ndarray, u: np.ndarray) -> float:
    """Control effort ``int |u| dt``.

    Parameters
    ----------
    t:
        Grid times.
    u:
        Control signal at those times.
    """
    return trapezoid(np.abs(np.asarray(u, float)), np.asarray(t, float))


def peak_u(u: np.ndarray) -> float:
    """Peak control ``max |u|`` (0 for an empty signal).

    Parameters
    ----------
    u:
        Control signal on the grid.
    """
    u = np.asarray(u, float)
    return float(np.max(np.abs(u))) if len(u) else 0.0


def overshoot(t: np.ndarray, y: np.ndarray, final: float, step: float, at: float = 0.0) -> float:
    """Overshoot beyond the final reference on the far side of the step, as a fraction of ``|step|``.

    Parameters
    ----------
    t:
        Grid times.
    y:
        Measured output at those times.
    final:
        The reference after the step.
    step:
        The step size (final minus initial reference); must not be 0.
    at:
        Time of the step: only points with ``t >= at`` count.
    """
    if step == 0:
        raise ValueError("overshoot needs a step of non-zero size")
    t, y = np.asarray(t, float), np.asarray(y, float)
    after = y[t >= at - 1e-12]
    if len(after) == 0:
        return 0.0
    return float(max(0.0, np.max(math.copysign(1.0, step) * (after - final))) / abs(step))


def settling_time(t: np.ndarray, e: np.ndarray, step: float, at: float = 0.0, band: float = SETTLING_BAND) -> float:
    """Time from the step after which ``|e|`` stays within ``band * |step|`` to the end of the run.

    It is ``t_{i+1} - at`` for the last grid point ``i`` (at or after the step) outside the band,
    0 if none is, and ``inf`` if the last point is outside (the output never settled).

    Parameters
    ----------
    t:
        Grid times.
    e:
        Tracking error ``r - y`` at those times.
    step:
        The step size; must not be 0.
    at:
        Time of the step.
    band:
        Half-width of the band as a fraction of ``|step|`` (default 2 %).
    """
    if step == 0:
        raise ValueError("settling time needs a step of non-zero size")
    t, e = np.asarray(t, float), np.asarray(e, float)
    sel = t >= at - 1e-12
    t, e = t[sel], e[sel]
    outside = np.nonzero(np.abs(e) > band * abs(step))[0]
    if len(outside) == 0:
        return 0.0
    i = int(outside[-1])
    if i == len(t) - 1:
        return math.inf
    return float(t[i + 1] - at)


MEASURES = ("iae", "ise", "itae", "effort", "peak_u", "overshoot", "settling_time")


@dataclass(frozen=True)
class TrackingMetrics:
    """Every measure of one run, its status and where it stopped.

    ``penalised`` runs (not ``ok``) carry :data:`PENALTY` on every measure.
    """

    iae: float
    ise: float
    itae: float
    effort: float
    peak_u: float
    overshoot: float
    settling_time: float
    status: str
    stop_time: float
    message: str = ""

    @property
    def penalised(self) -> bool:
        return self.status != "ok"

    def as_dict(self) -> dict:
        return asdict(self)


def tracking_metrics(t: np.ndarray, r: np.ndarray, y: np.ndarray, u: np.ndarray, status: str = "ok",
                     stop_time: float = math.nan, final: float | None = None, step: float | None = None,
                     at: float = 0.0, message: str = "") -> TrackingMetrics:
    """All measures of a run from its recorded reference, output and control (``e = r - y``).

    Parameters
    ----------
    t, r, y, u:
        Grid times, reference, measured output and control signal.
    status:
        How the run ended (``"ok"`` or a failure; a failure gets :data:`PENALTY` everywhere).
    stop_time:
        Where it stopped.
    final, step, at:
        The reference after the step, the step size and its time. Without a step (``step`` None
        or 0: a constant reference, a regulation) the step is the initial deviation ``e_0`` (the
        output starts off the reference and is brought to it); when that is 0 too, overshoot and
        settling time are NaN (undefined).
    message:
        Why a failed run stopped.
    """
    if status != "ok" or len(t) == 0:
        p = PENALTY
        return TrackingMetrics(p, p, p, p, p, p, p, status if status != "ok" else "no_data", stop_time, message)
    t, r, y, u = (np.asarray(a, float) for a in (t, r, y, u))
    e = r - y
    final = final if final is not None else float(r[-1])
    if not step:
        step = float(e[0])  # a regulation: the deviation the output starts with
    if step:
        ov, st = overshoot(t, y, final, step, at), settling_time(t, e, step, at)
    else:
        ov = st = math.nan
    return TrackingMetrics(iae(t, e), ise(t, e), itae(t, e), effort(t, u), peak_u(u), ov, st, status, stop_time, message)
