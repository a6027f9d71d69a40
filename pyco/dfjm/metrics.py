"""Performance measures of a run, as pure functions of its recorded data (Eqs. 72-74 and more).

Conventions (stated in the README):

* integrals of states use the trapezoidal rule over the recorded points; integrals of the control
  use the left rectangle rule, which is exact for a zero-order-hold input (u_k held over
  ``[t_k, t_k + h]``); record every communication step for exact values;
* ``f2`` is computed on ``v_cmd = beta * u`` (the command in y'''' units, whose magnitude fits the
  paper's Table 2) and ``f2_volts`` on the armature voltage ``u``;
* settling time: the last time a signal is outside the band ``|s| <= band`` (default 2 % of the
  initial servo offset, 2 % of pi/180 rad), 0 if it never leaves it;
* overshoot of the link position: how far theta goes past 0 to the side opposite its initial offset;
  overshoot of the deflection: its peak ``max |alpha|`` (it starts at 0).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd

from ..metrics import PENALTY, trapezoid
from ..result import Result, Status

__all__ = ["Metrics", "DEFAULT_BAND", "METRIC_SIGNALS", "iae", "effort", "settling_time", "overshoot", "metrics", "PENALTY"]

DEFAULT_BAND = 0.02 * math.pi / 180
METRIC_SIGNALS = ("theta", "alpha", "v_cmd", "u")  # what metrics() reads: the plant's two, then the command's two


def _column(data, name: str) -> np.ndarray:
    # a DataFrame's column, or an array of a mapping that metrics() filled once (pandas' column
    # lookup costs more than the arithmetic on a 15 001-point run, and metrics() needs 13 of them)
    return np.asarray(data[name])


def _arrays(data: pd.DataFrame, names) -> dict[str, np.ndarray]:
    # each column once, as an array: the same arithmetic as on the DataFrame, a third of the time.
    # A frame of float64 columns only is one array (a batch's record: a view, no copy) and its
    # columns are views of it: the same values as column by column, at a fraction of pandas' cost
    # per column. Any other frame (an int or float32 column, text) is read column by column, so
    # that each column keeps its own dtype's arithmetic.
    present = [c for c in names if c in data]
    if data.columns.is_unique and all(d == np.float64 for d in data.dtypes):
        whole = data.to_numpy()
        return {c: whole[:, data.columns.get_loc(c)] for c in present}
    return {c: data[c].to_numpy() for c in present}


def _effort(s: np.ndarray, dt: np.ndarray) -> float:
    u = np.abs(s)
    if len(u) == 0:
        return 0.0
    return float(np.sum(u[:-1] * dt) + u.max())


def _steps(t: np.ndarray) -> np.ndarray:
    return np.diff(t) if len(t) > 1 else np.array([])


def iae(data: pd.DataFrame, signal: str) -> float:
    """Integral of ``|signal|`` dt (trapezoidal)."""
    return trapezoid(np.abs(_column(data, signal)), _column(data, "time"))


def effort(data: pd.DataFrame, signal: str) -> float:
    """Eq. 73 on one signal: integral of ``|signal|`` (held over each step) plus its peak."""
    return _effort(_column(data, signal), _steps(_column(data, "time")))


def settling_time(data: pd.DataFrame, signal: str, band: float = DEFAULT_BAND) -> float:
    """Last time ``|signal|`` exceeds ``band`` (0 if never; the stop time if it ends outside)."""
    s = np.abs(_column(data, signal))
    t = _column(data, "time")
    outside = np.nonzero(s > band)[0]
    if len(outside) == 0:
        return 0.0
    i = outside[-1]
    return float(t[min(i + 1, len(t) - 1)])


def overshoot(data: pd.DataFrame, signal: str) -> float:
    """Past-zero excursion opposite the initial offset; the peak ``|s|`` when it starts at 0."""
    s = _column(data, signal)
    if len(s) == 0:
        return 0.0
    if s[0] == 0:
        return float(np.max(np.abs(s)))
    return float(max(0.0, np.max(-np.sign(s[0]) * s)))


@dataclass(frozen=True)
class Metrics:
    """The objectives and time-domain measures of one run (``penalised`` when it did not finish)."""

    f1: float
    f2: float
    f2_volts: float
    f3: float
    settling_time_theta: float
    settling_time_alpha: float
    overshoot_theta: float
    overshoot_alpha: float
    status: str
    stop_time: float

    @property
    def penalised(self) -> bool:
        return self.status != Status.OK.value

    def as_dict(self) -> dict:
        return asdict(self)


def metrics(result: Result, band: float = DEFAULT_BAND, command: str = "v_cmd", voltage: str = "u") -> Metrics:
    """Eqs. 72-74 and the settling/overshoot measures of a DFJM run.

    A run that did not reach its stop time gets :data:`PENALTY` on f1, f2 and f3 (so an optimiser
    ranks it last) and NaN on the time-domain measures.  A run without a controller (no ``u``
    recorded) has zero effort.
    """
    data = result.data
    if not result.ok or len(data) == 0:
        nan = float("nan")
        return Metrics(PENALTY, PENALTY, PENALTY, PENALTY, nan, nan, nan, nan, result.status.value, result.stop_time)
    data = _arrays(data, ("time", "theta", "alpha", command, voltage))
    t = data["time"]
    dt = _steps(t)  # once for the four integrals
    f1 = trapezoid(np.abs(data["theta"]), t, dt) + trapezoid(np.abs(data["alpha"]), t, dt)
    f2 = _effort(data[command], dt) if command in data else 0.0
    f2v = _effort(data[voltage], dt) if voltage in data else 0.0
    return Metrics(
        f1=f1, f2=f2, f2_volts=f2v, f3=f1 + f2,
        settling_time_theta=settling_time(data, "theta", band),
        settling_time_alpha=settling_time(data, "alpha", band),
        overshoot_theta=overshoot(data, "theta"),
        overshoot_alpha=overshoot(data, "alpha"),
        status=result.status.value, stop_time=result.stop_time,
    )
