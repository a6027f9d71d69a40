"""Optimal samples (GA-PSO), Figs. 4-6, the three estimators and Table 4.

    python studies/table4.py [--budget smoke|default] [--workers N] [--scheduler ADDRESS] [--resume]
                             [--out results/table4] [--seed 1] [--stop-after N]

The searches run in worker processes; ``--resume`` continues a checkpoint only if it was written
with the same settings (else it refuses, naming what differs); a run without it starts afresh; one
study at a time per ``--out`` directory; Ctrl-C stops with one line saying how to resume.

1. For each (m, h) of a uniform grid over m in [0.38285, 0.42315], h in [0.057, 0.063] (10 x 6 = 60
   points at the default budget), GA-PSO minimises f3 (Eq. 74) of ARSMC-FBL over its 9 coefficients
   (the Table 2 bounds). All 60 searches advance in lockstep, their candidates simulated as one
   batch per iteration; the searches are checkpointed after every iteration (``--resume``).
   Writes ``samples.csv`` and ``fig4_k.png``, ``fig5_lam_K0_phi0.png``, ``fig6_gamma.png``.
2. Fits the weighting function (Eq. 68, GA), ANNF (10 tanh neurons, Levenberg-Marquardt) and
   ANFIS-PSO (first-order Takagi-Sugeno, 2 Gaussian MFs per input) from (m, h) to the 9
   coefficients, and writes ``table4.md`` / ``table4.csv``: the RMSE (Eq. 67) per coefficient and
   method on the training samples (the paper's measure, its values beside) and by 5-fold
   cross-validation (what a reader needs to trust an estimator). The fitted estimators go to
   ``estimators.pkl`` for the Table 3 study.
"""

from __future__ import annotations

import argparse
import json
import pickle
import sys
import textwrap
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pyco.arguments import Parser  # noqa: E402
from pyco.dfjm import DESIGN_VARIABLES  # noqa: E402
from pyco.dfjm.estimate import ANFISPSO, ANNF, OnProduct, WeightingFunction, rmse  # noqa: E402
from pyco.dfjm.samples import optimise_samples  # noqa: E402
from pyco.runners import make_runner, runner_choice  # noqa: E402
from pyco.dfjm.scenario import Scenario  # noqa: E402
from pyco.optim.session import StopStudy, positive, run_session, seed  # noqa: E402
from pyco.runners import run_many  # noqa: E402
from table2 import BOUNDS, PAPER  # noqa: E402
from manifest import check_study_directory, write_manifest  # noqa: E402
from pyco.optim.staging import check_stage, publish, stage_directory  # noqa: E402
from pyco.outputs import OutputPathError  # noqa: E402

M_RANGE = (0.38285, 0.42315)
H_RANGE = (0.057, 0.063)
PAPER_TABLE4 = {  # Table 4 of the paper, training RMSE
    "ANFIS-PSO": dict(lam=0.03309, K0=3.5757, phi0=0.7408, gamma1=1.009, gamma2=1.8885, k1=1.6673, k2=1.3705,
                      k3=0.08715, k4=0.00247),
    "ANNF": dict(lam=0.0933, K0=1.5530, phi0=0.3276, gamma1=1.0372, gamma2=1.9048, k1=1.8787, k2=1.5546,
                 k3=0.1506, k4=0.0013),
    "W.F.": dict(lam=0.0696, K0=5.1214, phi0=1.0128, gamma1=2.7424, gamma2=1.5641, k1=2.2173, k2=2.3184,
                 k3=0.6063, k4=0.0049),
}
ORDER = ["lam", "K0", "phi0", "gamma1", "gamma2", "k1", "k2", "k3", "k4"]  # the paper's column order


@dataclass(frozen=True)
class Budget:
    grid: tuple[int, int]
    pop: int
    ga: int
    pso: int
    estimator_effort: float  # scales the estimators' own GA/PSO/LM iterations
    note: str
    replicates: int = 1  # independent GA-PSO runs per (m, h): their spread is the optimiser's noise


BUDGETS = {
    "smoke": Budget((3, 2), pop=6, ga=2, pso=2, estimator_effort=0.25, note="a quick check (under 3 minutes)",
                    replicates=2),
    "default": Budget((10, 6), pop=20, ga=15, pso=15, estimator_effort=1.0, replicates=3,
                      note="60 samples x 3 GA-PSO replicates of 20 x (1 + 15 + 15): about 112000 runs"),
}


def _cell(v, fmt: str) -> str:
    """A number for a markdown table; '-' where there is none (NaN: no run of that kind finished)."""
    return "-" if v is None or (isinstance(v, float) and not np.isfinite(v)) else format(v, fmt)


def write_report(path: Path, head: str, columns: list[str], rows) -> None:
    """A markdown report: ``head``, then a table (first column left-aligned, the rest right), printed too."""
    path.write_text(head + "| " + " | ".join(columns) + " |\n|---|" + "---:|" * (len(columns) - 1) + "\n"
                    + "\n".join("| " + " | ".join(r) + " |" for r in rows) + "\n")
    print(path.read_text())


def sample_scenario() -> Scenario:
    """The samples' closed loop: ARSMC-FBL, the controller told the sample's m and h (the paper's assumption)."""
    return Scenario(controller="arsmc-fbl", measured=("m", "h"))


def grid(shape: tuple[int, int]) -> np.ndarray:
    m = np.linspace(*M_RANGE, shape[0])
    h = np.linspace(*H_RANGE, shape[1])
    return np.array([(a, b) for a in m for b in h])


def estimators(effort: float, seed: int) -> dict:
    """The paper's three on (m, h), and ANFIS-PSO and ANNF on m*h (the plant's only dependence)."""
    def anfis():
        return ANFISPSO(pop=max(8, int(30 * effort)), iterations=max(10, int(60 * effort)), seed=seed)

    def annf():
        return ANNF(hidden=10, seed=seed, max_nfev=max(200, int(2000 * effort)))

    return {
        "ANFIS-PSO": anfis(),
        "ANNF": annf(),
        "W.F.": WeightingFunction(pop=max(10, int(40 * effort)), generations=max(10, int(60 * effort)), seed=seed),
        "ANFIS-PSO (m*h)": OnProduct(anfis()),
        "ANNF (m*h)": OnProduct(annf()),
    }


def replicate_noise(samples: pd.DataFrame) -> pd.DataFrame:
    """Per coefficient (and f3): the spread between GA-PSO replicates at one (m, h), against the spread
    of the per-point means over the grid. A ratio near 1 or above: the 'map' is optimiser noise."""
    rows = []
    for c in [*ORDER, "f3"]:
        g = samples.groupby(["m", "h"])[c]
        within = float(np.sqrt(np.mean(g.var(ddof=1))))
        across = float(g.mean().std(ddof=1))
        rows.append({"coefficient": c, "replicate sd (within a point)": within,
                     "sd of point means (across the grid)": across,
                     "ratio": within / across if across > 0 else float("nan")})
    return pd.DataFrame(rows)


def cross_validated_predictions(make, X, Y, folds: int, seed: int) -> np.ndarray:
    """Each sample's coefficients predicted by an estimator fitted without it (``folds``-fold)."""
    rng = np.random.default_rng(seed)
    order = rng.permutation(len(X))
    pred = np.empty_like(Y)
    for k in range(folds):
        test = order[k::folds]
        train = np.setdiff1d(order, test)
        pred[test] = make().fit(X[train], Y[train]).predict(X[test])
    return pred


def closed_loop_scores(every: pd.DataFrame, samples: pd.DataFrame, designs: dict[str, np.ndarray], scenario: Scenario,
                       runner, f3_noise: float | None) -> pd.DataFrame:
    """What each way of choosing the coefficients achieves where it matters: f3 in closed loop.

    ``designs[method]`` holds one coefficient vector per sample (row order of ``samples``), clipped
    to the search bounds (an estimate outside them, e.g. a negative gain, is not a design the study
    would run). Each is simulated at its sample's (m, h) with the samples' own scenario. The
    regret is f3 minus the sample's best GA-PSO f3; ``f3_noise`` (the pooled sd of f3 between
    GA-PSO replicates at one point) says how much of it is the optimiser's noise.
    """
    lo, hi = (np.array(b, float) for b in zip(*(BOUNDS[v] for v in DESIGN_VARIABLES)))
    specs = []
    for method, D in designs.items():
        for i, ((m, h), x) in enumerate(zip(samples[["m", "h"]].to_numpy(), np.clip(D, lo, hi))):
            sc = replace(scenario, parameters={**scenario.parameters, "m": float(m), "h": float(h)})
            specs.append(sc.spec(dict(zip(DESIGN_VARIABLES, map(float, x))), tag=(method, i)))
    results = {r.tag: r.summary for r in run_many(specs, runner, progress=True)}
    best = samples["f3"].to_numpy()
    mean_rep = every.groupby(["m", "h"])["f3"].mean().reindex(pd.MultiIndex.from_frame(samples[["m", "h"]])).to_numpy()
    rows = []
    for method in designs:
        ms = [results[(method, i)] for i in range(len(samples))]
        f3 = np.array([np.nan if m.penalised else m.f3 for m in ms])
        regret = f3 - best
        rows.append({"method": method, "median f3": np.nanmedian(f3), "mean f3": np.nanmean(f3),
                     "median regret": np.nanmedian(regret), "mean regret": np.nanmean(regret),
                     "regret within replicate sd": (float(np.mean(regret[~np.isnan(regret)] <= f3_noise))
                                                    if f3_noise is not None and (~np.isnan(regret)).any() else np.nan),
                     "did not finish": int(np.isnan(f3).sum())})
    rows.append({"method": "(the point's replicates, mean: the optimiser's own spread)",
                 "median f3": float(np.median(mean_rep)), "mean f3": float(np.mean(mean_rep)),
                 "median regret": float(np.median(mean_rep - best)), "mean regret": float(np.mean(mean_rep - best)),
                 "regret within replicate sd": np.nan, "did not finish": 0})
    return pd.DataFrame(rows)


def figure_note(budget_name: str, budget: Budget, replicates: int, seed_: int) -> str:
    """What Figs. 4-6 were made with, for their titles: budget, grid, replicates, GA-PSO's size, seed,
    and the closed loop (sample_scenario: the errata reading, Table 1's g)."""
    return (f"budget {budget_name}: {budget.grid[0]} x {budget.grid[1]} (m, h) grid, best of {replicates} GA-PSO "
            f"replicate{'s' if replicates != 1 else ''} (population {budget.pop}; {budget.ga} GA then {budget.pso} "
            f"PSO iterations), seed {seed_}; errata reading, g = -9.81 (Table 1), controller told the sample's m, h")


def figures(samples: pd.DataFrame, out: Path, note: str = "") -> None:
    """Figs. 4-6: each coefficient of the samples over (m, h); ``note`` (:func:`figure_note`) goes
    under every title."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    for name, cols, title in (("fig4_k", ["k1", "k2", "k3", "k4"], "Fig. 4: k1..k4 over (m, h) by GA-PSO"),
                              ("fig5_lam_K0_phi0", ["lam", "K0", "phi0"], "Fig. 5: lambda, K0, phi0 over (m, h)"),
                              ("fig6_gamma", ["gamma1", "gamma2"], "Fig. 6: gamma1, gamma2 over (m, h)")):
        fig, axes = plt.subplots(1, len(cols), figsize=(4.2 * len(cols), 3.6), squeeze=False)
        for ax, c in zip(axes[0], cols):
            sc = ax.scatter(samples["m"], samples["h"], c=samples[c], cmap="viridis", s=60)
            fig.colorbar(sc, ax=ax)
            ax.set_title(c)
            ax.set_xlabel("m [kg]")
            ax.set_ylabel("h [m]")
        wrapped = textwrap.fill(note, int(4.2 * len(cols) * 12))  # about 12 characters an inch at this size
        fig.suptitle(title + (f"\n{wrapped}" if note else ""), fontsize=9.5 if note else None)
        fig.tight_layout()
        fig.savefig(out / f"{name}.png", dpi=110)
        plt.close(fig)


def main(argv=None) -> int:
    parser = Parser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--budget", choices=list(BUDGETS), default="default")
    parser.add_argument("--workers", type=int, help="local worker processes (default 2)")
    parser.add_argument("--scheduler", help="Dask scheduler address: evaluate on that cluster instead")
    parser.add_argument("--resume", action="store_true")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "table4")
    parser.add_argument("--seed", type=seed, default=1)
    parser.add_argument("--stop-after", type=positive, metavar="N",
                        help="stop after iteration N of the searches, as if interrupted (continue with --resume)")
    parser.add_argument("--replicates", type=positive, help="GA-PSO runs per (m, h) (default: the budget's)")
    args = parser.parse_args(argv)
    try:
        args.workers = runner_choice(args.workers, args.scheduler, default=2)
    except ValueError as exc:
        parser.error(str(exc))
    try:  # before the session, which removes a fresh study's stale checkpoints
        check_study_directory(args.out, "table4")
    except OutputPathError as exc:
        parser.error(str(exc))
    progress = {"step": 0, "total": 1 + BUDGETS[args.budget].ga + BUDGETS[args.budget].pso}
    if args.stop_after is not None and args.stop_after >= progress["total"]:
        parser.error(f"--stop-after {args.stop_after}: the searches end after iteration {progress['total']} anyway; "
                     f"give fewer than {progress['total']}")
    return run_session(lambda: run_study(args, progress), script="studies/table4.py", argv=argv, label="table4",
                       what="Table 4 study", out=args.out, resume=args.resume, checkpoints="checkpoint_samples.pkl",
                       where=lambda: f"iteration {progress['step']} of {progress['total']}")


# every result file a Table 4 study writes, and only those (what a finished re-run may replace or remove)
RESULT_FILES = ("replicates.csv", "samples.csv", "replicate_noise.csv", "replicate_noise.md", "estimators.pkl",
                "closed_loop.csv", "closed_loop.md", "table4.csv", "table4.md", "summary.json", "manifest.json",
                "fig4_k.png", "fig5_lam_K0_phi0.png", "fig6_gamma.png")


def run_study(args, progress: dict) -> int:
    budget = BUDGETS[args.budget]
    out = args.out
    check_stage(out)  # a folder in the way of the results: refused now, not after the searches
    t0 = time.time()
    replicates = args.replicates or budget.replicates
    points = np.repeat(grid(budget.grid), replicates, axis=0)  # row i has its own GA-PSO seed
    print(f"Table 4 study, budget {args.budget}: {len(points) // replicates} samples x {replicates} replicates "
          f"({budget.note})")

    from tqdm.auto import tqdm

    lo, hi = zip(*(BOUNDS[v] for v in DESIGN_VARIABLES))
    bar = tqdm(total=progress["total"], desc="GA-PSO (all samples in lockstep)", unit="iter")

    def resumed(step, total):
        progress["step"] = bar.n = step
        tqdm.write(f"resumed at iteration {step} of {total}")
        bar.refresh()

    def report(step, total, searches):
        progress["step"] = bar.n = step
        bar.set_postfix(median_best_f3=f"{np.median([s.best[1] for s in searches]):.4g}")
        bar.refresh()
        if args.stop_after is not None and args.stop_after <= step < total:
            raise StopStudy

    if args.resume and not (out / "checkpoint_samples.pkl").exists():
        print(f"no checkpoint to resume in {out}: starting afresh")
    runner = make_runner(args.workers, args.scheduler, isolate=True)
    try:
        searches = optimise_samples(points, sample_scenario(), DESIGN_VARIABLES,
                                    lo, hi, runner,
                                    out / "checkpoint_samples.pkl", budget.pop, budget.ga, budget.pso, seed=args.seed,
                                    resume=args.resume, on_iteration=report, on_resume=resumed,
                                    ident={"study": "table4", "budget": args.budget, "replicates": replicates})
    finally:
        runner.close()
        bar.close()
    # every result goes to out/.pyco-incomplete and into out at once at the end (pyco.optim.staging):
    # a re-run stopped while fitting must not leave its samples beside the earlier run's estimators
    final, out = out, stage_directory(out)
    rows = []
    for i, ((m, h), s) in enumerate(zip(points, searches)):
        x, f3 = s.best
        rows.append({"m": m, "h": h, "m*h": m * h, "replicate": i % replicates, **dict(zip(DESIGN_VARIABLES, x)),
                     "f3": f3})
    every = pd.DataFrame(rows)
    every.to_csv(out / "replicates.csv", index=False, float_format="%.10g")
    # the estimators learn the best replicate of each point (the paper's 'optimal sample')
    samples = every.loc[every.groupby(["m", "h"])["f3"].idxmin()].reset_index(drop=True)
    samples.to_csv(out / "samples.csv", index=False, float_format="%.10g")
    figures(samples, out, figure_note(args.budget, budget, replicates, args.seed))
    noise = replicate_noise(every) if replicates > 1 else None
    if noise is not None:
        noise.to_csv(out / "replicate_noise.csv", index=False, float_format="%.6g")
        write_report(out / "replicate_noise.md",
                     f"# Optimiser noise: {replicates} GA-PSO replicates per (m, h)\n\n"
                     "Replicate sd: root mean of the per-point variance between replicates; across: sd of the "
                     "per-point means over the grid. A ratio near or above 1 means the coefficient 'map' over "
                     "(m, h) is mostly the optimiser's noise.\n\n",
                     ["coefficient", "replicate sd", "sd of point means", "ratio"],
                     [[r["coefficient"], f"{r['replicate sd (within a point)']:.4g}",
                       f"{r['sd of point means (across the grid)']:.4g}", f"{r['ratio']:.2f}"]
                      for _, r in noise.iterrows()])

    X = samples[["m", "h"]].to_numpy()
    Y = samples[list(DESIGN_VARIABLES)].to_numpy()
    fitted, table, held_out = {}, [], {}
    folds = min(5, len(X))
    for name, est in estimators(budget.estimator_effort, args.seed).items():
        est.fit(X, Y)
        fitted[name] = est
        train = dict(zip(DESIGN_VARIABLES, rmse(Y, est.predict(X))))
        held_out[name] = cross_validated_predictions(lambda n=name: estimators(budget.estimator_effort, args.seed)[n],
                                                     X, Y, folds, args.seed)
        cv = dict(zip(DESIGN_VARIABLES, rmse(Y, held_out[name])))
        table += [{"method": name, "measure": "training RMSE (ours)", **train}]
        if name in PAPER_TABLE4:
            table += [{"method": name, "measure": "training RMSE (paper)", **PAPER_TABLE4[name]}]
        table += [{"method": name, "measure": f"{folds}-fold cross-validated RMSE (ours)", **cv}]
        print(f"fitted {name}")
    # the same estimators fitted on each replicate's samples alone: how much of what Table 3 shows
    # between methods is which GA-PSO run the samples came from (studies/table3.py runs them all)
    by_replicate = []
    for r in range(replicates if replicates > 1 else 0):
        own = every[every["replicate"] == r]
        Xr, Yr = own[["m", "h"]].to_numpy(), own[list(DESIGN_VARIABLES)].to_numpy()
        by_replicate.append({name: est.fit(Xr, Yr) for name, est in estimators(budget.estimator_effort,
                                                                                  args.seed).items()})
        print(f"fitted the estimators on replicate {r}'s samples")
    with open(out / "estimators.pkl", "wb") as f:
        pickle.dump({"names": list(DESIGN_VARIABLES), "estimators": fitted, "by_replicate": by_replicate}, f)

    # the estimators scored in closed loop (held-out predictions), beside constant coefficients
    f3_noise = float(noise.set_index("coefficient").at["f3", "replicate sd (within a point)"]) if noise is not None else None
    nominal = samples.loc[(((samples["m"] - 0.403) / 0.403) ** 2 + ((samples["h"] - 0.06) / 0.06) ** 2).idxmin()]
    constant = {"constant: the sample nearest nominal (m, h)": nominal[list(DESIGN_VARIABLES)].to_numpy(float),
                "constant: the paper's point B": np.array([PAPER["B"][v] for v in DESIGN_VARIABLES])}
    designs = {f"{n} (held out)": P for n, P in held_out.items()} | {
        n: np.tile(v, (len(samples), 1)) for n, v in constant.items()} | {"the point's best GA-PSO sample": Y}
    with make_runner(args.workers, args.scheduler, isolate=True) as runner:
        scores = closed_loop_scores(every, samples, designs, sample_scenario(), runner, f3_noise)
    scores.to_csv(out / "closed_loop.csv", index=False, float_format="%.6g")
    write_report(out / "closed_loop.md",
                 "# The estimators in closed loop: f3 their coefficients achieve\n\n"
                 f"At each of the {len(samples)} samples' (m, h), the coefficients each method gives there (an "
                 f"estimator fitted without that sample: {folds}-fold), clipped to the search bounds, simulated with "
                 "the samples' own scenario; regret = f3 minus the point's best GA-PSO f3. "
                 + (f"The optimiser's own noise: sd of f3 between replicates at one point = {f3_noise:.4g}; "
                    "'within' counts the points whose regret is below it. " if f3_noise is not None else "")
                 + "A method is only better than a constant design if its regret is clearly below the "
                   "constant's.\n\n",
                 ["method", "median f3", "mean f3", "median regret", "mean regret", "regret within replicate sd",
                  "did not finish"],
                 [[r["method"], *(_cell(r[c], ".4g") for c in ("median f3", "mean f3", "median regret", "mean regret")),
                   _cell(r["regret within replicate sd"], ".2f"), str(r["did not finish"])]
                  for _, r in scores.iterrows()])
    t4 = pd.DataFrame(table)[["method", "measure", *ORDER]]
    t4.to_csv(out / "table4.csv", index=False, float_format="%.6g")
    spread = dict(zip(DESIGN_VARIABLES, Y.std(axis=0)))
    lines = ["| method | measure | " + " | ".join(ORDER) + " |", "|---|---|" + "---:|" * len(ORDER)]
    for _, r in t4.iterrows():
        lines.append(f"| {r['method']} | {r['measure']} | " + " | ".join(f"{r[c]:.4g}" for c in ORDER) + " |")
    lines.append("| (samples) | standard deviation of the coefficient | "
                 + " | ".join(f"{spread[c]:.4g}" for c in ORDER) + " |")
    (out / "table4.md").write_text(
        "# Table 4: RMSE (Eq. 67) of the three estimators per coefficient\n\n"
        f"{len(X)} GA-PSO samples over m in {M_RANGE}, h in {H_RANGE}. An RMSE near the coefficient's own "
        "spread (last row) means the estimator explains little of it.\n\n" + "\n".join(lines) + "\n")
    (out / "summary.json").write_text(json.dumps({"budget": args.budget, "samples": len(X), "replicates": replicates,
                                                  "runs": int(len(points) * budget.pop * (1 + budget.ga + budget.pso)),
                                                  "seconds": round(time.time() - t0, 1)}, indent=2) + "\n")
    write_manifest(out, "table4", t0, {"budget": args.budget, "seed": args.seed, "samples": len(X),
                                       "grid": budget.grid, "replicates": replicates,
                                       "gapso": {"pop": budget.pop, "ga": budget.ga,
                                                                      "pso": budget.pso},
                                       "controller_model": "told the sample's m, h (measured)"},
                   staged_for=final)
    publish(out, final, own=RESULT_FILES)
    print(f"done in {time.time() - t0:.1f} s; results in {final}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
