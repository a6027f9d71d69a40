"""Table 3 and Figs. 13-17: online coefficient estimation under drifting m and h.

    python studies/table3.py [--budget smoke|default] [--estimators results/table4/estimators.pkl]
                             [--out results/table3]

The plant's m and h change in steps during a 15 s run (SCHEDULE, within +/-5 %), without and with
the Eq. 75 push at 8 s. The steps fall *while the link moves* (during the initial transient and
during the push): the plant feels m and h only through the gravity torque m g h sin(theta + alpha)
(times 1/J_l), which is zero at rest, so a change while the link rests tests nothing.

Two model conditions (``docs/dfjm.md``):

* ``measured``: the paper's assumption, the controller's model is told the plant's current m and h;
* ``nominal``: the controller's model keeps Table 1's m and h while the plant's change (the
  estimators still read the measured m, h to schedule the coefficients).

Rows:

* ANFIS-PSO, ANNF, W.F.: an :class:`~pyco.blocks.EstimatorBlock` reads the current (m, h) and feeds
  the online ARSMC-FBL its coefficients every step (K and phi carry on across changes; K0 and phi0
  are the estimate at the initial (m, h));
* ARSMC-FBL with the constant coefficients of the paper's point B;
* ARSMC-FBL with the constant coefficients of the GA-PSO sample nearest the nominal (m, h): tuned
  for f3 like the estimators' samples, so it separates the gain of *adapting* from the gain of
  being tuned for f3 (which the comparison with point B mixes);
* u = 0.

Columns as the paper's (settling time and overshoot of link position and deflection, f3), the
paper's values beside. Figs. 13-15: position, deflection, control effort; 16-17: phi(t), K(t)
(with the disturbance). Needs the estimators of ``studies/table4.py``.
"""

from __future__ import annotations

import argparse
import pickle
import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pyco.arguments import Parser  # noqa: E402
from pyco.blocks import EstimatorBlock, Schedule, SineBurst  # noqa: E402
from pyco.optim.session import exit_quietly_on_interrupt, writable_directory  # noqa: E402
from pyco.outputs import OutputPathError  # noqa: E402
from pyco.dfjm import DESIGN_VARIABLES, ARSMCController  # noqa: E402
from pyco.dfjm.metrics import metrics  # noqa: E402
from pyco.dfjm.figures import time_plot  # noqa: E402
from pyco.runners import ProcessRunner, RunSpec, run_many  # noqa: E402
from pyco.dfjm.scenario import Scenario  # noqa: E402
from table2 import PAPER  # noqa: E402
from manifest import check_study_directory, write_manifest  # noqa: E402
from pyco.optim.staging import check_stage, publish, stage_directory  # noqa: E402

# m and h in steps within the paper's +/-5 %, while the link moves: in the first transient (0.2-0.5 s)
# and during the 8.0-8.2 s push, and once more at rest (11-12 s)
SCHEDULE = {"m": [(0.0, 0.403), (0.2, 0.42315), (8.05, 0.38285), (11.0, 0.41)],
            "h": [(0.0, 0.06), (0.4, 0.063), (8.1, 0.057), (12.0, 0.0615)]}
MODELS = ("measured", "nominal")
MODEL_NOTES = {"measured": "told the plant's current m and h, as the paper assumes",
               "nominal": "Table 1's m and h while the plant's change; the estimators read the measured m, h"}
PAPER_TABLE3 = {  # settling theta, settling alpha, overshoot theta, overshoot alpha, f3; without | with push
    "ANFIS-PSO": [(1.237, 1.143, 0.00018, 0.0023, 949.4), (9.406, 9.651, 0.00156, 0.000124, 1045.5)],
    "ANNF": [(1.244, 1.085, 0.00017, 0.0022, 946.7), (9.499, 9.696, 0.00298, 0.000259, 1246.9)],
    "W.F.": [(1.270, 1.153, 0.00014, 0.0020, 975.0), (9.573, 9.733, 0.00413, 0.000374, 1598.9)],
    "ARSMC-FBL (point B)": [(1.420, 1.308, 0.00010, 0.0016, 1050.9), (9.843, 9.938, 0.00512, 0.000471, 1890.4)],
}
COLUMNS = ["settling_time_theta", "settling_time_alpha", "overshoot_theta", "overshoot_alpha", "f3"]
POINT_B = {k: v for k, v in PAPER["B"].items() if k in DESIGN_VARIABLES}


def cases(estimators: dict, names: list[str], nominal_sample: dict | None, model: str = "measured") -> dict[str, list]:
    """Blocks of each row (the schedule and disturbance are added per condition); ``model``:
    ``measured`` (the controller is told the plant's m, h) or ``nominal`` (Table 1's)."""
    measured = ("m", "h") if model == "measured" else ()
    out = {}
    for label, est in estimators.items():
        start = dict(zip(names, est.predict(np.array([[SCHEDULE["m"][0][1], SCHEDULE["h"][0][1]]]))[0]))
        start["phi0"] = max(start["phi0"], 1e-3)  # an estimate must not close the boundary layer
        out[label] = [EstimatorBlock(est, names),
                      ARSMCController.from_vector([start[v] for v in DESIGN_VARIABLES], online=True,
                                                  expose_states=True, measured=measured)]
    out["ARSMC-FBL (point B)"] = [ARSMCController.from_vector([POINT_B[v] for v in DESIGN_VARIABLES],
                                                              expose_states=True, measured=measured)]
    if nominal_sample is not None:
        out["ARSMC-FBL (constant, sample at nominal m, h)"] = [ARSMCController.from_vector(
            [nominal_sample[v] for v in DESIGN_VARIABLES], expose_states=True, measured=measured)]
    out["u = 0"] = []
    return out


def main(argv=None) -> int:
    parser = Parser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--budget", choices=["smoke", "default"], default="default")
    parser.add_argument("--estimators", type=Path, default=ROOT / "results" / "table4" / "estimators.pkl")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "table3")
    parser.add_argument("--models", default="measured,nominal",
                        help="controller model conditions: measured (the paper's), nominal, or both")
    args = parser.parse_args(argv)
    import time

    t0 = time.time()
    models = [m for m in args.models.split(",") if m]
    if not models or any(m not in MODELS for m in models) or len(set(models)) != len(models):
        parser.error(f"--models takes a comma-separated subset of {', '.join(MODELS)}, each once")
    if not args.estimators.exists():
        print(f"error: {args.estimators} not found: run `make study-table4` (or studies/table4.py) first",
              file=sys.stderr)
        return 2
    try:
        with open(args.estimators, "rb") as f:
            saved = pickle.load(f)
        if not (isinstance(saved, dict) and {"estimators", "names"} <= saved.keys()):
            raise ValueError("no estimators in it")
    except Exception as exc:  # noqa: BLE001 -- pickle raises anything from EOFError to UnpicklingError
        print(f"error: {args.estimators} is not a Table 4 study's estimators.pkl ({type(exc).__name__}: "
              f"{str(exc).splitlines()[0] if str(exc) else ''}): run `make study-table4` (or studies/table4.py)",
              file=sys.stderr)
        return 2
    made = _estimator_budget(args.estimators)
    missing = [n for n in ("summary.json", "samples.csv") if not args.estimators.with_name(n).exists()]
    if missing:
        # without them the budget cannot be checked and the constant design's row at the nominal
        # sample would be left out without a word
        print(f"error: {args.estimators}: its Table 4 study's {' and '.join(missing)} "
              f"{'is' if len(missing) == 1 else 'are'} not beside it: point --estimators into the whole "
              "Table 4 directory", file=sys.stderr)
        return 2
    if made is not None and made != args.budget:
        print(f"error: {args.estimators} was built at budget {made!r}, not {args.budget!r}: run "
              f"`make study-table4 BUDGET={args.budget}` (make study-table3 does it for you)", file=sys.stderr)
        return 2
    out = args.out
    try:
        writable_directory(out)
        check_stage(out)
        check_study_directory(out, "table3")
    except OutputPathError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    samples_csv = args.estimators.with_name("samples.csv")
    nominal = None
    if samples_csv.exists():
        s = pd.read_csv(samples_csv)
        d = ((s["m"] - 0.403) / 0.403) ** 2 + ((s["h"] - 0.06) / 0.06) ** 2
        nominal = s.loc[d.idxmin()].to_dict()
    scenario = Scenario(controller="none")
    by_replicate = saved.get("by_replicate", [])
    # every result goes to out/.pyco-incomplete and into out at once at the end (pyco.optim.staging):
    # a re-run with other --models must not leave the earlier run's model_* folder looking current
    stage = stage_directory(out)
    for model in models:
        rows = cases(saved["estimators"], saved["names"], nominal, model)
        # the estimator rows again with each GA-PSO replicate's estimators: their spread is the noise
        # a difference between methods has to beat
        replicate_rows = [{k: v for k, v in cases(est, saved["names"], None, model).items() if k in est}
                          for est in by_replicate]
        specs = []
        for disturbed in (False, True):
            extra = lambda: [Schedule(SCHEDULE)] + ([SineBurst("d")] if disturbed else [])  # noqa: E731
            for label, blocks in rows.items():
                specs.append(RunSpec(scenario.plant, [*blocks, *extra()], scenario.settings(), tag=(label, disturbed)))
            for r, rr in enumerate(replicate_rows):
                for label, blocks in rr.items():
                    specs.append(RunSpec(scenario.plant, [*blocks, *extra()], scenario.settings(),
                                         tag=(label, disturbed, r)))
        with ProcessRunner(workers=2) as runner:  # worker processes: a crashing or hanging run fails alone
            results = {r.tag: r for r in run_many(specs, runner, progress=True)}
        where = stage if model == models[0] else stage / f"model_{model}"
        where.mkdir(parents=True, exist_ok=True)
        write_condition(where, rows, results, model, len(replicate_rows))
    write_manifest(stage, "table3", t0, {"budget": args.budget, "estimators": str(args.estimators),
                                         "estimators_budget": made, "estimator_names": list(saved["estimators"]),
                                         "models": models, "schedule": SCHEDULE,
                                         "nominal_sample": nominal and {k: nominal[k] for k in ("m", "h")}},
                   staged_for=out)
    publish(stage, out, own=RESULT_FILES)
    print(f"results in {out}")
    return 0


# every result file a Table 3 study writes (the first model's in OUT, the others' in model_<name>/)
_CONDITION_FILES = ("table3.csv", "table3.md", *(f"{n}.png" for n in ("fig13_theta", "fig14_alpha", "fig15_control",
                                                                     "fig16_phi", "fig17_K")))
RESULT_FILES = ("manifest.json", *_CONDITION_FILES, *(f"model_{m}/{f}" for m in MODELS for f in _CONDITION_FILES))


def _estimator_budget(path: Path) -> str | None:
    """The budget Table 4's estimators were built at (its summary.json), None if unknown."""
    import json

    summary = path.with_name("summary.json")
    if not summary.exists():
        return None
    return json.loads(summary.read_text()).get("budget")


def replicate_metrics(results: dict, label: str, disturbed: bool, n_replicates: int) -> dict:
    """Replicate index -> the metrics of ``label``'s run with that replicate's estimators (where it ran)."""
    return {r: metrics(results[(label, disturbed, r)]) for r in range(n_replicates) if (label, disturbed, r) in results}


def replicate_spread(per_replicate: dict) -> tuple[float, float, int]:
    """f3 over :func:`replicate_metrics`: (mean, sd, runs that did not finish)."""
    ms = list(per_replicate.values())
    f3 = [m.f3 for m in ms if not m.penalised]
    mean = float(np.mean(f3)) if f3 else float("nan")
    sd = float(np.std(f3, ddof=1)) if len(f3) > 1 else float("nan")
    return mean, sd, len(ms) - len(f3)


def write_condition(out: Path, rows: dict, results: dict, model: str, n_replicates: int = 0) -> None:
    """table3.csv / table3.md and Figs. 13-17 of one model condition; with ``n_replicates``, the
    estimator rows' f3 over estimators fitted on each GA-PSO replicate (mean +/- sd) beside."""
    table = []
    for label in rows:
        row = {"method": label}
        for disturbed in (False, True):
            m = metrics(results[(label, disturbed)])
            cond = "with push" if disturbed else "without push"
            paper = PAPER_TABLE3.get(label, [None, None])[int(disturbed)]
            for i, c in enumerate(COLUMNS):
                # a run that did not finish is listed by its status, never with the penalty as a value
                row[f"{c} ({cond})"] = np.nan if m.penalised else getattr(m, c)
                row[f"{c} ({cond}, paper)"] = paper[i] if paper else np.nan
            row[f"status ({cond})"] = m.status
            per_replicate = replicate_metrics(results, label, disturbed, n_replicates)
            for r, m_r in per_replicate.items():
                row[f"f3 replicate {r} ({cond})"] = np.nan if m_r.penalised else m_r.f3
            mean, sd, failed = replicate_spread(per_replicate)
            row[f"f3 over replicates, mean ({cond})"], row[f"f3 over replicates, sd ({cond})"] = mean, sd
            row[f"f3 over replicates, did not finish ({cond})"] = failed
        row["replicate fits"] = sum((label, False, r) in results for r in range(n_replicates))
        table.append(row)
    df = pd.DataFrame(table)
    df.to_csv(out / "table3.csv", index=False, float_format="%.6g")
    lines = []
    for cond in ("without push", "with push"):
        lines += [f"\n### {cond.capitalize()} (Eq. 75 at 8 s)" if cond == "with push" else f"\n### {cond.capitalize()}",
                  "", "| method | " + " | ".join(f"{c} (ours / paper)" for c in COLUMNS) + " | status |",
                  "|---|" + "---:|" * len(COLUMNS) + "---|"]
        for _, r in df.iterrows():
            cells = []
            for c in COLUMNS:
                ours, paper = r[f"{c} ({cond})"], r[f"{c} ({cond}, paper)"]
                cells.append(f"{ours:.4g} / {'-' if pd.isna(paper) else f'{paper:.4g}'}")
            lines.append(f"| {r['method']} | " + " | ".join(cells) + f" | {r[f'status ({cond})']} |")
    spread = df[df["replicate fits"] > 0]
    if len(spread):
        lines += ["", f"### f3 against the optimiser's noise ({n_replicates} GA-PSO replicates)", "",
                  "Each estimator fitted on one replicate's samples alone (studies/table4.py), run in the same loop: "
                  "the spread of f3 over those fits is how much of a row's f3 is which GA-PSO run its samples came "
                  "from. Two methods differ beyond that noise only if their f3 differ by clearly more than the sds "
                  "(say 2 sd).", "",
                  "| method | f3 without push: ours, replicates mean +/- sd | f3 with push: ours, replicates mean +/- sd |",
                  "|---|---:|---:|"]
        for _, r in spread.iterrows():
            cells = [(f"{r[f'f3 ({c})']:.4g}" if r[f"status ({c})"] == "ok" else r[f"status ({c})"])
                     + f"; {r[f'f3 over replicates, mean ({c})']:.4g} +/- {r[f'f3 over replicates, sd ({c})']:.2g}"
                     + (f" ({int(r[f'f3 over replicates, did not finish ({c})'])} of {int(r['replicate fits'])} "
                        "did not finish)" if r[f"f3 over replicates, did not finish ({c})"] else "")
                     for c in ("without push", "with push")]
            lines.append(f"| {r['method']} | " + " | ".join(cells) + " |")
    sched = "; ".join(f"{k}: " + ", ".join(f"{v} from {t:g} s" for t, v in pts) for k, pts in SCHEDULE.items())
    (out / "table3.md").write_text(
        "# Table 3: settling time, overshoot and f3 under drifting m and h\n\n"
        f"Controller model: {model} ({MODEL_NOTES[model]}). "
        f"Schedule: {sched}. Settling band 2 % of pi/180 rad; f3 on beta*u.\n" + "\n".join(lines) + "\n")

    labels = list(rows)
    runs = [results[(label, True)] for label in labels]
    for name, sig, title in (("fig13_theta", "theta", "Fig. 13: servo angle θ"),
                             ("fig14_alpha", "alpha", "Fig. 14: link deflection α"),
                             ("fig15_control", "u", "Fig. 15: control effort")):
        time_plot(runs, [sig], labels, f"{title}, drifting m and h, push at 8 s ({model} model)",
                  out / f"{name}.png", zoom=(7.9, 9.5))
    for name, sig, title in (("fig16_phi", "phi", "Fig. 16: boundary layer φ(t)"),
                             ("fig17_K", "K", "Fig. 17: switching gain K(t)")):
        time_plot(runs[:-1], [sig], labels[:-1], f"{title}, drifting m and h, push at 8 s ({model} model)",
                  out / f"{name}.png", zoom=None)
    print((out / "table3.md").read_text())


if __name__ == "__main__":
    sys.exit(exit_quietly_on_interrupt(main, "table3"))
