"""Robustness: Monte Carlo over the plant's truth while the controller's model stays nominal.

    python studies/robustness.py [--budget smoke|default] [--samples N] [--seed 1]
                                 [--table2 results/table2/table2.csv] [--g 9.81] [--out results/robustness]

Each sample draws one plant (the same draws for every design, so designs are compared on the same
plants): m and h uniform over +/-20 % of Table 1 (Table 4's +/-5 % box and beyond), K_s, B_eq and
J_l uniform over +/-10 %, and the initial servo angle theta0 uniform in magnitude over 0.5-3 degrees
with a random sign. The controllers' model is Table 1 (nominal): they do not know the draw. Designs:
the paper's A, B, C (ARSMC-FBL) and D (FBL), named "(paper, re-simulated)" as in table2.md, our A-D
from a Table 2 study (if its table exists) and u = 0. For each design: the failure rate (runs that did not finish: diverged, or out of the bound),
the share not settled by 15 s, and the distributions (median, 5th and 95th percentile) of f1, f2
and the servo angle's settling time (absolute band 2 % of pi/180 rad, as everywhere). Writes
``robustness.csv`` (every run), ``robustness.md``, ``fig_robustness.png`` and ``manifest.json``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pyco.arguments import Parser  # noqa: E402
from pyco.optim.session import exit_quietly_on_interrupt, seed, writable_directory  # noqa: E402
from pyco.outputs import OutputPathError  # noqa: E402
from pyco.dfjm import DESIGN_VARIABLES  # noqa: E402
from pyco.dfjm.model import NOMINAL  # noqa: E402
from pyco.dfjm.scenario import Scenario  # noqa: E402
from pyco.runners import make_runner, run_many, runner_choice  # noqa: E402
from manifest import check_study_directory, write_manifest  # noqa: E402
from table2 import PAPER, POINT_CONTROLLER, our_designs, table1_g  # noqa: E402

SPREAD = {"m": 0.20, "h": 0.20, "K_s": 0.10, "B_eq": 0.10, "J_l": 0.10}
THETA0_DEG = (0.5, 3.0)


@dataclass(frozen=True)
class Budget:
    samples: int
    note: str


BUDGETS = {"smoke": Budget(6, "a quick check"), "default": Budget(200, "200 plants per design")}


def draw_plants(n: int, seed: int) -> pd.DataFrame:
    """n plants: the uniform draws above (one row per plant, FMU parameter names)."""
    rng = np.random.default_rng(seed)
    rows = {k: NOMINAL.value(k) * (1 + rng.uniform(-s, s, n)) for k, s in SPREAD.items()}
    mag = np.radians(rng.uniform(*THETA0_DEG, n))
    rows["theta0"] = mag * rng.choice([-1.0, 1.0], n)
    return pd.DataFrame(rows)


def designs(table2: Path | None, g: float | None = None) -> dict[str, tuple[str, dict]]:
    out = {}
    for n in "ABCD":
        c = POINT_CONTROLLER[n]
        keys = DESIGN_VARIABLES if c == "arsmc-fbl" else ("k1", "k2", "k3", "k4")
        out[f"{n} (paper, re-simulated)"] = (c, {k: PAPER[n][k] for k in keys})  # as table2.md names it
    if table2 is not None and table2.exists():
        out.update(our_designs(table2, g=g))  # tuned under the errata reading (the only one simulated here)
    out["u = 0"] = ("none", {})
    return out


def summarise(runs: pd.DataFrame, stop_time: float) -> pd.DataFrame:
    """Per design: failure and not-settled rates, median [p5, p95] of f1, f2, settling (finished runs)."""
    rows = []
    for design, g in runs.groupby("design", sort=False):
        ok = g[g["status"] == "ok"]
        row = {"design": design, "runs": len(g), "failure rate": 1 - len(ok) / len(g),
               "not settled rate": float(((g["status"] != "ok") | (g["settling_time_theta"] >= stop_time)).mean())}
        for c in ("f1", "f2", "settling_time_theta"):
            v = ok[c].to_numpy()
            row[f"{c} median"], row[f"{c} p5"], row[f"{c} p95"] = (
                (float(np.median(v)), float(np.percentile(v, 5)), float(np.percentile(v, 95))) if len(v) else
                (math.nan,) * 3)
        rows.append(row)
    return pd.DataFrame(rows)


def figure(runs: pd.DataFrame, summary: pd.DataFrame, path: Path, title: str) -> None:
    """Box plots of f1, f2 and the settling time over the finished runs, one row per design at the
    same height in every panel (a design with no box says why: f2 = 0, or no run finished), n
    (finished runs) beside each box, and the shares of plants that failed or did not settle, with
    their values written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(summary["design"])
    rows = np.arange(1, len(names) + 1)
    fig, axes = plt.subplots(1, 4, figsize=(17, 0.5 * len(names) + 2.8), sharey=True)
    for ax, (col, label, log) in zip(axes[:3], (("f1", "f1 [rad·s]", True), ("f2", "f2 (βu, rad/s⁴)", True),
                                                ("settling_time_theta", "servo angle settling time [s]", False))):
        data = [runs[(runs["design"] == n) & (runs["status"] == "ok")][col].dropna().to_numpy() for n in names]
        # a log axis cannot show 0 (u = 0 spends no effort): such a row keeps its place and says so
        shown = [d[d > 0] if log else d for d in data]
        keep = [i for i, d in enumerate(shown) if len(d)]
        if keep:
            ax.boxplot([shown[i] for i in keep], positions=rows[keep], orientation="horizontal", whis=(5, 95),
                       showfliers=True, flierprops={"ms": 2}, widths=0.6)
        for i, (d, sh) in enumerate(zip(data, shown)):  # n is in the row's name; here what has no box
            text = ("no run finished" if not len(d) else f"{col} = 0 on all {len(d)}" if not len(sh) else
                    f"{len(d) - len(sh)} at {col} = 0 not shown" if len(sh) < len(d) else "")
            if text:
                ax.annotate(text, (0.5, rows[i]), xycoords=("axes fraction", "data"), ha="center", va="center",
                            fontsize=7.5, color="0.35")
        ax.set_xlabel(label)
        if log:
            ax.set_xscale("log")
        ax.grid(True, axis="x", alpha=0.3)
    finished = [int(((runs["design"] == n) & (runs["status"] == "ok")).sum()) for n in names]
    axes[0].set_yticks(rows, [f"{n}\nn = {k} finished" for n, k in zip(names, finished)], fontsize=8)
    axes[0].set_ylim(len(names) + 0.6, 0.4)  # the first design on top, every panel alike (sharey)
    ax = axes[3]
    fail = summary["failure rate"].to_numpy(float)
    unsettled = summary["not settled rate"].to_numpy(float)
    ax.barh(rows, fail, color="tab:red", label="did not finish", height=0.6)
    ax.barh(rows, unsettled - fail, left=fail, color="tab:orange", label="finished, not settled by the end",
            height=0.6)
    for y, f, u in zip(rows, fail, unsettled):  # the values, so that a 0 is seen too
        ax.annotate(f"{u:.0%} not settled ({f:.0%} failed)", (u, y), xytext=(3, 0), textcoords="offset points",
                    ha="left", va="center", fontsize=7)
    ax.set_xlim(0, 1.6)
    ax.set_xticks([0, 0.25, 0.5, 0.75, 1.0])
    ax.set_xlabel("share of plants")
    ax.grid(True, axis="x", alpha=0.3)
    ax.legend(fontsize=7, loc="lower left", bbox_to_anchor=(0.0, 1.0), frameon=False)
    fig.suptitle(title + "\nboxes: the n finished runs of each design (its row's name says n); whiskers: 5th-95th "
                 "percentile", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def table2_source(table2: Path | None) -> str:
    """Where our A-D come from, for the figure's title: the Table 2 study's budget and seed (its
    manifest.json), or that they are left out."""
    import json

    if table2 is None or not table2.exists():
        return "our A-D left out (no Table 2 table)"
    try:
        st = json.loads(table2.with_name("manifest.json").read_text())["settings"]
        return (f"our A-D from a Table 2 study at budget {st['budget']} ({st['population']} x {st['generations']}, "
                f"seed {st['seeds'][0]})")
    except (OSError, ValueError, KeyError, IndexError, TypeError):
        return f"our A-D from {table2}"


def figure_note(budget: str, n: int, seed_: int, g: float | None, table2: Path | None) -> str:
    """What the figure shows was run with: budget, plants, seed, reading, g and our designs' source."""
    gravity = "g = -9.81 (Table 1)" if g is None else f"g = {g:+g} in plant and model"
    return (f"budget {budget}: {n} plants, seed {seed_}, errata reading, {gravity}, controller model nominal; "
            f"{table2_source(table2)}")


def main(argv=None) -> int:
    parser = Parser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--budget", choices=list(BUDGETS), default="default")
    parser.add_argument("--samples", type=int, help="override the budget's number of plants")
    parser.add_argument("--seed", type=seed, default=1)
    parser.add_argument("--table2", type=Path, default=ROOT / "results" / "table2" / "table2.csv",
                        help="a Table 2 study's table2.csv, for our points A-D (skipped if missing)")
    parser.add_argument("--g", type=float, help="gravity of plant and model (9.81: the inverted link)")
    parser.add_argument("--workers", type=int, help="local worker processes (default 2)")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "robustness")
    args = parser.parse_args(argv)
    n = BUDGETS[args.budget].samples if args.samples is None else args.samples  # 0 is not "the budget's"
    if n < 1:
        parser.error(f"--samples must be at least 1, got {n}")
    try:
        args.workers = runner_choice(args.workers, None, default=2)
    except ValueError as exc:
        parser.error(str(exc))
    if args.g is not None and not math.isfinite(args.g):
        parser.error(f"--g must be finite, got {args.g}")
    args.g = table1_g(args.g)
    try:
        ds = designs(args.table2, args.g)
        if not args.table2.exists():  # documented ("skipped if missing"), but a typo should not pass unseen
            print(f"no Table 2 table at {args.table2}: our points A-D are left out (the paper's are simulated)")
    except ValueError as exc:
        parser.error(str(exc))
    t0 = time.time()
    out = args.out
    try:
        writable_directory(out)
        check_study_directory(out, "robustness")
    except OutputPathError as exc:
        parser.error(str(exc))
    plants = draw_plants(n, args.seed)
    print(f"Robustness study: {n} plants x {len(ds)} designs, controller model nominal"
          + (f", g = {args.g}" if args.g is not None else ""))
    gravity = {} if args.g is None else {"g": args.g}
    specs = []
    for label, (c, values) in ds.items():
        for i, p in plants.iterrows():
            sc = Scenario(controller=c, parameters={**p.to_dict(), **gravity}, model=dict(gravity))
            specs.append(sc.spec(values, tag=(label, i)))
    runner = make_runner(args.workers, None)
    try:
        results = run_many(specs, runner, progress=True)
    finally:
        runner.close()
    rows = []
    for r in results:
        label, i = r.tag
        m = r.summary
        rows.append({"design": label, "plant": i, **plants.loc[i].to_dict(), "status": m.status, "f1": m.f1,
                     "f2": m.f2, "settling_time_theta": m.settling_time_theta, "stop_time": r.stop_time})
    runs = pd.DataFrame(rows)
    # a run that did not finish has no objectives (the optimiser's penalty is not a measurement)
    runs.loc[runs["status"] != "ok", ["f1", "f2", "settling_time_theta"]] = np.nan
    runs.to_csv(out / "robustness.csv", index=False, float_format="%.6g")
    stop = Scenario().stop_time
    summary = summarise(runs, stop)
    cols = list(summary.columns)

    def fmt(v):
        return v if isinstance(v, str) else "-" if v is None or (isinstance(v, float) and math.isnan(v)) else (
            f"{v:.4g}")

    lines = ["| design | runs | failed | not settled | f1 median [p5, p95] | f2 median [p5, p95] | "
             "settling θ median [p5, p95] (s) |", "|---|---:|---:|---:|---:|---:|---:|"]
    for _, r in summary.iterrows():
        cell = {c: f"{fmt(r[c + ' median'])} [{fmt(r[c + ' p5'])}, {fmt(r[c + ' p95'])}]"
                for c in ("f1", "f2", "settling_time_theta")}
        lines.append(f"| {r['design']} | {r['runs']} | {r['failure rate']:.0%} | {r['not settled rate']:.0%} | "
                     f"{cell['f1']} | {cell['f2']} | {cell['settling_time_theta']} |")
    spread = ", ".join(f"{k} +/-{s:.0%}" for k, s in SPREAD.items())
    text = (f"# Robustness: {n} plants drawn around Table 1, controller model nominal\n\n"
            f"Uniform draws: {spread}; |theta0| in {THETA0_DEG} degrees, random sign"
            + (f"; g = {args.g} in plant and model" if args.g is not None else "") + ". The same plants for "
            "every design. 'failed': did not finish (diverged); 'not settled': failed or still outside the band "
            "(2 % of pi/180 rad) at 15 s. Distributions over the finished runs.\n\n" + "\n".join(lines) + "\n")
    (out / "robustness.md").write_text(text)
    summary[cols].to_csv(out / "robustness_summary.csv", index=False, float_format="%.6g")
    figure(runs, summary, out / "fig_robustness.png",
           f"Robustness over {n} plants\n{figure_note(args.budget, n, args.seed, args.g, args.table2)}")
    write_manifest(out, "robustness", t0, {"budget": args.budget, "samples": n, "seed": args.seed,
                                           "spread": SPREAD, "theta0_deg": THETA0_DEG, "g": args.g,
                                           "designs": list(ds), "table2": str(args.table2) if
                                           args.table2.exists() else None})
    print(text)
    print(f"done in {time.time() - t0:.1f} s; results in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(exit_quietly_on_interrupt(main, "robustness"))
