"""Figures of the DFJM studies, named and labelled the same way everywhere.

theta (x1) is the **servo angle**, alpha (x2) the link deflection; time plots show the whole run
with the first instants magnified in an inset, so a reader sees both the transient and that the
run settled (or did not).
"""

from __future__ import annotations

import math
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


LOG_DECADES = 6  # a log_abs panel shows this many decades below its peak: below that is numerical dust
SYMLOG_FACTOR = 3.0  # a run that stopped going this far beyond the finished runs' range: symlog axis
LINEAR_SHARE = 0.6  # of a symlog axis's height, the linear part (where the finished runs are)


def _y_axis(a, finished: list, every: list, log: bool, peak: float) -> str | None:
    """Scale and limits of one panel from the (min, max) of the finished runs and of every run drawn;
    returns a note for the panel when the axis is not plainly linear.

    A run that diverged grows by decades and would squash every other curve to a line: when the
    runs that stopped go more than ``SYMLOG_FACTOR`` beyond the finished runs' range, the axis is
    linear over that range and logarithmic beyond it (symlog), so both are seen whole. A log panel
    (``log``) spans ``LOG_DECADES`` below the finished runs' peak up to every run's."""
    if not every:
        return None
    lo_a, hi_a = min(s[0] for s in every), max(s[1] for s in every)
    if log:
        top = max(hi_a, peak)
        if peak > 0:
            a.set_yscale("log")
            a.set_ylim(peak * 10.0 ** -LOG_DECADES, top * 3)
        return None
    lo_f, hi_f = (min(s[0] for s in finished), max(s[1] for s in finished)) if finished else (lo_a, hi_a)
    lin = max(abs(lo_f), abs(hi_f)) * 1.1
    if lin > 0 and max(abs(lo_a), abs(hi_a)) > SYMLOG_FACTOR * lin:
        decades = sum(math.log10(max(abs(v), lin) / lin) for v in (lo_a, hi_a))
        a.set_yscale("symlog", linthresh=lin, linscale=LINEAR_SHARE / (1 - LINEAR_SHARE) * decades / 2)
        a.set_ylim(lo_a * 1.5 if lo_a < -lin else -lin, hi_a * 1.5 if hi_a > lin else lin)
        for v in (-lin, lin):
            a.axhline(v, color="0.6", lw=0.6, ls=(0, (1, 3)))
        # linear ticks inside the linear part, decades outside it (symlog's own ticks mix the two)
        from matplotlib.ticker import FixedLocator, FuncFormatter, MaxNLocator, NullLocator

        bottom, top = a.get_ylim()
        ticks = [v for v in MaxNLocator(4, symmetric=True).tick_values(-lin, lin) if -lin <= v <= lin]
        k0 = math.ceil(math.log10(lin * 2))
        ticks += [sign * 10.0 ** k for k in range(k0, k0 + 20) for sign in (-1, 1) if bottom <= sign * 10.0 ** k <= top]
        a.yaxis.set_major_locator(FixedLocator(sorted(ticks)))
        a.yaxis.set_minor_locator(NullLocator())
        a.yaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
        return f"linear within ±{lin:.2g}, logarithmic beyond (a run that stopped grows there)"
    pad = 0.06 * (hi_a - lo_a) if hi_a > lo_a else max(abs(hi_a), 1e-12) * 0.1
    a.set_ylim(lo_a - pad, hi_a + pad)
    return None


def time_plot(results: Sequence, signals: Sequence[str], labels: Sequence[str], title: str, path: str | Path,
              zoom: tuple[float, float] | None = (0.0, 2.0), log_abs: Sequence[str] = (),
              colours: Sequence | None = None, dashed: Sequence[bool] | None = None,
              legend_title: str | None = None) -> list[str]:
    """One row per signal: the whole run, and beside it a zoom on ``zoom`` (None: no zoom); returns
    the legend's entries.

    A result that did not finish is drawn up to where it stopped and marked "(stopped at t s)" in
    the legend; where it grows far beyond the finished runs the axis turns logarithmic beyond their
    range (:func:`_y_axis`, noted in the panel). Signals in ``log_abs`` are drawn as ``|signal|`` on
    a log axis (an effort that spans decades), clipped ``LOG_DECADES`` below the finished runs' peak
    (the axis label says so). Equal curves are drawn once under both names (:func:`merged_curves`).
    ``colours`` and ``dashed`` give each result its colour and line style (default: ``C<i>``,
    solid), so that two results of one design (ours and the paper's, say) can share a colour and
    differ in style; ``legend_title`` heads the legend (e.g. what the styles mean).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # the zoom is a panel of its own beside the whole run, so it never hides a curve
    ncols = 2 if zoom else 1
    groups = merged_curves(results, labels, signals)
    # tall enough for the legend beside the first row (one line an entry, two for its title)
    height = max(3.0 * len(signals), 1.3 + 0.2 * (len(groups) + (2 if legend_title else 0)))
    fig, axes = plt.subplots(len(signals), ncols, figsize=(12.5 if zoom else 10.5, height),
                             squeeze=False, gridspec_kw={"width_ratios": [3, 1.2]} if zoom else None)
    for row, sig in enumerate(signals):
        ax = axes[row, 0]
        inset = axes[row, 1] if zoom else None
        peak = 0.0  # of the finished runs (of every run if none finished)
        # (min, max) of each curve, whole run and zoom: of the finished runs, and of every run
        spans = {"whole": ([], []), "zoom": ([], [])}
        anyone_finished = any(results[i].ok and sig in results[i].data for _, i in groups)
        for names, index in groups:  # each result keeps its colour in every row
            res = results[index]
            if sig not in res.data:
                continue
            t, y = res.data["time"].to_numpy(), res.data[sig].to_numpy()
            if sig in log_abs:
                y = abs(y)
            if not len(y):
                continue
            counted = res.ok or not anyone_finished
            keep = (t >= zoom[0]) & (t <= zoom[1]) if zoom else np.zeros(len(t), dtype=bool)
            for part, v in (("whole", y), ("zoom", y[keep])):
                if len(v) and np.isfinite(v).any():
                    span = (float(np.nanmin(v)), float(np.nanmax(v)))
                    spans[part][1].append(span)
                    if counted:
                        spans[part][0].append(span)
            if counted:
                peak = max(peak, float(np.nanmax(np.abs(y))))
            colour = colours[index] if colours is not None else f"C{index % 10}"
            style = "--" if dashed is not None and dashed[index] else "-"
            line, = ax.plot(t, y, style, label=" = ".join(names), linewidth=1.1, color=colour)
            if inset is not None:
                inset.plot(t[keep], y[keep], style, linewidth=1.0, color=line.get_color())
        unit = SIGNAL_UNITS.get(sig)
        name = SIGNAL_NAMES.get(sig, sig)
        if sig in log_abs:
            name = f"|{name}|"
        label = f"{name} [{unit}]" if unit else name
        if sig in log_abs:
            label += f"\nlog axis, clipped {LOG_DECADES} decades below the peak"
        ax.set_ylabel(label, fontsize=9)
        for a, part in ((ax, "whole"), (inset, "zoom")):
            if a is None:
                continue
            note = _y_axis(a, *spans[part], log=sig in log_abs, peak=peak)
            if note:
                a.text(0.99, 0.02, note, transform=a.transAxes, fontsize=7, ha="right", va="bottom", color="0.3",
                       bbox=dict(facecolor="white", edgecolor="none", alpha=0.8, pad=1.5))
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
                       frameon=False, title=legend_title, title_fontsize=8, alignment="left")
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return entries
