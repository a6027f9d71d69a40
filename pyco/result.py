"""Typed results of a co-simulation run, and plotting helpers."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Sequence

import pandas as pd

__all__ = ["Status", "Result", "plot_results"]


class Status(str, Enum):
    """How a run ended."""

    OK = "ok"  # reached the stop time
    DIVERGED = "diverged"  # a signal became non-finite or left the configured bound
    FMU_ERROR = "fmu_error"  # an FMI call failed (or the worker running it died)
    TIMEOUT = "timeout"  # the wall-clock limit was reached
    TERMINATED = "terminated"  # the FMU ended the simulation itself (fmi2Discard + fmi2Terminated, terminateSimulation)
    ERROR = "error"  # a block (or the run's own code) raised an exception; the message names it

    def __str__(self) -> str:
        return self.value


@dataclass
class Result:
    """One run: how it ended, when, and the recorded signals.

    Attributes
    ----------
    status:
        :class:`Status` of the run.
    stop_time:
        Simulation time at which the run stopped (the stop time when ``status`` is ``ok``).
    data:
        Recorded signals, one row per recorded communication point, column ``time`` first. Row
        ``k`` holds the plant outputs at ``t_k`` and the block outputs computed from them, i.e.
        the inputs the plant received for ``[t_k, t_k + h]``.
    message:
        Why the run stopped early (empty when ``ok``), including the FMU's log on FMU errors.
    step:
        The communication step size.
    block_states:
        Final states of each stateful block, by block index.
    wall_time:
        Seconds spent in the run.
    tag:
        Whatever the caller attached to the run specification.
    """

    status: Status
    stop_time: float
    data: pd.DataFrame
    message: str = ""
    step: float = 0.0
    block_states: dict[int, list[float]] = field(default_factory=dict)
    wall_time: float = 0.0
    tag: object = None
    summary: object = None  # what a run specification's ``reduce`` made of it (see pyco.runners)

    @property
    def ok(self) -> bool:
        """Reached the stop time (a run the FMU ended itself is not ``ok``, but see :attr:`completed`)."""
        return self.status is Status.OK

    @property
    def completed(self) -> bool:
        """Ran as the FMU allows: reached the stop time, or the FMU ended the simulation itself."""
        return self.status in (Status.OK, Status.TERMINATED)

    def __repr__(self) -> str:
        extra = f", message={self.message!r}" if self.message else ""
        return f"Result(status={self.status.value}, stop_time={self.stop_time:g}, rows={len(self.data)}{extra})"


def plot_results(results: Sequence[Result] | Result, signals: Sequence[str], labels: Sequence[str] | None = None,
                 path: str | Path | None = None, title: str | None = None, units: dict[str, str] | None = None):
    """One subplot per signal, one line per result; saved as PNG when ``path`` is given.

    Returns the matplotlib figure.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if isinstance(results, Result):
        results = [results]
    labels = list(labels) if labels is not None else [str(r.tag or i) for i, r in enumerate(results)]
    outside = len(results) > 3  # many lines: keep the legend off the curves
    fig, axes = plt.subplots(len(signals), 1, figsize=(10.5 if outside else 8, 2.6 * len(signals)), sharex=True,
                             squeeze=False)
    for ax, sig in zip(axes[:, 0], signals):
        for res, lab in zip(results, labels):
            if sig in res.data:
                ax.plot(res.data["time"], res.data[sig], label=lab, linewidth=1.2)
        unit = (units or {}).get(sig)
        ax.set_ylabel(f"{sig} [{unit}]" if unit else sig)
        ax.grid(True, alpha=0.3)
    if outside:
        axes[0, 0].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    else:
        axes[0, 0].legend(loc="best", fontsize=8)
    axes[-1, 0].set_xlabel("time [s]")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    if path is not None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=120)
        plt.close(fig)
    return fig
