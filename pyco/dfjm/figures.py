"""Figures of the DFJM studies, named and labelled the same way everywhere.

theta (x1) is the **servo angle**, alpha (x2) the link deflection; time plots show the whole run
with the first instants magnified in an inset, so a reader sees both the transient and that the
run settled (or did not).
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

__all__ = ["SIGNAL_NAMES", "SIGNAL_UNITS", "merged_curves", "time_plot"]

SIGNAL_NAMES = {
    "theta": "servo angle θ", "alpha": "link deflection α", "theta_dot": "servo angular velocity θ'",
    "alpha_dot": "deflection rate α'", "u": "armature voltage u", "v_cmd": "command βu (y'''' units)",
    "phi": "boundary layer φ", "K": "switching gain K", "sigma": "sliding variable σ",
}
SIGNAL_UNITS = {"theta": "rad", "alpha": "rad", "theta_dot": "rad/s", "alpha_dot": "rad/s", "u": "V",
                "v_cmd": "rad/s⁴", "phi": "rad/s³", "K": "rad/s⁴", "sigma": "rad/s³"}


def merged_curves(results: Sequence, labels: Sequence[str], signals: Sequence[str]) -> list[tuple[list[str], int]]:
    """The results to draw, as ``(names, index)``: one entry per distinct result.

    A result equal to an earlier one in time and every one of ``signals`` (two points that are one
    design, say A = C) would be drawn under it, its legend entry showing a colour found nowhere on
    the plot: it is drawn once, named for both (``["A", "C"]``). ``index`` is the first result's
    position (its colour). A result that did not finish is named "(stopped at t s)".

    Parameters
    ----------
    results:
        Results with ``data`` (a DataFrame with ``time``), ``ok`` and ``stop_time``.
    labels:
        One legend name per result.
    signals:
        The columns that will be drawn (decided once for all of them, so that every row of a
        figure draws the same curves in the same colours as its legend).
    """
    def columns(res):
        return [res.data[c].to_numpy() for c in ("time", *signals) if c in res.data]

    groups: list[tuple[list[str], int]] = []
    for index, (res, lab) in enumerate(zip(results, labels)):
        if not res.ok:
            lab = f"{lab} (stopped at {res.stop_time:.3g} s)"
        mine = columns(res)
        same = next((g for g in groups if len(columns(results[g[1]])) == len(mine) and all(
            np.array_equal(a, b, equal_nan=True) for a, b in zip(columns(results[g[1]]), mine))), None)
        if same is not None:
            same[0].append(lab)
        else:
            groups.append(([lab], index))
    return groups


def time_plot(results: Sequence, signals: Sequence[str], labels: Sequence[str], title: str, path: str | Path,
              zoom: tuple[float, float] | None = (0.0, 2.0), log_abs: Sequence[str] = ()) -> list[str]:
    """One row per signal: the whole run, and beside it a zoom on ``zoom`` (None: no zoom); returns
    the legend's entries.

    A result that did not finish is drawn up to where it stopped and marked "(stopped at t s)" in
    the legend. Signals in ``log_abs`` are drawn as ``|signal|`` on a log axis (an effort that
    spans decades). Equal curves are drawn once under both names (:func:`merged_curves`).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # the zoom is a panel of its own beside the whole run, so it never hides a curve
    ncols = 2 if zoom else 1
    fig, axes = plt.subplots(len(signals), ncols, figsize=(12.5 if zoom else 10.5, 3.0 * len(signals)),
                             squeeze=False, gridspec_kw={"width_ratios": [3, 1.2]} if zoom else None)
    groups = merged_curves(results, labels, signals)
    for row, sig in enumerate(signals):
        ax = axes[row, 0]
        inset = axes[row, 1] if zoom else None
        peak = 0.0
        for names, index in groups:  # each result keeps its colour in every row
            res = results[index]
            if sig not in res.data:
                continue
            t, y = res.data["time"].to_numpy(), res.data[sig].to_numpy()
            if sig in log_abs:
                y = abs(y)
            peak = max(peak, float(abs(y).max())) if len(y) else peak
            line, = ax.plot(t, y, label=" = ".join(names), linewidth=1.1, color=f"C{index % 10}")
            if inset is not None:
                keep = (t >= zoom[0]) & (t <= zoom[1])
                inset.plot(t[keep], y[keep], linewidth=1.0, color=line.get_color())
        unit = SIGNAL_UNITS.get(sig)
        name = SIGNAL_NAMES.get(sig, sig)
        if sig in log_abs:
            name = f"|{name}|"
        ax.set_ylabel(f"{name} [{unit}]" if unit else name, fontsize=9)
        for a in (ax, inset):
            if a is None:
                continue
            if sig in log_abs and peak > 0:
                a.set_yscale("log")
                a.set_ylim(peak * 1e-6, peak * 3)  # six decades: below that is numerical dust
            a.grid(True, alpha=0.3)
        if inset is not None:
            inset.set_xlim(*zoom)
            inset.tick_params(labelsize=8)
            inset.set_title(f"zoom: {zoom[0]:g}-{zoom[1]:g} s", fontsize=8)
    if zoom:
        axes[-1, 1].set_xlabel("time [s]")
    # every row's curves in the legend (a result missing the first row's signal is drawn below it)
    legend: dict[str, object] = {}
    for ax in axes[:, 0]:
        for handle, entry in zip(*ax.get_legend_handles_labels()):
            legend.setdefault(entry, handle)
    entries = list(legend)
    axes[0, -1].legend(list(legend.values()), entries, loc="upper left", bbox_to_anchor=(1.03, 1.0), fontsize=8,
                       frameon=False)
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return entries
