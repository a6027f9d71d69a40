"""``pyco tune``'s engine: a checked study, searched with a pymoo algorithm, then reported.

The search is :func:`pyco.optim.run_checkpointed` on :func:`pyco.tune.problem.make_problem`: the
same engine the DFJM's Table 2 study runs on. A checkpoint is written at most every 5 s, at the end and at an
interruption between generations (``DIR/checkpoint.pkl``); ``resume`` continues from it. Then the picked points and the open loop
are re-simulated with their time series for the report (:mod:`pyco.tune.report`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from ..optim import ControllerProblem, run_checkpointed
from ..optim.checkpoint import file_digest, plant_identity
from ..result import Result
from ..runners import make_runner, run_many
from .front import evaluations_table, front_table, pick_points
from .problem import TuneScenario, make_problem, make_scenario
from .study import Budget, Study

__all__ = ["TuneOutcome", "tune", "study_identity", "make_algorithm"]


@dataclass
class TuneOutcome:
    """What a study produced (the files are written by :func:`pyco.tune.report.write_report`)."""

    study: Study
    budget: Budget
    scenario: TuneScenario
    problem: ControllerProblem
    evaluations: pd.DataFrame
    front: pd.DataFrame
    picks: dict[str, int]
    runs: dict[str, Result] = field(default_factory=dict)  # re-simulated picks and the open loop
    seconds: float = 0.0
    generations_done: int = 0


class _Stop(Exception):
    """Raised after the checkpoint of the generation a search was asked to stop after."""


def make_algorithm(study: Study, budget: Budget):
    """The pymoo algorithm the study names, sized by the budget."""
    # (pymoo's GA is not wired in: its selection holds a closure, so its state cannot be checkpointed)
    if study.optimiser.algorithm == "de":
        from pymoo.algorithms.soo.nonconvex.de import DE

        return DE(pop_size=budget.population)
    if study.optimiser.algorithm == "pso":
        from pymoo.algorithms.soo.nonconvex.pso import PSO

        return PSO(pop_size=budget.population)
    from pymoo.algorithms.moo.nsga2 import NSGA2

    return NSGA2(pop_size=budget.population)


def study_identity(study: Study, budget: Budget) -> dict:
    """What a checkpoint belongs to, as plain data (a refused resume names the innermost key that
    differs): the resolved study, the population, the plant (its FMU's and role file's bytes,
    :func:`pyco.optim.checkpoint.plant_identity`) and a user block's module file.

    The numbers of generations are left out (resuming a search to run it longer is the same search),
    and so are the study file's and the FMU's paths (the study's folder moved is the same study). A user block's
    module is taken by its file's bytes only: a module it imports in turn is not followed.
    """
    d = study.as_dict()
    d.pop("path", None)
    d["plant"].pop("fmu", None)  # where the folder is; the FMU itself is in plant_identity (name, GUID, bytes)
    d["optimiser"].pop("generations")
    d["optimiser"]["smoke"] = d["optimiser"]["smoke"][0]
    ident = {"study": d, "population": budget.population, **plant_identity(study.plant.fmu)}
    source = _block_source(study)
    if source is not None:
        ident["controller_module"] = {"file": source.name, "sha256": file_digest(source)}
    return ident


def _block_source(study: Study) -> Path | None:
    """The file of a user block's module (None for pyco's own controllers, or a module without one)."""
    import inspect
    import sys

    from .controllers import BUILTIN, load_block_class

    kind = study.controller.kind
    if kind in BUILTIN:
        return None
    cls = load_block_class(kind, str(study.path.parent))
    try:
        where = inspect.getsourcefile(sys.modules[cls.__module__])
    except (TypeError, KeyError):  # a built-in or compiled module: nothing to hash
        return None
    return Path(where) if where else None


def _checkpoint_kwargs(study: Study, budget: Budget) -> dict:
    """``ident=``: what the checkpoint belongs to."""
    from ..optim import checkpoint

    return {"ident": checkpoint.identity(tune_study=study_identity(study, budget), budget=budget.name)}


def tune(study: Study, budget: Budget, out: Path, resume: bool = False, workers: int = 1,
         scheduler: str | None = None, progress: bool = True, stop_after: int | None = None) -> TuneOutcome | None:
    """Search the study's design space and re-simulate its picked points.

    Parameters
    ----------
    study:
        A checked study (:func:`pyco.tune.study.load_study`).
    budget:
        Population and generations.
    out:
        Output folder (the checkpoint goes there).
    resume:
        Continue from ``out/checkpoint.pkl`` if it is there.
    workers:
        Local worker processes (1: this process).
    scheduler:
        A Dask scheduler address: evaluate there instead.
    progress:
        Show a progress bar over generations.
    stop_after:
        Stop after this many generations (checkpointed; ``resume`` continues) and return ``None``.
    """
    from tqdm.auto import tqdm

    out.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    kwargs = _checkpoint_kwargs(study, budget)
    if resume:  # a checkpoint of other settings refused now, in one line, before a progress bar is drawn
        from ..optim.checkpoint import load_checkpoint, run_identity

        load_checkpoint(out / "checkpoint.pkl", run_identity(kwargs["ident"], budget.generations, study.optimiser.seed),
                        ignore=("generations",))
    scenario = make_scenario(study)
    runner = make_runner(workers, scheduler, isolate=True)  # a crashing or hanging FMU fails its run, not the study
    try:
        problem = make_problem(study, runner, scenario)
        bar = tqdm(total=budget.generations, desc=f"tune {study.path.stem}", unit="gen", dynamic_ncols=True, leave=False,
                   disable=not progress)

        def report(alg, done):
            p = alg.problem
            bar.n = done
            bar.set_postfix(runs=p.n_evaluated, failed=p.n_failed)
            bar.refresh()
            if stop_after is not None and done >= stop_after and done < budget.generations:
                raise _Stop  # the checkpoint of this generation is already written

        try:
            alg = run_checkpointed(make_algorithm(study, budget), problem, budget.generations, out / "checkpoint.pkl",
                                   seed=study.optimiser.seed, resume=resume, on_generation=report,
                                   **kwargs)
        except _Stop:
            return None
        finally:
            bar.close()
        problem = alg.problem  # a resumed search carries its whole archive
        evaluations = evaluations_table(problem, scenario)
        front = front_table(problem, scenario)
        picks = pick_points(front, study.objectives)
        specs = [scenario.run_spec({v: float(front.at[i, v]) for v in scenario.variables}, tag=name)
                 for name, i in picks.items()]
        specs.append(scenario.open_loop_spec())
        runs = {r.tag: r for r in run_many(specs, runner, progress=False)}
    finally:
        runner.close()
    return TuneOutcome(study=study, budget=budget, scenario=scenario, problem=problem, evaluations=evaluations,
                       front=front, picks=picks, runs=runs, seconds=time.time() - t0)
