"""Convergence of the sampled loop: f1 and f2 of the points at 0.25-5 ms against continuous time.

    python studies/convergence.py [--budget smoke|default] [--table2 results/table2/table2.csv]
                                  [--out results/convergence]

For the paper's points A, B, C (ARSMC-FBL, errata reading) and, when a Table 2 study has run, our
points A-D, the closed loop is simulated through the FMU at communication steps of 0.25, 0.5, 1, 2
and 5 ms (zero-order hold on u, Euler on K and phi) and, as the reference, in continuous time
(:mod:`pyco.dfjm.continuous`: plant, law and adaptation in one LSODA ODE, rtol 1e-9). f2 is split
into its integral and its peak (Eq. 73 adds them). Writes ``convergence.csv`` / ``convergence.md``
and ``manifest.json``.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pyco.arguments import Parser  # noqa: E402
from pyco.optim.session import exit_quietly_on_interrupt, writable_directory  # noqa: E402
from pyco.outputs import OutputPathError  # noqa: E402
from pyco.dfjm import DESIGN_VARIABLES  # noqa: E402
from pyco.dfjm.continuous import continuous_run  # noqa: E402
from pyco.dfjm.scenario import Scenario, make_controller  # noqa: E402
from pyco.runners import run_many  # noqa: E402
from manifest import check_study_directory, write_manifest  # noqa: E402
from table2 import PAPER, our_designs  # noqa: E402

STEPS = {"smoke": (1e-3, 5e-3), "default": (2.5e-4, 5e-4, 1e-3, 2e-3, 5e-3)}


def points(table2: Path | None, budget: str) -> dict[str, tuple[str, dict]]:
    """label -> (controller, design) for the paper's A-C and our A-D (if a Table 2 table exists)."""
    names = ("B",) if budget == "smoke" else ("A", "B", "C")
    out = {f"{n} (paper)": ("arsmc-fbl", {k: PAPER[n][k] for k in DESIGN_VARIABLES}) for n in names}
    if budget != "smoke" and table2 is not None and table2.exists():
        out.update(our_designs(table2))  # the errata reading and Table 1's g: what is simulated here
    return out


def objectives(time_, theta, alpha, cmd, hold: bool) -> dict:
    """f1 (trapezoid) and f2 = integral + peak of |beta u| (left rectangles when u is held)."""
    c = np.abs(cmd)
    integral = float(np.sum(c[:-1] * np.diff(time_))) if hold else float(np.trapezoid(c, time_))
    f1 = float(np.trapezoid(np.abs(theta), time_) + np.trapezoid(np.abs(alpha), time_))
    return {"f1": f1, "f2": integral + float(c.max()), "f2 integral": integral, "f2 peak": float(c.max())}


def main(argv=None) -> int:
    parser = Parser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--budget", choices=list(STEPS), default="default")
    parser.add_argument("--table2", type=Path, default=ROOT / "results" / "table2" / "table2.csv")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "convergence")
    args = parser.parse_args(argv)
    try:
        pts = points(args.table2, args.budget)
    except ValueError as exc:
        parser.error(str(exc))
    t0 = time.time()
    out = args.out
    try:
        writable_directory(out)
        check_study_directory(out, "convergence")
    except OutputPathError as exc:
        parser.error(str(exc))
    steps = STEPS[args.budget]
    rows = []
    specs = []
    for label, (c, design) in pts.items():
        for h in steps:
            specs.append(replace(Scenario(controller=c), step=h, wall_clock_limit=None).spec(
                design, tag=(label, h), keep_data=True))
    sampled = {r.tag: r for r in run_many(specs, progress=True)}
    for label, (c, design) in pts.items():
        ref = continuous_run(make_controller(c, design)[0])
        d = ref.data
        base = objectives(d["time"].to_numpy(), d["theta"].to_numpy(), d["alpha"].to_numpy(), d["v_cmd"].to_numpy(),
                          hold=False)
        published = PAPER.get(label.removesuffix(" (paper)")) if label.endswith(" (paper)") else None
        if published is not None:  # the paper's Table 2 beside what its design gives here
            rows.append({"point": label, "step [ms]": "published (Table 2)", "f1": published["f1"],
                         "f2": published["f2"], **{f"{k} vs continuous": published[k] / base[k] - 1 for k in ("f1", "f2")},
                         "status": "-"})
        rows.append({"point": label, "step [ms]": "continuous", **base, "status": "ok" if ref.success else ref.message})
        for h in steps:
            r = sampled[(label, h)]
            if not r.ok:
                rows.append({"point": label, "step [ms]": h * 1e3, "status": r.status.value})
                continue
            dd = r.data
            o = objectives(dd["time"].to_numpy(), dd["theta"].to_numpy(), dd["alpha"].to_numpy(),
                           dd["v_cmd"].to_numpy(), hold=True)
            rows.append({"point": label, "step [ms]": h * 1e3, **o,
                         **{f"{k} vs continuous": o[k] / base[k] - 1 for k in ("f1", "f2")}, "status": "ok"})
        print(f"{label}: continuous f1 = {base['f1']:.6g}, f2 = {base['f2']:.6g}")
    df = pd.DataFrame(rows, columns=["point", "step [ms]", "f1", "f2", "f2 integral", "f2 peak", "status",
                                     "f1 vs continuous", "f2 vs continuous"])  # as before the published rows
    df.to_csv(out / "convergence.csv", index=False, float_format="%.6g")
    cols = ["point", "step [ms]", "f1", "f1 vs continuous", "f2", "f2 vs continuous", "f2 integral", "f2 peak",
            "status"]

    def fmt(v, col):
        if isinstance(v, str):
            return v
        if v is None or (isinstance(v, float) and np.isnan(v)):
            return "-"
        return f"{v:+.2%}" if col.endswith("continuous") else f"{v:.5g}"

    units = {"f1": "f1 [rad·s]", "f2": "f2 (Eq. 73)", "f2 integral": "f2 integral [rad/s³]",
             "f2 peak": "f2 peak [rad/s⁴]"}
    lines = ["| " + " | ".join(units.get(c, c) for c in cols) + " |",
             "|---|---|" + "---:|" * (len(cols) - 3) + "---|"]
    for _, r in df.iterrows():
        lines.append("| " + " | ".join(fmt(r.get(c), c) for c in cols) + " |")
    text = ("# Convergence: the sampled loop against continuous time\n\n"
            "Sampled: FMU co-simulation, zero-order hold on u, Euler on K and phi. Continuous: plant + law + "
            "adaptation in one LSODA ODE (rtol 1e-9). f1 = ∫|θ| dt + ∫|α| dt in rad·s; f2 = f2 integral + f2 peak "
            "(Eq. 73 adds them) on the command βu in rad/s⁴ (the units of y's fourth derivative), so its integral is in rad/s³. "
            "Rows 'published (Table 2)': the paper's own f1 and f2 for its design; every row's 'vs continuous' is "
            "its value / the continuous loop's of the same design - 1 (so a published row's is the paper's "
            "value against ours, the inverse of table2.md's 'vs paper').\n\n"
            + "\n".join(lines) + "\n")
    (out / "convergence.md").write_text(text)
    write_manifest(out, "convergence", t0, {"budget": args.budget, "steps": steps, "points": list(pts),
                                            # what was read: our points only beyond the smoke budget
                                            "table2": str(args.table2) if any("ours" in p for p in pts) else None})
    print(text)
    print(f"done in {time.time() - t0:.1f} s; results in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(exit_quietly_on_interrupt(main, "convergence"))
