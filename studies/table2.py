"""Table 2, Figs. 7-12: NSGA-II tuning of ARSMC-FBL and FBL through the FMU co-simulation.

    python studies/table2.py [--budget smoke|default|paper] [--workers N] [--scheduler ADDRESS]
                             [--resume] [--out results/table2] [--seed 1] [--stop-after N]
                             [--plant fmus/DFJM.fmu]

For each controller, NSGA-II minimises (f1, f2) over its design variables (Section 7 bounds; K0 and
phi0 bounds chosen here, see BOUNDS), evaluating every population as one batch through the master's
runners (in worker processes, so a crashing or hanging run fails alone). A checkpoint is written
after every generation; ``--resume`` continues it only if it was written with the same settings
(budget, population, generations, seed, bounds, scenario, plant, pyco version), else it refuses,
naming what differs. A run without ``--resume`` starts afresh. One study at a time per ``--out``
directory. Ctrl-C stops it with one line saying how to resume. Then:

* ``front_arsmc-fbl.csv``, ``front_fbl.csv``: the non-dominated finished evaluations;
* points A (least f1), B (least f2), C (the compromise: nearest the utopia point in objectives
  normalised over the front) on the ARSMC-FBL front and D (the same compromise) on the FBL front;
* the paper's own points A-D re-simulated by the same pipeline, and u = 0;
* ``table2.md`` / ``table2.csv`` in the paper's layout, ours beside the paper's;
* ``fig7_pareto.png`` and ``fig8_control.png`` .. ``fig12_alpha_dot.png``;
* ``hypervolume.json``: each front's hypervolume against one fixed reference point and how many
  FBL front points the ARSMC-FBL front dominates (the paper's claim).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pyco.dfjm import DESIGN_VARIABLES  # noqa: E402
from pyco.optim import ControllerProblem, run_checkpointed  # noqa: E402
from pyco.outputs import OutputPathError  # noqa: E402
from pyco.optim.checkpoint import CheckpointError, DirectoryLocked, identity, plant_identity  # noqa: E402
from pyco.optim.session import interrupt_on_sigterm, positive, resume_command, study_directory  # noqa: E402
from pyco.result import plot_results  # noqa: E402
from pyco.runners import make_runner, run_many  # noqa: E402
from pyco.dfjm.scenario import DEFAULT_PLANT, Scenario, controller_variables  # noqa: E402

# Section 7: k in [0, 1000], gamma in [0, 400], lambda in [0, 10]. The paper gives none for K0 and
# phi0: K0 in [0, 10000] is about twice its largest published value (5214); phi0 in [0.01, 100]
# keeps the boundary layer open and is 1.6 times its largest (60.4).
BOUNDS = {
    "k1": (0.0, 1000.0), "k2": (0.0, 1000.0), "k3": (0.0, 1000.0), "k4": (0.0, 1000.0),
    "gamma1": (0.0, 400.0), "gamma2": (0.0, 400.0), "lam": (0.0, 10.0),
    "K0": (0.0, 10000.0), "phi0": (0.01, 100.0),
}

# Table 2 of the paper
PAPER = {
    "A": dict(f1=0.002804, f2=3802.9924, k1=57.5019, k2=843.9626, k3=217.6351, k4=18.7381, lam=1.5563,
              K0=3789.6495, phi0=1.118144, gamma1=146.0856, gamma2=31.9456),
    "B": dict(f1=0.005863, f2=408.2462, k1=315.7167, k2=558.7352, k3=34.8271, k4=13.0941, lam=9.4526,
              K0=4678.4326, phi0=49.6325, gamma1=275.2667, gamma2=42.5641),
    "C": dict(f1=0.003378, f2=776.6331, k1=329.6447, k2=169.6146, k3=34.1281, k4=15.2735, lam=8.3397,
              K0=5214.3991, phi0=60.4122, gamma1=263.6551, gamma2=45.4168),
    "D": dict(f1=0.004816, f2=4913.5704, k1=636.8911, k2=570.1993, k3=32.1279, k4=10.5603),
}
POINT_CONTROLLER = {"A": "arsmc-fbl", "B": "arsmc-fbl", "C": "arsmc-fbl", "D": "fbl"}
HV_REFERENCE = (0.02, 20000.0)  # fixed: f1 worse than 2.7x the uncontrolled plant's, f2 of 2e4


@dataclass(frozen=True)
class Budget:
    pop: int
    gens: int
    note: str


BUDGETS = {
    "smoke": Budget(pop=12, gens=3, note="a quick check of the whole pipeline (under 3 minutes)"),
    # the paper's scale: about 7 minutes for both controllers on 2 cores with the batched master
    "default": Budget(pop=100, gens=100, note="the paper's scale: 100 generations of 100"),
    "paper": Budget(pop=100, gens=100, note="the paper's scale: 100 generations of 100"),
}


class StopStudy(Exception):
    """``--stop-after N`` reached: the checkpoint is written, the study ends as if interrupted."""


@dataclass
class Progress:
    """Where the study is, for the one line an interruption prints."""

    controller: str = ""
    done: int = 0
    total: int = 0


def checkpoint_identity(study: str, controller: str, budget_name: str, budget: Budget, scenario: Scenario) -> dict:
    """Everything that decides one controller's search, beside the generations and seed run_checkpointed adds."""
    fields = {k: v for k, v in asdict(scenario).items() if k != "plant"}  # the plant by content, not by path
    names = controller_variables(controller)
    return identity(study=study, budget=budget_name, population=budget.pop,
                    bounds={n: BOUNDS[n] for n in names}, scenario=fields, **plant_identity(scenario.plant))


def optimise(controller: str, budget: Budget, runner, out: Path, seed: int, resume: bool, budget_name: str = "",
             progress: Progress | None = None, stop_after: int | None = None,
             plant: Path = DEFAULT_PLANT) -> ControllerProblem:
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from tqdm.auto import tqdm

    names = controller_variables(controller)
    lo, hi = zip(*(BOUNDS[n] for n in names))
    scenario = Scenario(controller=controller, plant=str(plant))
    problem = ControllerProblem(scenario, names, lo, hi, ("f1", "f2"), runner=runner)
    ident = checkpoint_identity("table2", controller, budget_name, budget, scenario)
    progress = progress or Progress()
    progress.controller, progress.done, progress.total = controller, 0, budget.gens
    # the bar is opened by the first generation (or the resume): a refused checkpoint leaves no bar behind
    bar = tqdm(total=budget.gens, desc=f"NSGA-II {controller}", unit="gen", dynamic_ncols=True, delay=1e9)
    t0 = time.time()

    def show(done):
        progress.done = bar.n = done
        if bar.delay:
            bar.delay = 0
            bar.refresh()

    def resumed(done):
        show(done)
        tqdm.write(f"{controller}: resumed at generation {done} of {budget.gens}")
        bar.refresh()

    def report(alg, done):
        p = alg.problem
        show(done)
        bar.set_postfix(evals=p.n_evaluated, failed=p.n_failed, s=f"{time.time() - t0:.0f}")
        bar.refresh()
        if stop_after is not None and done >= stop_after and done < budget.gens:
            raise StopStudy

    if resume and not (out / f"checkpoint_{controller}.pkl").exists():
        print(f"{controller}: no checkpoint to resume in {out}: starting afresh")
    try:
        alg = run_checkpointed(NSGA2(pop_size=budget.pop), problem, budget.gens, out / f"checkpoint_{controller}.pkl",
                               seed=seed, resume=resume, on_generation=report, ident=ident, on_resume=resumed)
        bar.n = budget.gens
    finally:
        bar.close()
    return alg.problem


def pick_points(F: np.ndarray) -> dict[str, int]:
    """Indices of the least-f1, least-f2 and compromise points of a front."""
    lo, hi = F.min(axis=0), F.max(axis=0)
    norm = (F - lo) / np.where(hi > lo, hi - lo, 1.0)
    return {"least_f1": int(np.argmin(F[:, 0])), "least_f2": int(np.argmin(F[:, 1])),
            "compromise": int(np.argmin(np.linalg.norm(norm, axis=1)))}


def dominated_fraction(front: np.ndarray, other: np.ndarray) -> float:
    """Share of ``other``'s points dominated by some point of ``front``."""
    if len(other) == 0:
        return float("nan")
    dom = [(np.all(front <= q, axis=1) & np.any(front < q, axis=1)).any() for q in other]
    return float(np.mean(dom))


def hypervolume(F: np.ndarray) -> float:
    from pymoo.indicators.hv import HV

    inside = F[np.all(F < np.array(HV_REFERENCE), axis=1)]
    return float(HV(ref_point=np.array(HV_REFERENCE))(inside)) if len(inside) else 0.0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--budget", choices=list(BUDGETS), default="default")
    parser.add_argument("--workers", type=int, default=2, help="local worker processes (1: one, still isolated)")
    parser.add_argument("--scheduler", help="Dask scheduler address: evaluate on that cluster instead")
    parser.add_argument("--resume", action="store_true", help="continue from the checkpoints in --out")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "table2")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--generations", type=positive, help="override the budget's number of generations")
    parser.add_argument("--population", type=positive, help="override the budget's population size")
    parser.add_argument("--stop-after", type=positive, metavar="N",
                        help="stop after generation N of each search, as if interrupted (continue with --resume)")
    parser.add_argument("--plant", type=Path, default=DEFAULT_PLANT,
                        help="the DFJM plant FMU (roles from the .toml beside it), e.g. an RK4 build from "
                             "`make fmu SOLVER=rk4:1` (docs/solver.md)")
    args = parser.parse_args(argv)
    if not args.plant.is_file():
        parser.error(f"--plant {args.plant}: no such FMU")
    if args.workers < 1:
        parser.error(f"--workers must be at least 1, got {args.workers}")
    budget = BUDGETS[args.budget]
    if args.generations is not None or args.population is not None:
        budget = Budget(pop=args.population or budget.pop, gens=args.generations or budget.gens,
                        note=f"{args.budget} budget with overrides")
    out = args.out
    progress = Progress()
    interrupt_on_sigterm()
    try:
        with study_directory(out, "Table 2 study", args.resume, "checkpoint_*.pkl"):
            return run_study(args, budget, out, progress)
    except StopStudy:
        print(f"stopped after generation {progress.done} of {progress.total} ({progress.controller}) as asked; "
              f"continue with: {resume_command('studies/table2.py', argv)}", file=sys.stderr)
        return 0
    except KeyboardInterrupt:
        print(f"\ninterrupted at generation {progress.done} of {progress.total} ({progress.controller}); "
              f"resume with: {resume_command('studies/table2.py', argv)}", file=sys.stderr)
        return 130
    except (CheckpointError, DirectoryLocked, OutputPathError) as exc:  # bad input: nothing ran
        print(f"table2: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a full disk, say: the study failed
        print(f"table2: error: {exc}", file=sys.stderr)
        return 1


def run_study(args, budget: Budget, out: Path, progress: Progress) -> int:
    t_start = time.time()
    print(f"Table 2 study, budget {args.budget}: population {budget.pop}, {budget.gens} generations ({budget.note})")

    runner = make_runner(args.workers, args.scheduler, isolate=True)
    try:
        problems = {c: optimise(c, budget, runner, out, args.seed, args.resume, args.budget, progress, args.stop_after,
                                args.plant)
                    for c in ("arsmc-fbl", "fbl")}
        fronts = {}
        for c, p in problems.items():
            X, F = p.front()
            df = pd.DataFrame(X, columns=p.variables)
            df.insert(0, "f2", F[:, 1])
            df.insert(0, "f1", F[:, 0])
            df.to_csv(out / f"front_{c}.csv", index=False, float_format="%.10g")
            fronts[c] = df
            print(f"{c}: {p.n_evaluated} runs, {p.n_failed} did not finish, front of {len(df)} points")

        # our points A-D, the paper's A-D, and u = 0, re-simulated with full data
        ours = {}
        fa, ff = fronts["arsmc-fbl"], fronts["fbl"]
        if len(fa):
            idx = pick_points(fa[["f1", "f2"]].to_numpy())
            for name, key in (("A", "least_f1"), ("B", "least_f2"), ("C", "compromise")):
                ours[name] = fa.iloc[idx[key]][list(DESIGN_VARIABLES)].to_dict()
        if len(ff):
            ours["D"] = ff.iloc[pick_points(ff[["f1", "f2"]].to_numpy())["compromise"]][["k1", "k2", "k3", "k4"]].to_dict()
        cases = [(f"{n} (ours)", POINT_CONTROLLER[n], v) for n, v in ours.items()]
        cases += [(f"{n} (paper, re-simulated)", POINT_CONTROLLER[n],
                   {k: v for k, v in PAPER[n].items() if k not in ("f1", "f2")}) for n in PAPER]
        cases.append(("u = 0", "none", {}))
        specs = [Scenario(controller=c, plant=str(args.plant)).spec(v, tag=label, keep_data=True) for label, c, v in cases]
        results = {r.tag: r for r in run_many(specs, runner, progress=True)}
    finally:
        runner.close()

    write_table(out, ours, results)
    write_figures(out, fronts, ours, results)
    hv = {c: hypervolume(df[["f1", "f2"]].to_numpy()) for c, df in fronts.items()}
    claim = dominated_fraction(fa[["f1", "f2"]].to_numpy(), ff[["f1", "f2"]].to_numpy()) if len(fa) else float("nan")
    reverse = dominated_fraction(ff[["f1", "f2"]].to_numpy(), fa[["f1", "f2"]].to_numpy()) if len(ff) else float("nan")
    summary = {"reference_point": HV_REFERENCE, "hypervolume": hv,
               "fbl_front_points_dominated_by_arsmc_front": claim,
               "arsmc_front_points_dominated_by_fbl_front": reverse,
               "budget": args.budget, "population": budget.pop, "generations": budget.gens,
               "evaluations": {c: p.n_evaluated for c, p in problems.items()},
               "failed": {c: p.n_failed for c, p in problems.items()},
               "seconds": round(time.time() - t_start, 1)}
    (out / "hypervolume.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(f"hypervolume (ref {HV_REFERENCE}): " + ", ".join(f"{c} {v:.4g}" for c, v in hv.items()))
    print(f"FBL front points dominated by the ARSMC-FBL front: {claim:.0%}")
    print(f"done in {summary['seconds']} s; results in {out}")
    return 0


ROWS = ["f1", "f2", "f2_volts", "k1", "k2", "k3", "k4", "lam", "K0", "phi0", "gamma1", "gamma2",
        "settling_time_theta", "settling_time_alpha", "overshoot_theta", "overshoot_alpha", "status"]


def write_table(out: Path, ours: dict, results: dict) -> None:
    columns = {}
    for n in ("A", "B", "C", "D"):
        for label, values in ((f"{n} (ours)", ours.get(n)), (f"{n} (paper)", PAPER[n]),
                              (f"{n} (paper, re-simulated)", PAPER[n])):
            col = {}
            if label.endswith("(paper)"):
                col = {k: PAPER[n].get(k) for k in ROWS}
            elif values is not None:
                m = results[label].summary
                col = {**{k: values.get(k) for k in ROWS}, **{k: getattr(m, k) for k in ROWS if hasattr(m, k)}}
            columns[label] = col
    m0 = results["u = 0"].summary
    columns["u = 0"] = {k: getattr(m0, k) for k in ROWS if hasattr(m0, k)}
    table = pd.DataFrame(columns, index=ROWS)
    table.index.name = "row"
    table.to_csv(out / "table2.csv")

    def fmt(v):
        if v is None or (isinstance(v, float) and np.isnan(v)):
            return "-"
        if isinstance(v, str):
            return v
        return f"{v:.6g}"

    head = "| | " + " | ".join(table.columns) + " |"
    sep = "|---|" + "---:|" * len(table.columns)
    body = [f"| {r} | " + " | ".join(fmt(table.at[r, c]) for c in table.columns) + " |" for r in ROWS]
    (out / "table2.md").write_text(
        "# Table 2: optimum points of ARSMC-FBL (A, B, C) and FBL (D)\n\n"
        "A = least f1, B = least f2, C = compromise (nearest the utopia point, objectives normalised over "
        "the front) on our ARSMC-FBL front; D = the same compromise on our FBL front. f2 is on beta*u "
        "(y'''' units), f2_volts on the armature voltage. '(paper)' is the paper's Table 2; "
        "'(paper, re-simulated)' is the paper's design run through our pipeline.\n\n"
        + "\n".join([head, sep, *body]) + "\n")


def write_figures(out: Path, fronts: dict, ours: dict, results: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 5))
    for c, style in (("arsmc-fbl", "o"), ("fbl", "s")):
        df = fronts[c]
        if len(df):
            ax.plot(df["f1"], df["f2"], style, ms=4, label=f"{c.upper()} front ({len(df)} points)")
    for n in ours:
        m = results[f"{n} (ours)"].summary
        ax.annotate(n, (m.f1, m.f2), textcoords="offset points", xytext=(6, 6), fontweight="bold")
        ax.plot(m.f1, m.f2, "k*", ms=12)
    for n in PAPER:
        m = results[f"{n} (paper, re-simulated)"].summary
        if not m.penalised:
            ax.plot(m.f1, m.f2, "x", color="red", ms=9)
            ax.annotate(f"{n}'", (m.f1, m.f2), textcoords="offset points", xytext=(6, -12), color="red")
    ax.plot([], [], "x", color="red", label="paper's points re-simulated (A'..D')")
    ax.set_xlabel("f1 = ∫|θ| + ∫|α| dt  [rad·s]")
    ax.set_ylabel("f2 = ∫|βu| dt + max|βu|")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Fig. 7: Pareto fronts of ARSMC-FBL and FBL")
    fig.tight_layout()
    fig.savefig(out / "fig7_pareto.png", dpi=130)
    plt.close(fig)

    labels = [f"{n} (ours)" for n in ours] + ["u = 0"]
    runs = [results[label] for label in labels]
    for name, signals, title in (
        ("fig8_control", ["u", "v_cmd"], "Fig. 8: control input (armature voltage u and beta*u)"),
        ("fig9_theta", ["theta"], "Fig. 9: link position theta"),
        ("fig10_alpha", ["alpha"], "Fig. 10: link deflection alpha"),
        ("fig11_theta_dot", ["theta_dot"], "Fig. 11: angular velocity of the link position"),
        ("fig12_alpha_dot", ["alpha_dot"], "Fig. 12: angular velocity of the link deflection"),
    ):
        fig = plot_results(runs, signals, labels=labels, title=title + " (first 3 s of 15)",
                           units={"u": "V", "theta": "rad", "alpha": "rad", "theta_dot": "rad/s", "alpha_dot": "rad/s"})
        for ax in fig.axes:
            ax.set_xlim(0, 3)
        fig.savefig(out / f"{name}.png", dpi=120)
        plt.close(fig)  # plot_results leaves a figure it did not save open


if __name__ == "__main__":
    sys.exit(main())
