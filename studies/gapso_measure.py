"""Measurement behind keeping pyco's GA-PSO: against pymoo's GA then PSO through ask/tell.

    python studies/gapso_measure.py [--seeds 20]

Both hybrids get the Table 4 budget (population 20, 15 GA generations, then 15 PSO iterations on the
GA's final population, 620 evaluations) on 9-dimensional Rastrigin and Rosenbrock in the unit cube
scaled like the ARSMC-FBL bounds; the table gives the median and the 90th percentile of the best
value over the seeds. pymoo's PSO starts from the GA's evaluated population (``sampling=`` that
population), so neither hybrid spends evaluations on the hand-over.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pyco.arguments import Parser  # noqa: E402
from pyco.optim.gapso import minimise_gapso  # noqa: E402

LO, HI = np.zeros(9), np.ones(9)


def rastrigin(X):
    Z = 10.24 * X - 5.12
    return 10 * Z.shape[1] + np.sum(Z * Z - 10 * np.cos(2 * np.pi * Z), axis=1)


def rosenbrock(X):
    Z = 4 * X - 2
    return np.sum(100 * (Z[:, 1:] - Z[:, :-1] ** 2) ** 2 + (1 - Z[:, :-1]) ** 2, axis=1)


def pymoo_gapso(f, seed: int, pop: int = 20, ga_gens: int = 15, pso_iters: int = 15) -> float:
    from pymoo.algorithms.soo.nonconvex.ga import GA
    from pymoo.algorithms.soo.nonconvex.pso import PSO
    from pymoo.core.evaluator import Evaluator
    from pymoo.core.problem import Problem
    from pymoo.problems.static import StaticProblem

    problem = Problem(n_var=9, n_obj=1, xl=LO, xu=HI)

    def run(alg, n_gen):
        alg.setup(problem, termination=("n_gen", n_gen), seed=seed, verbose=False)
        while alg.has_next():
            infills = alg.ask()
            Evaluator().eval(StaticProblem(problem, F=f(infills.get("X"))[:, None]), infills)
            alg.tell(infills=infills)
        return alg

    ga = run(GA(pop_size=pop, eliminate_duplicates=True), 1 + ga_gens)
    pso = run(PSO(pop_size=pop, sampling=ga.pop), pso_iters + 1)
    return float(min(ga.opt.get("F").min(), pso.opt.get("F").min()))


def main(argv=None) -> int:
    parser = Parser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=20)
    args = parser.parse_args(argv)
    print("| function | hybrid | median best | 90th percentile best |\n|---|---|---:|---:|")
    for name, f in (("Rastrigin 9-D", rastrigin), ("Rosenbrock 9-D", rosenbrock)):
        ours = [minimise_gapso(f, LO, HI, pop=20, ga_generations=15, pso_iterations=15, seed=s)[1]
                for s in range(args.seeds)]
        theirs = [pymoo_gapso(f, s) for s in range(args.seeds)]
        for label, v in (("pyco GAPSO", ours), ("pymoo GA -> PSO", theirs)):
            print(f"| {name} | {label} | {np.median(v):.4g} | {np.percentile(v, 90):.4g} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
