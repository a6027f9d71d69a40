"""Where one generation of the Table 2 search spends its time, measured on the study's own path.

    python studies/generation_cost.py [--controller arsmc-fbl|fbl] [--generations 30] [--population 100]
                                      [--workers 2]
    python studies/generation_cost.py --together [--rounds 3] [--generations 20] [--population 100]

NSGA-II on the Table 2 scenario through a ``ProcessRunner``, exactly as ``studies/table2.py``
evaluates it (one ``runner.run`` per generation, chunks from ``worker_chunks``), after one warm-up
generation (workers started, loops compiled). Per generation it separates:

* the main process outside ``runner.run`` (pymoo's ranking and mating, building the specs);
* the batches in each worker (the sum of its runs' ``wall_time``: the batch from setting up its
  FMU instances to the last step, FMU included), for the slower and the faster worker;
* the rest of ``runner.run`` beyond the slower worker's batches: stacking the blocks, building each
  result's DataFrame, the metrics, pickling both ways, the main process cutting the population
  into chunks, and waiting for the slower worker at the end of the generation.

With ``--together``: ARSMC-FBL's and FBL's searches, ``--generations`` each on one runner, one after
the other and then at once (:func:`pyco.optim.together.run_together`, as ``studies/table2.py`` runs
them unless ``--in-turn``), alternating for ``--rounds``; ms per generation of each way, and whether
both ways found the same populations (they must).

Printed, not written: it explains the speed line of ``make study-table2``, it is not a result.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "studies"))

from pyco.arguments import Parser  # noqa: E402
from pyco.optim import ControllerProblem  # noqa: E402
from pyco.optim.session import positive  # noqa: E402
from pyco.runners import ProcessRunner  # noqa: E402
from pyco.runners.base import DEFAULT_BATCH, worker_chunks  # noqa: E402
from pyco.dfjm.scenario import Scenario, controller_variables  # noqa: E402
from table2 import BOUNDS  # noqa: E402


def _nsga2(controller: str, runner, population: int):
    """Table 2's NSGA-II on ``controller`` through ``runner``, set up (seed 1), no generation run yet."""
    from pymoo.algorithms.moo.nsga2 import NSGA2

    names = controller_variables(controller)
    lo, hi = zip(*(BOUNDS[n] for n in names))
    problem = ControllerProblem(Scenario(controller=controller), names, lo, hi, ("f1", "f2"), runner=runner)
    algorithm = NSGA2(pop_size=population)
    algorithm.setup(problem, termination=("n_gen", 10**9), seed=1, verbose=False)
    return algorithm


def measure(controller: str, generations: int, population: int, workers: int) -> dict[str, float]:
    """Seconds per generation of each part (see the module docstring)."""
    # per generation: runner.run, the slower and the faster worker's loops, and this wrapper's own
    # attribution afterwards (the chunks computed again: not the study's time, taken off below)
    log: list[tuple[float, float, float, float]] = []
    with ProcessRunner(workers=workers) as runner:
        run = runner.run

        def timed(specs, progress=None):
            t0 = time.perf_counter()
            results = run(specs, progress)
            t1 = time.perf_counter()
            loops = [sum(results[i].wall_time for i in chunk)
                     for chunk in worker_chunks(specs, runner.batch_size, runner.n_workers)]
            log.append((t1 - t0, max(loops), min(loops), time.perf_counter() - t1))
            return results

        runner.run = timed
        algorithm = _nsga2(controller, runner, population)
        algorithm.next()  # warm-up: workers started, the lockstep loop compiled in each
        log.clear()
        t0 = time.perf_counter()
        for _ in range(generations):
            algorithm.next()
        total = time.perf_counter() - t0 - sum(g[3] for g in log)
    inside = sum(g[0] for g in log)
    slow, fast = sum(g[1] for g in log), sum(g[2] for g in log)
    return {"generation": total / generations, "main_outside_runner": (total - inside) / generations,
            "slower_worker_loops": slow / generations, "faster_worker_loops": fast / generations,
            "runner_beyond_loops": (inside - slow) / generations}


def _search(controller: str, runner, generations: int, population: int):
    """The objectives of the population after ``generations`` generations."""
    algorithm = _nsga2(controller, runner, population)
    for _ in range(generations):
        algorithm.next()
    return algorithm.pop.get("F")


def _cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process (Linux ``/proc``; NaN elsewhere)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return float("nan")
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def compare_together(rounds: int, generations: int, population: int, workers: int) -> int:
    """ms per generation of the two searches in turn and at once, alternating, with where the CPU
    went (main process, workers, idle); 1 if the two ways disagree."""
    import numpy as np

    from pyco.optim.together import run_together

    controllers = ("arsmc-fbl", "fbl")
    times: dict[str, list[float]] = {"in turn": [], "together": []}
    cpu: dict[str, list[tuple[float, float]]] = {"in turn": [], "together": []}  # (main, workers) per generation
    found: dict[str, list] = {}
    with ProcessRunner(workers=workers) as runner:
        for c in controllers:  # warm-up: workers started, both loops compiled or loaded
            _search(c, runner, 1, 2 * workers)
        pids = [w.process.pid for w in runner._workers]
        for _ in range(rounds):
            for way in times:
                gens = len(controllers) * generations
                w0, m0, t0 = sum(map(_cpu_seconds, pids)), time.process_time(), time.perf_counter()
                if way == "in turn":
                    pops = [_search(c, runner, generations, population) for c in controllers]
                else:
                    pops = run_together([lambda r, c=c: _search(c, r, generations, population) for c in controllers],
                                        runner)
                times[way].append((time.perf_counter() - t0) / gens)
                cpu[way].append(((time.process_time() - m0) / gens, (sum(map(_cpu_seconds, pids)) - w0) / gens))
                found.setdefault(way, pops)
        if [w.process.pid for w in runner._workers] != pids:
            print("  (a worker was replaced: its CPU time is missing from the split below)")
    same = all(np.array_equal(a, b) for a, b in zip(found["in turn"], found["together"]))
    print(f"ARSMC-FBL and FBL, population {population}, {generations} generations each, {workers} workers, "
          f"{rounds} alternating rounds: ms per generation")
    for way, ts in times.items():
        print(f"  {way:<9} " + "  ".join(f"{t * 1e3:6.1f}" for t in ts) + f"   median {np.median(ts) * 1e3:6.1f}")
    print(f"  CPU per generation, medians (the {workers} cores offer {workers} x the wall time):")
    for way, parts in cpu.items():
        main_ms, workers_ms = (np.median([p[k] for p in parts]) * 1e3 for k in (0, 1))
        idle = workers * np.median(times[way]) * 1e3 - main_ms - workers_ms
        print(f"  {way:<9} main process {main_ms:5.1f} ms, workers {workers_ms:5.1f} ms, cores idle {idle:5.1f} ms")
    print(f"  the same populations both ways: {'yes' if same else 'NO'}")
    return 0 if same else 1


def main(argv=None) -> int:
    parser = Parser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--controller", choices=["arsmc-fbl", "fbl"], default="arsmc-fbl")
    parser.add_argument("--generations", type=positive, default=30)
    parser.add_argument("--population", type=positive, default=100)
    parser.add_argument("--workers", type=positive, default=2)
    parser.add_argument("--together", action="store_true",
                        help="compare both controllers' searches one after the other and at once")
    parser.add_argument("--rounds", type=positive, default=3, help="with --together: alternating repeats")
    args = parser.parse_args(argv)
    if args.together:
        return compare_together(args.rounds, args.generations, args.population, args.workers)
    if args.population > DEFAULT_BATCH * args.workers:
        # then a worker runs several chunks a generation and "the slower worker" is not one chunk
        parser.error(f"--population {args.population} is more than {DEFAULT_BATCH} runs per worker: "
                     "the split assumes one chunk per worker")
    parts = measure(args.controller, args.generations, args.population, args.workers)
    gen = parts["generation"]
    print(f"{args.controller}, population {args.population}, {args.workers} workers, {args.generations} generations "
          f"after a warm-up: {gen * 1e3:.0f} ms per generation")
    labels = {"main_outside_runner": "main process outside runner.run (pymoo, specs)",
              "slower_worker_loops": "the slower worker's batches (instances set up, every step, FMU included)",
              "runner_beyond_loops": "runner.run beyond them (results, metrics, pickling, chunks)"}
    for key, label in labels.items():
        print(f"  {label:<75} {parts[key] * 1e3:6.1f} ms  {parts[key] / gen:5.1%}")
    print(f"  (the faster worker's batches: {parts['faster_worker_loops'] * 1e3:.1f} ms; it then waits "
          f"{(parts['slower_worker_loops'] - parts['faster_worker_loops']) * 1e3:.1f} ms for the slower one)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
