"""Table 2, Figs. 7-12: NSGA-II tuning of ARSMC-FBL and FBL through the FMU co-simulation.

    python studies/table2.py [--budget smoke|default|paper] [--workers N] [--scheduler ADDRESS]
                             [--resume] [--out results/table2] [--seed 1 | --seeds 1,2,3,4,5]
                             [--readings errata,gradient] [--g 9.81] [--stop-after N]
                             [--plant fmus/DFJM.fmu]

For each controller, NSGA-II minimises (f1, f2) over its design variables (Section 7 bounds; K0 and
phi0 bounds chosen here, see BOUNDS), evaluating every population as one batch through the master's
runners (in worker processes, so a crashing or hanging run fails alone). A checkpoint is written
at most every 5 s, at the end and when interrupted between generations; ``--resume`` continues it only if it was written with the same settings
(budget, population, seed, bounds, scenario with its reading and model, plant, pyco version), else
it refuses, naming what differs; ``--generations`` may grow (each search runs only the new
generations, to the result of a fresh run of that many) but not fall below what a checkpoint has done. A run without ``--resume`` starts afresh. One study
at a time per ``--out`` directory. Ctrl-C stops it with one line saying how to resume. Then:

* ``front_arsmc-fbl.csv``, ``front_fbl.csv``: the non-dominated finished evaluations;
* points A (least f1), B (least f2), C (the compromise: nearest the utopia point in objectives
  normalised over the front) on the ARSMC-FBL front and D (the same compromise) on the FBL front;
* the paper's own points A-D re-simulated by the same pipeline, and u = 0;
* ``table2.md`` / ``table2.csv`` in the paper's layout, ours beside the paper's;
* ``fig7_pareto.png`` and ``fig8_control.png`` .. ``fig12_alpha_dot.png`` (our A-D solid, the paper's
  A-D re-simulated dashed in the same colour per letter, u = 0; every title says the budget, seed,
  reading and g);
* ``hypervolume.json``: for the first seed, each front's hypervolume in objectives normalised over
  the union of the fronts (reference point 5 % beyond the union's nadir) and the two-way coverage
  C(ARSMC-FBL, FBL), C(FBL, ARSMC-FBL) (the paper's claim is about the first);
* ``statistics.json`` / ``statistics.md``: the same over every seed of ``--seeds`` (the first seed's
  results are the ones above; the others go to ``seed_<n>/``): n, mean +/- sd (when n > 1), per seed;
* ``manifest.json``: budget, seeds, readings, commit, times.

``--readings errata,gradient`` tunes ARSMC-FBL under each reading of the phi law (fronts
``front_arsmc-fbl.csv`` for errata, ``front_arsmc-fbl-gradient.csv``; their A-C and the paper's
points in extra columns). ``--g 9.81`` flips gravity in the plant *and* the controller's model: the
link above the joint, which falls without control.

The design spaces are nested: lam = K0 = gamma1 = 0 makes ARSMC-FBL exactly FBL (a test checks it
bit for bit), so an ARSMC-FBL front that dominates the FBL front is nearly guaranteed for an
optimiser that finds FBL's optimum inside the larger space; the claim is stated with that beside it.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import textwrap
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pyco.arguments import Parser  # noqa: E402
from pyco import Plant  # noqa: E402
from pyco.dfjm import DESIGN_VARIABLES, NOMINAL, READINGS  # noqa: E402
from pyco.dfjm.figures import time_plot  # noqa: E402
from pyco.dfjm.fronts import bounds_of, coverage, normalised_hypervolume, strict_dominated_share  # noqa: E402
from pyco.optim import ControllerProblem, run_checkpointed  # noqa: E402
from pyco.optim.checkpoint import identity, plant_identity  # noqa: E402
from pyco.optim.session import StopStudy, positive, run_session  # noqa: E402
from pyco.optim.together import run_together  # noqa: E402
from pyco.optim.staging import check_stage, publish, stage_directory  # noqa: E402
from pyco.outputs import OutputPathError  # noqa: E402
from pyco.runners import make_runner, run_many, runner_choice  # noqa: E402
from pyco.dfjm.scenario import DEFAULT_PLANT, Scenario, controller_variables  # noqa: E402
from manifest import check_study_directory, write_manifest  # noqa: E402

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


def table1_g(g: float | None) -> float | None:
    """``--g`` as the studies key it: Table 1's own value (-9.81) is the default study (None), the
    same checkpoints and tables as without --g."""
    return None if g == NOMINAL.g else g


def our_designs(table2_csv: Path, reading: str = "errata", g: float | None = None) -> dict[str, tuple[str, dict]]:
    """Our A-D from a written ``table2.csv``: ``"A (ours)" -> (controller, design values)``.

    ValueError (one line) unless the study that wrote it (its ``manifest.json`` beside it) tuned
    A-C under ``reading`` and gravity ``g``, the closed loop the caller will simulate them in: a
    design tuned for another reading or another g is another controller there (the gradient
    reading's A gives f1 = 0.0058 under it and 0.22 under the errata's).

    Parameters
    ----------
    table2_csv:
        A Table 2 study's ``table2.csv``.
    reading, g:
        The ARSMC-FBL reading and the gravity (None: Table 1's) the caller simulates under.
    """
    manifest = Path(table2_csv).with_name("manifest.json")
    try:
        settings = json.loads(manifest.read_text())["settings"]
        theirs = (settings["readings"][0], table1_g(settings.get("g")))
    except (OSError, ValueError, KeyError, IndexError, TypeError):
        raise ValueError(f"{table2_csv}: no readable manifest.json beside it says which reading and g its designs "
                         "were tuned under: point --table2 at a Table 2 study's own table2.csv") from None
    if theirs != (reading, g):
        raise ValueError(f"{table2_csv}: its designs were tuned under reading {theirs[0]!r}, g = {theirs[1]}; this "
                         f"study simulates reading {reading!r}, g = {g}: use the same g (--g), or a Table 2 study "
                         "tuned under these")
    try:
        t = pd.read_csv(table2_csv, index_col=0)
    except (ValueError, OSError) as exc:
        raise ValueError(f"{table2_csv}: not a table2.csv ({type(exc).__name__})") from None
    out = {}
    for n in "ABCD":
        col = f"{n} (ours)"
        if col in t.columns:
            c = POINT_CONTROLLER[n]
            keys = controller_variables(c)
            out[col] = (c, {k: float(t.at[k, col]) for k in keys})
    return out
HV_MARGIN = 0.05  # the reference point sits 5 % beyond the union's nadir in normalised objectives


@dataclass(frozen=True)
class Budget:
    pop: int
    gens: int
    note: str


BUDGETS = {
    "smoke": Budget(pop=12, gens=3, note="a quick check of the whole pipeline (about 15 s)"),
    # the paper's scale: about 1 minute of searches for both controllers on 2 cores (README, speed)
    "default": Budget(pop=100, gens=100, note="the paper's scale: 100 generations of 100"),
    "paper": Budget(pop=100, gens=100, note="the paper's scale: 100 generations of 100"),
}


@dataclass
class Progress:
    """Where the study is, for the one line an interruption prints: each search's generations done
    of its total (the searches of a seed run at once)."""

    searches: dict[str, tuple[int, int]] = field(default_factory=dict)
    resumed: set[str] = field(default_factory=set)  # searches continued from a checkpoint (not only asked to)

    def where(self) -> str:
        return ", ".join(f"generation {done} of {total} ({label})" for label, (done, total) in self.searches.items())


def checkpoint_identity(study: str, controller: str, budget_name: str, budget: Budget, scenario: Scenario) -> dict:
    """Everything that decides one controller's search, beside the generations and seed run_checkpointed adds."""
    fields = {k: v for k, v in asdict(scenario).items() if k != "plant"}  # the plant by content, not by path
    names = controller_variables(controller)
    return identity(study=study, budget=budget_name, population=budget.pop,
                    bounds={n: BOUNDS[n] for n in names}, scenario=fields, **plant_identity(scenario.plant))


class SearchBar:
    """One progress bar for a seed's searches (one line, whether they run at once or in turn: bars on
    several lines overwrite each other, and their cursor moves litter a log), each search's
    generations and failed runs in its postfix.

    It opens at the first generation (or resume): a refused checkpoint leaves no bar behind.
    """

    def __init__(self, labels, generations: int, seed: int):
        from tqdm.auto import tqdm

        self.write = tqdm.write
        self._lock = threading.Lock()  # searches at once report from their own threads
        self._done = dict.fromkeys(labels, 0)
        self._failed = dict.fromkeys(labels, 0)
        self._t0 = time.time()
        self._bar = tqdm(total=generations * len(self._done), desc=f"NSGA-II (seed {seed})", unit="gen",
                         dynamic_ncols=True, delay=1e9)

    def show(self, label: str, done: int, failed: int | None = None) -> None:
        with self._lock:
            self._done[label] = done
            if failed is not None:
                self._failed[label] = failed
            self._bar.n = sum(self._done.values())
            self._bar.delay = 0
            self._bar.set_postfix_str(", ".join(f"{k} {d} ({self._failed[k]} failed)" for k, d in self._done.items())
                                      + f", {time.time() - self._t0:.0f} s", refresh=False)
            self._bar.refresh()

    def close(self) -> None:
        self._bar.close()


def optimise(controller: str, budget: Budget, runner, out: Path, seed: int, resume: bool,
             scenario: Scenario | None = None, label: str | None = None, budget_name: str = "",
             progress: Progress | None = None, stop_after: int | None = None,
             bar: SearchBar | None = None) -> ControllerProblem:
    """NSGA-II on one controller; ``label`` names its checkpoint (default: the controller); ``bar``
    is the progress bar it shares with the seed's other searches (default: its own)."""
    from pymoo.algorithms.moo.nsga2 import NSGA2

    label = label or controller
    names = controller_variables(controller)
    lo, hi = zip(*(BOUNDS[n] for n in names))
    scenario = scenario or Scenario(controller=controller)
    problem = ControllerProblem(scenario, names, lo, hi, ("f1", "f2"), runner=runner)
    ident = checkpoint_identity("table2", controller, budget_name, budget, scenario)
    progress = progress or Progress()
    progress.searches[label] = (0, budget.gens)
    own = bar is None
    bar = bar or SearchBar([label], budget.gens, seed)

    def resumed(alg, done):
        progress.searches[label] = (done, budget.gens)
        if stop_after is not None and done >= stop_after and done < budget.gens:
            # already there: stop now (it ran one more generation and said it stopped 'as asked');
            # the other searches go on to their own generation N
            raise StopStudy
        progress.resumed.add(label)
        bar.show(label, done, alg.problem.n_failed)  # the failed runs the checkpoint counted
        bar.write(f"{label}: resumed at generation {done} of {budget.gens}")

    def report(alg, done):
        progress.searches[label] = (done, budget.gens)
        bar.show(label, done, alg.problem.n_failed)
        if stop_after is not None and done >= stop_after and done < budget.gens:
            raise StopStudy

    checkpoint = out / f"checkpoint_{label}.pkl"
    if resume and not checkpoint.exists():
        print(f"{label}: no checkpoint to resume in {out}: starting afresh")
    try:
        alg = run_checkpointed(NSGA2(pop_size=budget.pop), problem, budget.gens, checkpoint,
                               seed=seed, resume=resume, on_generation=report, ident=ident, on_resume=resumed)
    finally:
        if own:
            bar.close()
    return alg.problem


def pick_points(F: np.ndarray) -> dict[str, int]:
    """Indices of the least-f1, least-f2 and compromise points of a front."""
    lo, hi = F.min(axis=0), F.max(axis=0)
    norm = (F - lo) / np.where(hi > lo, hi - lo, 1.0)
    return {"least_f1": int(np.argmin(F[:, 0])), "least_f2": int(np.argmin(F[:, 1])),
            "compromise": int(np.argmin(np.linalg.norm(norm, axis=1)))}


def arsmc_label(reading: str) -> str:
    """File label of an ARSMC-FBL front: the default reading keeps the historic name."""
    return "arsmc-fbl" if reading == "errata" else f"arsmc-fbl-{reading}"


def parse_list(text: str, kind, what: str, allowed=None) -> list:
    """A comma-separated option as a list; ValueError (one line) when empty, unknown or repeated."""
    try:
        items = [kind(t.strip()) for t in text.split(",") if t.strip()]
    except ValueError:
        raise ValueError(f"{what} {text!r}: not a comma-separated list of {kind.__name__}") from None
    if not items:
        raise ValueError(f"{what} is empty")
    if allowed is not None:
        bad = [i for i in items if i not in allowed]
        if bad:
            raise ValueError(f"unknown {what} {bad[0]!r}; choose from {', '.join(allowed)}")
    if len(set(items)) != len(items):
        raise ValueError(f"{what} repeats a value")
    return items


def check_dfjm_plant(plant: Path) -> None:
    """ValueError (one line) unless ``plant`` opens as an FMU with roles the study's closed loop can
    be wired to (ARSMC-FBL at the middle of the bounds, the Eq. 75 push)."""
    from pyco import Plant
    from pyco.master import wire

    names = controller_variables("arsmc-fbl")
    middle = {n: (BOUNDS[n][0] + BOUNDS[n][1]) / 2 for n in names}
    try:
        with Plant(plant) as p:
            wire(p, base_scenario("arsmc-fbl", "errata", None, plant).blocks(middle))
    except Exception as exc:  # noqa: BLE001 -- whatever the file is, one line saying why it will not do
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise ValueError(f"--plant {plant}: not a DFJM plant this study can run ({first})") from None


def base_scenario(controller: str, reading: str, g: float | None, plant: Path = DEFAULT_PLANT) -> Scenario:
    """The study's closed loop; ``g`` set flips gravity in the plant and in the controller's model;
    ``plant`` is the DFJM FMU (another build of it, e.g. with the RK4 solver, docs/solver.md)."""
    if g is None:
        return Scenario(controller=controller, reading=reading, plant=str(plant))
    return Scenario(controller=controller, reading=reading, parameters={"g": g}, model={"g": g}, plant=str(plant))


def tune(budget: Budget, runner, out: Path, seed: int, resume: bool, readings: list[str], g: float | None,
         budget_name: str = "", progress: Progress | None = None, stop_after: int | None = None,
         plant: Path = DEFAULT_PLANT, in_turn: bool = False):
    """NSGA-II fronts of ARSMC-FBL under each reading and of FBL, for one seed.

    The searches run at once, sharing the runner's workers (:func:`pyco.optim.together.run_together`:
    one's pymoo work overlaps the others' runs), unless ``in_turn``; each finds the same either way.
    """
    progress = progress or Progress()
    searches = {arsmc_label(r): ("arsmc-fbl", base_scenario("arsmc-fbl", r, g, plant)) for r in readings}
    searches["fbl"] = ("fbl", base_scenario("fbl", "errata", g, plant))
    for label in searches:  # the interruption line lists them in this order
        progress.searches[label] = (0, budget.gens)
    bar = SearchBar(searches, budget.gens, seed)
    extra = dict(budget_name=budget_name, progress=progress, stop_after=stop_after, bar=bar)
    tasks = [lambda shared, c=c, sc=sc, label=label: optimise(c, budget, shared, out, seed, resume, sc, label, **extra)
             for label, (c, sc) in searches.items()]
    try:
        # --stop-after: each search stops after its own generation N (a stop does not cut the others short)
        done = run_together(tasks, runner, finish_on=(StopStudy,), at_once=not in_turn)
    finally:
        bar.close()
    problems = dict(zip(searches, done))
    fronts = {}
    for c, p in problems.items():
        X, F = p.front()
        df = pd.DataFrame(X, columns=p.variables)
        df.insert(0, "f2", F[:, 1])
        df.insert(0, "f1", F[:, 0])
        fronts[c] = df
        print(f"seed {seed}, {c}: {p.n_evaluated} runs, {p.n_failed} did not finish, front of {len(df)} points")
    return problems, fronts


def write_fronts(where: Path, fronts: dict) -> None:
    """``front_<search>.csv`` of one seed: objectives, then the design variables."""
    where.mkdir(parents=True, exist_ok=True)
    for c, df in fronts.items():
        df.to_csv(where / f"front_{c}.csv", index=False, float_format="%.10g")


def our_points(fronts: dict, readings: list[str]) -> dict[str, tuple[str, str, dict]]:
    """Our A, B, C on each ARSMC-FBL front and D on the FBL front: label -> (controller, reading, design)."""
    ours = {}
    for r in readings:
        fa = fronts[arsmc_label(r)]
        if len(fa):
            idx = pick_points(fa[["f1", "f2"]].to_numpy())
            suffix = "" if r == readings[0] else f", {r}"
            for name, key in (("A", "least_f1"), ("B", "least_f2"), ("C", "compromise")):
                ours[f"{name} (ours{suffix})"] = ("arsmc-fbl", r, fa.iloc[idx[key]][list(DESIGN_VARIABLES)].to_dict())
    ff = fronts["fbl"]
    if len(ff):
        pick = pick_points(ff[["f1", "f2"]].to_numpy())["compromise"]
        ours["D (ours)"] = ("fbl", "errata", ff.iloc[pick][["k1", "k2", "k3", "k4"]].to_dict())
    return ours


def front_statistics(per_seed: dict[int, dict[str, pd.DataFrame]]) -> dict:
    """Per ARSMC-FBL front c against FBL: hypervolumes of both in objectives normalised over the union
    of c's and FBL's fronts of every seed, and the two-way coverage; per seed and mean +/- sd."""
    labels = [c for c in next(iter(per_seed.values())) if c != "fbl"]
    arrays = {s: {c: df[["f1", "f2"]].to_numpy() for c, df in fr.items()} for s, fr in per_seed.items()}
    frames = {c: bounds_of(*[fr[k] for fr in arrays.values() for k in (c, "fbl")]) for c in labels}
    rows = {}
    for s, fr in arrays.items():
        row = {}
        for c in labels:
            ideal, nadir = frames[c]
            row[f"hv {c} (vs fbl)"] = normalised_hypervolume(fr[c], ideal, nadir, HV_MARGIN)
            row[f"hv fbl (vs {c})"] = normalised_hypervolume(fr["fbl"], ideal, nadir, HV_MARGIN)
            row[f"C({c}, fbl)"] = coverage(fr[c], fr["fbl"])
            row[f"C(fbl, {c})"] = coverage(fr["fbl"], fr[c])
            row[f"fbl points strictly dominated by {c}"] = strict_dominated_share(fr[c], fr["fbl"])
        rows[s] = row
    table = pd.DataFrame(rows).T
    sd = table.std(ddof=1) if len(table) > 1 else table.std(ddof=0)
    return {"seeds": list(per_seed), "reference_point_normalised": [1 + HV_MARGIN] * 2,
            "frames": {c: {"ideal": i.tolist(), "nadir": n.tolist()} for c, (i, n) in frames.items()},
            "per_seed": {str(s): r for s, r in rows.items()},
            "mean": table.mean().to_dict(), "sd": sd.to_dict()}


def strict_json(data) -> str:
    """``data`` as strict JSON, indented: a number that is not finite (a measure of an empty front)
    is null, never the NaN that JSON readers refuse."""
    def clean(v):
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [clean(x) for x in v]
        return v

    return json.dumps(clean(data), indent=2, allow_nan=False)


def write_statistics(out: Path, stats: dict) -> None:
    """``statistics.json`` and ``statistics.md``: each measure's n (the seeds with a value: a measure of
    an empty front has none), its mean +/- sd when n > 1 (one seed has no spread to show) and its
    value per seed."""
    (out / "statistics.json").write_text(strict_json(stats) + "\n")
    keys = list(stats["mean"])
    seeds = stats["seeds"]
    many = len(seeds) > 1
    lines = ["| measure | n | " + ("mean +/- sd | " if many else "") + " | ".join(f"seed {s}" for s in seeds) + " |",
             "|---|---:|" + ("---:|" if many else "") + "---:|" * len(seeds)]
    for k in keys:
        values = [stats["per_seed"][str(s)][k] for s in seeds]
        n = sum(1 for v in values if v is not None and math.isfinite(v))
        mean, sd = stats["mean"][k], stats["sd"][k]
        summary = "-" if n == 0 else f"{mean:.4g}" if n == 1 else f"{mean:.4g} +/- {sd:.2g}"
        lines.append(f"| {k} | {n} | " + (f"{summary} | " if many else "")
                     + " | ".join("-" if v is None or not math.isfinite(v) else f"{v:.4g}" for v in values) + " |")
    (out / "statistics.md").write_text(
        "# Table 2 over seeds: normalised hypervolume and coverage\n\n"
        "For each ARSMC-FBL front against FBL's: objectives (f1, f2) scaled to [0, 1] by the ideal and nadir of "
        "the union of both fronts over every seed (" + "; ".join(
            f"{c}: ideal {[float(f'{v:.4g}') for v in fr['ideal']]}, nadir {[float(f'{v:.4g}') for v in fr['nadir']]}"
            for c, fr in stats["frames"].items())
        + f"); hypervolume against ({1 + HV_MARGIN:g}, {1 + HV_MARGIN:g}). "
        "C(A, B) = share of B's front weakly dominated by A's. n = the seeds with a value (a measure of an empty "
        "front has none); the mean +/- sd over them is shown when there are several seeds. The design spaces are "
        "nested (lam = K0 = gamma1 "
        "= 0 is FBL), so C(ARSMC-FBL, FBL) near 1 is what a good optimiser must find, not a discovery.\n\n"
        + "\n".join(lines) + "\n")


# each search's files (every reading's ARSMC-FBL and FBL, the first seed's in OUT, the others' in
# seed_N/): its checkpoint, its front; exact names (a user's front_arsmc-fbl-backup.csv is not one)
SEARCH_FILES = tuple(f"{where}{{kind}}_{label}.{{ext}}" for where in ("", "seed_*/")
                     for label in (*(arsmc_label(r) for r in READINGS), "fbl"))
# every result file a Table 2 study writes, and only those (what a finished re-run may replace or remove)
RESULT_FILES = (*(p.format(kind="front", ext="csv") for p in SEARCH_FILES), "table2.csv", "table2.md",
                "statistics.json", "statistics.md", "hypervolume.json", "manifest.json", "fig7_pareto.png",
                "fig8_control.png", "fig9_theta.png", "fig10_alpha.png", "fig11_theta_dot.png", "fig12_alpha_dot.png")


def main(argv=None) -> int:
    parser = Parser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--budget", choices=list(BUDGETS), default="default")
    parser.add_argument("--workers", type=int, help="local worker processes (default 2; 1: one, still isolated)")
    parser.add_argument("--scheduler", help="Dask scheduler address: evaluate on that cluster instead")
    parser.add_argument("--resume", action="store_true", help="continue from the checkpoints in --out")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "table2")
    parser.add_argument("--seed", type=int, help="the search's seed (default 1)")
    parser.add_argument("--seeds", help="comma-separated seeds (e.g. 1,2,3,4,5); the first one's results are "
                                        "the table's, all enter statistics.md")
    parser.add_argument("--readings", default="errata",
                        help=f"comma-separated ARSMC readings to tune ({', '.join(READINGS)}); the first gives A-C")
    parser.add_argument("--g", type=float, help="gravity of plant and model (9.81: the inverted link; default "
                                                "Table 1's -9.81)")
    parser.add_argument("--generations", type=positive, help="override the budget's number of generations")
    parser.add_argument("--population", type=positive, help="override the budget's population size")
    parser.add_argument("--stop-after", type=positive, metavar="N",
                        help="stop after generation N of each search, as if interrupted (continue with --resume)")
    parser.add_argument("--plant", type=Path, default=DEFAULT_PLANT,
                        help="the DFJM plant FMU (roles from the .toml beside it), e.g. an RK4 build from "
                             "`make fmu SOLVER=rk4:1` (docs/solver.md)")
    parser.add_argument("--in-turn", action="store_true",
                        help="run a seed's searches one after the other, not at once (the same fronts, slower: "
                             "for comparing)")
    args = parser.parse_args(argv)
    if not args.plant.is_file():
        parser.error(f"--plant {args.plant}: no such FMU")
    if args.g is not None and not math.isfinite(args.g):
        parser.error(f"--g must be finite, got {args.g}")
    args.g = table1_g(args.g)
    try:
        args.workers = runner_choice(args.workers, args.scheduler, default=2)
        check_dfjm_plant(args.plant)
    except ValueError as exc:
        parser.error(str(exc))
    budget = BUDGETS[args.budget]
    if args.generations is not None or args.population is not None:
        budget = Budget(pop=args.population or budget.pop, gens=args.generations or budget.gens,
                        note=f"{args.budget} budget with overrides")
    try:
        if args.seeds and args.seed is not None:  # which one would the user mean?
            raise ValueError("give --seed or --seeds, not both (--seeds 1,2,3: the first seed's results are the table's)")
        seeds = parse_list(args.seeds, int, "--seeds") if args.seeds else [1 if args.seed is None else args.seed]
        if any(sd < 0 for sd in seeds):  # numpy's generators take none
            raise ValueError(f"seeds must be 0 or more, got {min(seeds)}")
        readings = parse_list(args.readings, str, "--readings", READINGS)
    except ValueError as exc:
        parser.error(str(exc))
    if args.stop_after is not None and args.stop_after >= budget.gens:
        parser.error(f"--stop-after {args.stop_after}: the searches end after generation {budget.gens} anyway; "
                     f"give fewer than {budget.gens}")
    out = args.out
    try:  # before the session, which removes a fresh study's stale checkpoints
        check_study_directory(out, "table2")
    except OutputPathError as exc:
        parser.error(str(exc))
    progress = Progress()
    return run_session(lambda: run_study(args, budget, out, progress, seeds, readings), script="studies/table2.py",
                       argv=argv, label="table2", what="Table 2 study", out=out, resume=args.resume,
                       # its own searches' checkpoints only (and its other seeds'): a Table 4 study's
                       # checkpoint_samples.pkl in the same directory is not this study's to remove
                       checkpoints=tuple(p.format(kind="checkpoint", ext="pkl") for p in SEARCH_FILES),
                       where=progress.where)


def run_study(args, budget: Budget, out: Path, progress: Progress, seeds: list[int], readings: list[str]) -> int:
    t_start = time.time()
    check_stage(out)  # a folder in the way of the results: refused now, not after the searches
    print(f"Table 2 study, budget {args.budget}: population {budget.pop}, {budget.gens} generations ({budget.note}); "
          f"seeds {seeds}, readings {readings}" + (f", g = {args.g}" if args.g is not None else ""))

    runner = make_runner(args.workers, args.scheduler, isolate=True)
    try:
        per_seed, problems, searched = {}, None, []
        t_tune = time.perf_counter()
        for k, seed in enumerate(seeds):
            where = out if k == 0 else out / f"seed_{seed}"
            where.mkdir(parents=True, exist_ok=True)
            p, fr = tune(budget, runner, where, seed, args.resume, readings, args.g, args.budget, progress,
                         args.stop_after, args.plant, in_turn=args.in_turn)
            per_seed[seed] = fr
            problems = problems or p
            searched += p.values()
        t_tune = time.perf_counter() - t_tune
        fronts = per_seed[seeds[0]]

        # our points A-D, the paper's A-D (under every reading), and u = 0, re-simulated with full data
        ours = our_points(fronts, readings)
        cases = [(label, c, r, v) for label, (c, r, v) in ours.items()]
        for r in readings:
            suffix = "" if r == readings[0] else f", {r}"
            cases += [(f"{n} (paper, re-simulated{suffix})", POINT_CONTROLLER[n], r,
                       {k: v for k, v in PAPER[n].items() if k not in ("f1", "f2")}) for n in PAPER
                      if suffix == "" or POINT_CONTROLLER[n] == "arsmc-fbl"]
        cases.append(("u = 0", "none", "errata", {}))
        specs = [base_scenario(c, r, args.g, args.plant).spec(v, tag=label, keep_data=True)
                 for label, c, r, v in cases]
        results = {r.tag: r for r in run_many(specs, runner, progress=True)}
    finally:
        runner.close()

    speed = tuning_speed(searched, t_tune, args, resumed=bool(progress.resumed))
    # every result goes to out/.pyco-incomplete and then into out at once: a run stopped from here on
    # leaves the earlier run's results whole, never its table beside these fronts
    stage = stage_directory(out)
    for k, seed in enumerate(seeds):
        write_fronts(stage if k == 0 else stage / f"seed_{seed}", per_seed[seed])
    under = made_under(readings, args.g, args.plant)
    columns = write_table(stage, ours, results, readings, under)
    write_figures(stage, fronts, ours, results, readings,
                  note=figure_note(args.budget, budget, seeds, readings, args.g, args.plant))
    stats = front_statistics({s: fr for s, fr in per_seed.items()})
    write_statistics(stage, stats)
    first = stats["per_seed"][str(seeds[0])]
    main_label = arsmc_label(readings[0])
    summary = {"hypervolume_normalised": {k[3:]: v for k, v in first.items() if k.startswith("hv ")},
               "frames": stats["frames"], "reference_point_normalised": [1 + HV_MARGIN] * 2,
               "coverage": {f"C({c}, fbl)": first[f"C({c}, fbl)"] for c in fronts if c != "fbl"}
               | {f"C(fbl, {c})": first[f"C(fbl, {c})"] for c in fronts if c != "fbl"},
               "fbl_front_points_dominated_by_arsmc_front": first[f"fbl points strictly dominated by {main_label}"],
               "budget": args.budget, "population": budget.pop, "generations": budget.gens, "seed": seeds[0],
               "readings": readings, "g": args.g,
               "evaluations": {c: p.n_evaluated for c, p in problems.items()},
               "failed": {c: p.n_failed for c, p in problems.items()},
               "seconds": round(time.time() - t_start, 1), "speed": speed}
    (stage / "hypervolume.json").write_text(strict_json(summary) + "\n")
    write_manifest(stage, "table2", t_start, {"budget": args.budget, "population": budget.pop,
                                            "generations": budget.gens, "seeds": seeds, "readings": readings,
                                            "g": args.g, "workers": args.workers, "speed": speed,
                                            **plant_identity(str(args.plant)), "plant_path": str(args.plant)},
                   staged_for=out, resumed=bool(progress.resumed))
    publish(stage, out, own=RESULT_FILES)
    print_table(out, columns)
    print(under)
    print("normalised hypervolume (ref 5 % beyond the union's nadir): "
          + ", ".join(f"{c} {v:.4g}" for c, v in summary["hypervolume_normalised"].items()))
    for c in fronts:
        if c != "fbl":
            m, sd = stats["mean"], stats["sd"]
            spread = (lambda k: f" +/- {sd[k]:.2f}") if len(seeds) > 1 else (lambda k: "")  # one seed: no sd
            print(f"coverage over n = {len(seeds)} seed{'s' if len(seeds) > 1 else ''}: C({c}, FBL) = "
                  f"{m[f'C({c}, fbl)']:.2f}{spread(f'C({c}, fbl)')}, C(FBL, {c}) = {m[f'C(fbl, {c})']:.2f}"
                  f"{spread(f'C(fbl, {c})')}")
    print("(nested design spaces: lam = K0 = gamma1 = 0 is FBL, so ARSMC-FBL covering FBL is expected)")
    empty = [c for c, df in fronts.items() if not len(df)]
    if empty:
        print(f"no front for {', '.join(empty)}: every run of {'that search' if len(empty) == 1 else 'those searches'} "
              "failed (see the status rows of the table)")
    print(speed["line"])
    print(f"done in {summary['seconds']} s; results in {out}")
    return 0


def _lanes_text(workers: int, lanes: int) -> str:
    if lanes < workers:
        return f"{lanes} cores ({workers} workers)"
    return f"{workers} worker{'s' if workers != 1 else ''}"


def tuning_speed(problems, seconds: float, args, resumed: bool) -> dict:
    """The searches' wall time against their FMU-bound floor, the floor measured here and now.

    The floor is what the searches would take if every step cost only the FMU's own ``fmi2DoStep``
    (:func:`pyco.floor.dostep_floor`, open loop, looped in C, measured in this process after the
    searches) spread perfectly over the workers: steps actually simulated (a run that stopped early
    counts the steps it took) x that cost / workers.
    """
    from pyco.floor import FloorUnavailable, dostep_floor, replay_floor

    step = Scenario().step
    steps = sum(round(m.stop_time / step) for p in problems for m in p.archive_summaries)
    runs = sum(len(p.archive_summaries) for p in problems)
    speed = {"tuning_seconds": round(seconds, 2), "runs": runs, "steps": steps, "workers": args.workers}
    if resumed:
        speed["line"] = "speed: not compared with the FMU floor (a resumed study's wall time covers only part of it)"
        return speed
    if steps == 0:
        speed["line"] = "speed: no steps simulated (every run failed at its start): nothing to compare with the FMU floor"
        return speed
    try:
        # 5 x 50 000 steps (about 0.1 s): a few milliseconds measured the machine's mood, not the FMU
        plant = Plant(args.plant)  # one extraction for both floors
        floor_us = dostep_floor(plant, step, n_steps=50_000, repeats=5) * 1e6
    except FloorUnavailable as exc:
        speed["line"] = f"speed: {exc}"
        return speed
    speed["fmu_c_loop_us"] = round(floor_us, 4)
    closed_us = closed_loop_floor_us(problems, plant)
    speed["fmu_c_loop_closed_us"] = round(closed_us, 4) if math.isfinite(closed_us) else None
    if args.scheduler:
        speed["line"] = (f"speed: {runs} runs, {steps} steps in {seconds:.1f} s on the cluster; fmu_c_loop "
                         f"{floor_us:.3f} us here (no floor: the cluster's cores are not known)")
        return speed
    # spread over the workers that can run at once: more workers than cores share them
    lanes = min(args.workers, os.cpu_count() or 1)
    floor_s = steps * floor_us * 1e-6 / lanes
    closed_s = steps * closed_us * 1e-6 / lanes
    g5 = lambda x: float(f"{x:.5g}")  # noqa: E731 (5 significant digits, whatever the scale)
    speed |= {"floor_seconds": g5(floor_s), "ratio_to_floor": g5(seconds / floor_s)}
    line = (f"speed: the searches took {seconds:.1f} s for {runs} runs ({steps:.3g} steps) = "
            f"{seconds / floor_s:.2f}x their FMU-bound floor of {floor_s:.1f} s ({steps:.3g} steps x "
            f"fmu_c_loop {floor_us:.3f} us measured in this run / {_lanes_text(args.workers, lanes)}), ")
    if math.isfinite(closed_s):
        speed |= {"closed_floor_seconds": g5(closed_s), "ratio_to_closed_floor": g5(seconds / closed_s)}
        line += (f"{seconds / closed_s:.2f}x the floor of their own closed loops ({closed_s:.1f} s: the FMU "
                 f"with {CLOSED_SAMPLE} evaluated designs' inputs replayed costs {closed_us:.3f} us a step)")
    else:
        line += "no closed-loop floor (no evaluated design ran long enough to replay its inputs)"
    speed["line"] = line
    return speed


CLOSED_SAMPLE = 10  # designs per search whose inputs are replayed for the closed-loop floor


def closed_loop_floor_us(problems, plant: Plant, seed: int = 0) -> float:
    """The FMU's own cost per step in the searches' closed loops: ``CLOSED_SAMPLE`` designs drawn
    from each search's evaluations, re-run to record their inputs, those replayed into the FMU in C
    (:func:`pyco.floor.replay_floor`); steps-weighted mean, in us. A chattering control can make
    the FMU's adaptive solver work harder than in the open loop's ``fmu_c_loop``; this measures
    it rather than assuming either way (on the DFJM the two agree within this machine's noise)."""
    from pyco.floor import replay_floor

    rng = np.random.default_rng(seed)
    total_s, total_steps = 0.0, 0
    for p in problems:
        X = np.array(p.archive_X)
        for i in rng.choice(len(X), size=min(CLOSED_SAMPLE, len(X)), replace=False):
            spec = p.scenario.spec(dict(zip(p.variables, map(float, X[i]))), keep_data=True)
            res = run_many([spec], progress=False)[0]
            if len(res.data) < 2 or "u" not in res.data:
                continue
            n = len(res.data) - 1
            total_s += replay_floor(plant, {"u": res.data["u"].to_numpy()}, spec.settings) * n
            total_steps += n
    return total_s / total_steps * 1e6 if total_steps else float("nan")


ROWS = ["f1", "f2", "f1 vs paper", "f2 vs paper", "f2_volts", "f2 integral", "f2 peak", "k1", "k2", "k3", "k4", "lam",
        "K0", "phi0", "gamma1", "gamma2", "settling_time_theta", "settling_time_alpha", "overshoot_theta",
        "overshoot_alpha", "status"]


# table2.md's row names: table2.csv's, with their units (pyco/dfjm/metrics.py: f2 on the command
# beta*u, in rad/s^4, so its integral is in rad/s^3; f2_volts on u, in volts)
ROW_LABELS = {"f1": "f1 [rad·s]", "f2": "f2 [rad/s³ + rad/s⁴] (on βu)", "f2_volts": "f2_volts [V·s + V] (on u)",
              "f2 integral": "f2 integral ∫|βu| dt [rad/s³]", "f2 peak": "f2 peak max|βu| [rad/s⁴]",
              "K0": "K0 [rad/s⁴]", "phi0": "phi0 [rad/s³]", "settling_time_theta": "settling_time_theta [s]",
              "settling_time_alpha": "settling_time_alpha [s]", "overshoot_theta": "overshoot_theta [rad]",
              "overshoot_alpha": "overshoot_alpha [rad]"}
MD_DIGITS = 4  # significant digits in table2.md (table2.csv keeps every digit)


def _effort_parts(result) -> tuple[float, float]:
    """f2 split into its integral and its peak (ERRATA: the peak is most of it for B and C)."""
    if not result.ok:
        return float("nan"), float("nan")
    if "v_cmd" not in result.data:
        return 0.0, 0.0
    c = np.abs(result.data["v_cmd"].to_numpy())
    t = result.data["time"].to_numpy()
    return float(np.sum(c[:-1] * np.diff(t))), float(c.max())


def _column(values: dict | None, result, paper: dict | None) -> dict:
    col = {}
    if values is not None:
        col.update({k: values.get(k) for k in ROWS if k in values})
    if result is not None:
        m = result.summary
        col.update({k: getattr(m, k) for k in ROWS if hasattr(m, k)})
        col["f2 integral"], col["f2 peak"] = _effort_parts(result)
        if m.penalised:  # a run that did not finish has no objectives to show, only its status
            col["f1"] = col["f2"] = col["f2_volts"] = float("nan")
        elif paper is not None:
            col["f1 vs paper"] = col["f1"] / paper["f1"] - 1
            col["f2 vs paper"] = col["f2"] / paper["f2"] - 1
    return col


def made_under(readings: list[str], g: float | None, plant: Path) -> str:
    """What the table's numbers were computed under, in one sentence (for table2.md and the terminal)."""
    gravity = ("Table 1's g = -9.81 (the hanging link)" if g is None else
               f"g = {g:+g} in plant and model ({'the inverted link' if g > 0 else 'not Table 1'}; the paper's "
               "values are for g = -9.81)")
    return (f"Made under the {readings[0]} reading of the phi law (the unmarked columns), {gravity}, "
            f"plant {plant.name}.")


def write_table(out: Path, ours: dict, results: dict, readings: list[str], under: str = "") -> list[str]:
    """``table2.csv`` / ``table2.md``; returns the column labels (for the terminal print). ``under``:
    :func:`made_under`'s sentence, printed at the head of table2.md."""
    columns = {}
    for n in ("A", "B", "C", "D"):
        label = f"{n} (ours)"
        if label in ours:
            columns[label] = _column(ours[label][2], results[label], PAPER[n])
        columns[f"{n} (paper)"] = {k: PAPER[n].get(k) for k in ROWS if k in PAPER[n]}
        label = f"{n} (paper, re-simulated)"
        columns[label] = _column(PAPER[n], results[label], PAPER[n])
    for r in readings[1:]:
        for n in ("A", "B", "C"):
            for label in (f"{n} (ours, {r})", f"{n} (paper, re-simulated, {r})"):
                if label in results:
                    columns[label] = _column(ours[label][2] if label in ours else PAPER[n], results[label], PAPER[n])
    columns["u = 0"] = _column(None, results["u = 0"], None)
    table = pd.DataFrame(columns, index=ROWS)
    table.index.name = "row"
    table.to_csv(out / "table2.csv")
    diverged = [c for c in table.columns if isinstance(table.at["status", c], str) and table.at["status", c] != "ok"]

    head = "| | " + " | ".join(table.columns) + " |"
    sep = "|---|" + "---:|" * len(table.columns)
    body = [f"| {ROW_LABELS.get(r, r)} | " + " | ".join(_fmt(table.at[r, c], r, MD_DIGITS) for c in table.columns)
            + " |" for r in ROWS]
    (out / "table2.md").write_text(
        "# Table 2: optimum points of ARSMC-FBL (A, B, C) and FBL (D)\n\n"
        + (f"{under}\n\n" if under else "") +
        "A = least f1, B = least f2, C = compromise (nearest the utopia point, objectives normalised over "
        "the front) on our ARSMC-FBL front; D = the same compromise on our FBL front. f2 is on beta*u "
        "(y'''' units; 'f2 integral' + 'f2 peak' = f2), f2_volts on the armature voltage. '(paper)' is the "
        "paper's Table 2; '(paper, re-simulated)' is the paper's design run through our pipeline; "
        "'vs paper' is the relative difference to the paper's published value. Settling time: the last time "
        "outside the band 2 % of π/180 rad (3.5e-4 rad); overshoot_alpha is the peak |α|. "
        f"{MD_DIGITS} significant digits (table2.csv has them all). "
        + (f"Did not finish (no objectives shown): {', '.join(diverged)}. " if diverged else "")
        + (f"Columns marked with a reading ({', '.join(readings[1:])}) use that reading of the phi law." if
           readings[1:] else "") + "\n\n" + "\n".join([head, sep, *body]) + "\n")
    return list(table.columns)


def _fmt(v, row: str = "", digits: int = 6) -> str:
    if v is None or (isinstance(v, float) and np.isnan(v)):
        return "-"
    if isinstance(v, str):
        return v
    if row.endswith("vs paper"):
        return f"{v:+.0%}"
    if 10.0 ** digits <= abs(v) < 1e7:  # 11799 as 11800, not 1.18e+04
        return f"{float(f'{v:.{digits}g}'):.0f}"
    return f"{v:.{digits}g}"


def print_table(out: Path, columns: list[str]) -> None:
    """Table 2 in the terminal: the objectives and time measures, one row per point."""
    table = pd.read_csv(out / "table2.csv", index_col=0)
    rows = ["f1", "f1 vs paper", "f2", "f2 vs paper", "f2 peak", "settling_time_theta", "status"]
    width = max(len(c) for c in columns)
    print(f"\nTable 2 (full table: {out / 'table2.md'})")
    names = {"settling_time_theta": "settling θ"}
    print(f"{'':{width}}  " + "  ".join(f"{names.get(r, r):>12.12}" for r in rows))
    for c in columns:
        cells = []
        for r in rows:
            v = table.at[r, c]
            try:
                v = float(v)
            except (TypeError, ValueError):
                pass
            cells.append(f"{_fmt(v, r):>12.12}")
        print(f"{c:{width}}  " + "  ".join(cells))


LETTER_COLOUR = {"A": "C0", "B": "C1", "C": "C2", "D": "C3"}  # one colour per point, ours and the paper's
U0_COLOUR = "0.35"
U0_TEXT = "u = 0 (f2 = 0: off the log axis)"
U0_REACH = 3.0  # u = 0's f1 line is drawn if within this factor of the plotted points' f1 range


def _boxes_overlap(a, b) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def _place_labels(ax, fig, marks, obstacles=(), avoid=(), vlines=()) -> None:
    """Annotate each (x, y, text, colour, bold) where its box overlaps no label placed yet, no artist
    of ``avoid`` (a text already drawn) and as few data points and vertical lines (at the data x of
    ``vlines``) as can be: ``obstacles`` are (x, y) in data coordinates (the fronts, every marker),
    each taken as a small square the size of its marker. Near offsets first; if every near one
    covers something, a farther one with a leader line to the mark."""
    near = [(7, 6), (7, -13), (-9, 6), (-9, -13), (7, 18), (-9, 18), (7, -25), (-9, -25)]
    far = [(dx, dy) for r in (1.0, 1.6, 2.3) for dx, dy in ((22, 22), (-24, 22), (22, -30), (-24, -30), (34, 0),
                                                          (-36, 0), (0, 34), (0, -40))
           for dx, dy in [(round(dx * r), round(dy * r))]]
    ax.figure.canvas.draw()  # fixes the limits, so data -> pixel is final
    to_points = lambda xy: ax.transData.transform(xy) / fig.dpi * 72  # noqa: E731
    bbox = ax.get_window_extent()
    frame = (bbox.x0 / fig.dpi * 72, bbox.y0 / fig.dpi * 72, bbox.x1 / fig.dpi * 72, bbox.y1 / fig.dpi * 72)
    pts = to_points(np.asarray(obstacles, dtype=float).reshape(-1, 2)) if len(obstacles) else np.zeros((0, 2))
    pts = pts[np.isfinite(pts).all(axis=1)]
    r = 4.0  # half a marker, in points
    xs = [to_points((v, 1.0))[0] for v in vlines]  # (log axes: any positive y does)
    placed = []
    for artist in avoid:
        e = artist.get_tightbbox(fig.canvas.get_renderer())  # an inset with its ticks and title
        placed.append((e.x0 / fig.dpi * 72, e.y0 / fig.dpi * 72, e.x1 / fig.dpi * 72, e.y1 / fig.dpi * 72))
    for x, y, text, colour, bold in sorted(marks, key=lambda m: (m[0], m[1])):
        px, py = to_points((x, y))
        w, h = 5.2 * len(text) + 4, 10

        def box_at(dx, dy):
            x0 = px + dx if dx > 0 else px + dx - w if dx < 0 else px - w / 2
            return (x0, py + dy, x0 + w, py + dy + h)

        def cost(box):
            if any(_boxes_overlap(box, b) for b in placed):
                return math.inf
            if box[0] < frame[0] or box[2] > frame[2] or box[1] < frame[1] or box[3] > frame[3]:
                return math.inf  # outside the axes: cut off, or over the legend
            inside = ((pts[:, 0] > box[0] - r) & (pts[:, 0] < box[2] + r) & (pts[:, 1] > box[1] - r)
                      & (pts[:, 1] < box[3] + r))
            return float(inside.sum()) + sum(box[0] - 2 < v < box[2] + 2 for v in xs)

        best = None
        for k, (dx, dy) in enumerate(near + far):
            c = cost(box_at(dx, dy))
            if best is None or c < best[0]:
                best = (c, k, dx, dy)
            if c == 0:
                break
        _, k, dx, dy = best
        box = box_at(dx, dy)
        placed.append(box)
        leader = k >= len(near) or abs(dy) > 13  # a label off its mark's side: a line says whose it is
        ax.annotate(text, (x, y), textcoords="offset points", xytext=(dx, dy), color=colour, fontsize=8,
                    fontweight="bold" if bold else "normal", ha="left" if dx > 0 else "right" if dx < 0 else "center",
                    va="bottom", arrowprops=dict(arrowstyle="-", color=colour, lw=0.6, shrinkA=0, shrinkB=4)
                    if leader else None)


INSET_PLACES = ([0.47, 0.06, 0.5, 0.5], [0.47, 0.40, 0.5, 0.5], [0.06, 0.06, 0.5, 0.5], [0.06, 0.40, 0.5, 0.5])


def _front_zoom(ax, fronts: dict, groups: dict, published: dict, resimulated: dict, u0_f1: float | None,
                points=()):
    """An inset on the fronts alone, so a far point (A' at f1 = 0.3) cannot squash them; every marker
    of the main plot that falls inside its limits is drawn there too (``published``, ``resimulated``:
    point -> (f1, f2)), and u = 0's f1 as the main plot's line. It goes to the corner of
    ``INSET_PLACES`` that hides the fewest of the main plot's ``points`` (data coordinates).
    Returns the inset (None without fronts)."""
    F = [df[["f1", "f2"]].to_numpy() for df in fronts.values() if len(df)]
    if not F:
        return None
    F = np.vstack(F)
    lo, hi = F.min(axis=0), F.max(axis=0)
    xlim, ylim = (lo[0] / 1.08, hi[0] * 1.08), (lo[1] / 1.15, hi[1] * 1.15)
    inside = lambda f1, f2: xlim[0] <= f1 <= xlim[1] and ylim[0] <= f2 <= ylim[1]  # noqa: E731
    ax.figure.canvas.draw()  # final limits: data -> axes fraction
    frac = (ax.transAxes.inverted().transform(ax.transData.transform(np.asarray(points, dtype=float).reshape(-1, 2)))
            if len(points) else np.zeros((0, 2)))

    def hidden(place):
        x0, y0, w, h = place
        pad = 0.02  # the inset's tick labels and title stand outside its frame
        return int(((frac[:, 0] > x0 - 3 * pad) & (frac[:, 0] < x0 + w + pad) & (frac[:, 1] > y0 - 2 * pad)
                    & (frac[:, 1] < y0 + h + 3 * pad)).sum())

    inset = ax.inset_axes(min(INSET_PLACES, key=hidden))  # the first (lower right) of the best
    for c, df in fronts.items():
        if len(df):
            inset.plot(df["f1"], df["f2"], "s" if c == "fbl" else "o", ms=2.5, alpha=0.7)
    if u0_f1 is not None and xlim[0] <= u0_f1 <= xlim[1]:
        inset.axvline(u0_f1, color=U0_COLOUR, ls=":", lw=1.2)
    for (f1, f2), names in groups.items():
        inset.plot(f1, f2, "k*", ms=9)
        inset.annotate(" = ".join(names), (f1, f2), textcoords="offset points", xytext=(5, 4), fontsize=7,
                       fontweight="bold")
    for marks, style, colour, suffix in ((published, "D", "tab:red", " published"),
                                         (resimulated, "x", "tab:purple", "'")):
        for n, (f1, f2) in marks.items():
            if inside(f1, f2):
                inset.plot(f1, f2, style, color=colour, mfc="none", ms=6)
                inset.annotate(f"{n}{suffix}", (f1, f2), textcoords="offset points", xytext=(5, -9), fontsize=7,
                               color=colour)
    inset.set_xscale("log")
    inset.set_yscale("log")
    inset.set_xlim(*xlim)
    inset.set_ylim(*ylim)
    inset.tick_params(labelsize=7, which="both")
    inset.grid(True, which="both", alpha=0.3)
    inset.set_title("the fronts, magnified", fontsize=8)
    return inset


def figure_note(budget_name: str, budget: Budget, seeds: list[int], readings: list[str], g: float | None,
                plant: Path = DEFAULT_PLANT) -> str:
    """What a figure shows was run with, for its title: budget (population x generations), the
    seed its fronts are of, the reading of the phi law and g (and the plant, if not the default)."""
    seed = f"seed {seeds[0]}" + (f" (of seeds {', '.join(map(str, seeds))})" if len(seeds) > 1 else "")
    gravity = ("g = -9.81 (Table 1, the hanging link)" if g is None else
               f"g = {g:+g} in plant and model (the published points: g = -9.81)")
    reading = f"{readings[0]} reading" + (f" (also tuned: {', '.join(readings[1:])})" if readings[1:] else "")
    plant_text = "" if Path(plant).name == DEFAULT_PLANT.name else f", plant {Path(plant).name}"
    return (f"budget {budget_name}: population {budget.pop} x {budget.gens} generations, {seed}, {reading}, "
            f"{gravity}{plant_text}")


def write_figures(out: Path, fronts: dict, ours: dict, results: dict, readings: list[str], note: str = "") -> None:
    """Figs. 7-12; ``note`` is added to every title (what was run: :func:`figure_note`)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10.5, 5.8))
    ax.set_xscale("log")
    ax.set_yscale("log")  # log axes: one far point cannot squash the fronts
    obstacles = []  # every data point a label must not cover
    for c, df in fronts.items():
        if len(df):
            style = "s" if c == "fbl" else "o"
            ax.plot(df["f1"], df["f2"], style, ms=4, alpha=0.7, label=f"{c.upper()} front ({len(df)} points)")
            obstacles += df[["f1", "f2"]].to_numpy().tolist()
    marks = []  # (f1, f2, text, colour, bold)
    groups: dict[tuple, list[str]] = {}
    for label in ours:
        m = results[label].summary
        if not m.penalised:
            text = label[0] if "," not in label else f"{label[0]} ({label.split(', ')[1][:-1]})"
            groups.setdefault((m.f1, m.f2), []).append(text)
    for (f1, f2), names in groups.items():  # one label for points that coincide (e.g. A = C)
        ax.plot(f1, f2, "k*", ms=11)
        marks.append((f1, f2, " = ".join(names), "black", True))
        obstacles.append((f1, f2))
    stopped = []
    published, resimulated = {}, {}
    for n in PAPER:
        res = results[f"{n} (paper, re-simulated)"]
        m = res.summary
        published[n] = (PAPER[n]["f1"], PAPER[n]["f2"])
        ax.plot(*published[n], "D", color="tab:red", mfc="none", ms=8)
        marks.append((*published[n], f"{n} published", "tab:red", False))
        obstacles.append(published[n])
        if m.penalised:
            stopped.append(f"{n}' {m.status} at {res.stop_time:.3g} s")
        else:
            resimulated[n] = (m.f1, m.f2)
            ax.plot(m.f1, m.f2, "x", color="tab:purple", ms=9)
            marks.append((m.f1, m.f2, f"{n}'", "tab:purple", False))
            obstacles.append(resimulated[n])
    # u = 0 has f2 = 0, which a log axis cannot show: its f1 as a line (front points right of it
    # are worse than doing nothing in f1)
    u0, avoid = results.get("u = 0"), []
    u0_f1 = None if u0 is None or u0.summary.penalised else float(u0.summary.f1)
    if u0_f1 is not None:
        worse = ", ".join(f"{c.upper()} {int((df['f1'] > u0_f1).sum())} of {len(df)}" for c, df in fronts.items()
                          if len(df))
        label = (f"u = 0: f1 = {u0_f1:.2g}, f2 = 0 (off the log axis); front points right of it are worse than "
                 f"u = 0 in f1: {worse}")
        xs = [x for x, _ in obstacles if x > 0]
        # u = 0 far beyond every point (the inverted link: f1 = 42) would stretch the axis by decades
        # and squash the fronts: then it is named at the edge instead
        far = bool(xs) and not (min(xs) / U0_REACH <= u0_f1 <= max(xs) * U0_REACH)
        if far:
            ax.plot([], [], ls=":", color=U0_COLOUR, lw=1.4, label=label + " (beyond this plot)")
            right = u0_f1 > max(xs)
            avoid.append(ax.text(0.995 if right else 0.005, 0.99, f"u = 0 at f1 = {u0_f1:.2g} (f2 = 0) "
                                 + ("→" if right else "←"), transform=ax.transAxes, ha="right" if right else "left",
                                 va="top", fontsize=7.5, color=U0_COLOUR))
            u0_f1 = None  # nothing to draw in the inset, nothing for the labels to avoid
        else:
            ax.axvline(u0_f1, color=U0_COLOUR, ls=":", lw=1.4, label=label)
            avoid.append(ax.text(u0_f1, 0.99, U0_TEXT + " ", transform=ax.get_xaxis_transform(), rotation=90,
                                 ha="right", va="top", fontsize=7.5, color=U0_COLOUR))
    # the inset first, where it hides the fewest points; then the labels, clear of it too
    inset = _front_zoom(ax, fronts, groups, published, resimulated, u0_f1, obstacles)
    _place_labels(ax, fig, marks, obstacles, avoid + ([inset] if inset is not None else []),
                  vlines=() if u0_f1 is None else (u0_f1,))
    ax.plot([], [], "D", color="tab:red", mfc="none", label="paper's Table 2 as published")
    ax.plot([], [], "x", color="tab:purple", label="paper's designs re-simulated here (A'..D')")
    ax.plot([], [], "k*", label="our points A-D")
    if stopped:
        ax.text(1.02, 0.0, "not plotted (did not finish):\n" + "\n".join(stopped), transform=ax.transAxes,
                fontsize=8, color="tab:purple", va="bottom")
    ax.set_xlabel("f1 = ∫|θ| dt + ∫|α| dt  [rad·s]   (θ servo angle, α link deflection)")
    ax.set_ylabel("f2 = ∫|βu| dt + max|βu|  (βu in rad/s⁴)")
    ax.grid(True, which="both", alpha=0.3)
    handles, entries = ax.get_legend_handles_labels()
    ax.legend(handles, [textwrap.fill(e, 42) for e in entries], fontsize=8, loc="upper left",
              bbox_to_anchor=(1.01, 1.0), frameon=False)
    fig.suptitle("Fig. 7: Pareto fronts of ARSMC-FBL and FBL" + (f"\n{_wrap(note, 140)}" if note else ""),
                 fontsize=10.5)
    fig.tight_layout()
    fig.savefig(out / "fig7_pareto.png", dpi=130)
    plt.close(fig)

    # our A-D (solid) and the paper's A-D re-simulated (dashed, the same colour per letter), u = 0
    labels, colours, dashed = [], [], []
    for n in "ABCD":
        for label, paper in ((f"{n} (ours)", False), (f"{n} (paper, re-simulated)", True)):
            if label in results and (paper or label in ours):
                labels.append(label)
                colours.append(LETTER_COLOUR[n])
                dashed.append(paper)
    labels.append("u = 0")
    colours.append(U0_COLOUR)
    dashed.append(False)
    runs = [results[label] for label in labels]
    for name, signals, title in (
        ("fig8_control", ["u", "v_cmd"], "Fig. 8: control input (armature voltage u, command βu)"),
        ("fig9_theta", ["theta"], "Fig. 9: servo angle θ"),
        ("fig10_alpha", ["alpha"], "Fig. 10: link deflection α"),
        ("fig11_theta_dot", ["theta_dot"], "Fig. 11: servo angular velocity θ'"),
        ("fig12_alpha_dot", ["alpha_dot"], "Fig. 12: link deflection rate α'"),
    ):
        time_plot(runs, signals, labels, title + ", all 15 s (first 2 s magnified)" + (f"\n{note}" if note else ""),
                  out / f"{name}.png", log_abs=("v_cmd",) if name == "fig8_control" else (), colours=colours,
                  dashed=dashed, legend_title="solid: ours; dashed: the paper's\ndesigns re-simulated here")


def _wrap(text: str, width: int = 110) -> str:
    return "\n".join(textwrap.wrap(text, width))


if __name__ == "__main__":
    sys.exit(main())
