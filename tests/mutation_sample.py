"""Draw a seeded random sample of mutmut's mutants, a fixed share of every module (``make mutation-sample``).

    python tests/mutation_sample.py [--fraction 0.10] [--minimum 8] [--cap N] [--seed 20261215] [--out results/mutation]

Run from the repository root after mutmut has generated ``mutants/`` (any ``mutmut run`` does).
Writes ``sample.json`` (module -> the drawn mutant names; ``tests/mutation_report.py --sample``
scores them and estimates the whole scope's score) and ``sample.txt`` (the drawn mutants mutmut
has not checked yet, one per line, for ``mutmut run``). A full run of the scope takes hours here;
a sample of a tenth, drawn per module so that every module is represented in proportion, gives
the score with a 95 % interval of a few points (docs/mutation.md has the measured one).
"""

from __future__ import annotations

import argparse
import json
import math
import random
import sys
from pathlib import Path

from mutation_report import STATUS


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--fraction", type=float, default=0.10, help="share of each module's mutants to draw")
    parser.add_argument("--minimum", type=int, default=8, help="at least this many per module (or all it has)")
    parser.add_argument("--cap", type=int, default=None,
                        help="at most this many per module: the first of its draw, still a random sample (for the "
                             "modules whose mutants run most of the suite each)")
    parser.add_argument("--seed", type=int, default=20261215)
    parser.add_argument("--out", type=Path, default=Path("results/mutation"))
    args = parser.parse_args(argv)
    if not 0 < args.fraction <= 1:
        parser.error(f"--fraction must be in (0, 1], got {args.fraction}")
    if args.cap is not None and args.cap < 1:
        parser.error(f"--cap must be at least 1, got {args.cap}")
    metas = sorted(Path("mutants").rglob("*.py.meta"))
    if not metas:
        print("mutation sample: no mutants/ here; generate them with a `mutmut run` first", file=sys.stderr)
        return 2
    rng = random.Random(args.seed)
    sample, to_run = {}, []
    for meta in metas:
        try:
            codes = json.loads(meta.read_text()).get("exit_code_by_key", {})
        except (OSError, ValueError, AttributeError) as exc:
            print(f"mutation sample: {meta} cannot be read ({exc}); regenerate mutants/ with a `mutmut run`",
                  file=sys.stderr)
            return 2
        names = sorted(codes)
        if not names:
            continue
        drawn = rng.sample(names, min(len(names), max(args.minimum, math.ceil(args.fraction * len(names)))))
        if args.cap is not None:
            drawn = drawn[: args.cap]  # rng.sample's order is random: a prefix is a random sample too
        sample[str(meta.relative_to("mutants"))[: -len(".meta")]] = drawn
        # not checked yet, or a timeout (re-checked: one measured on a loaded machine may be load, not a hang)
        to_run += [n for n in drawn if codes[n] is None or STATUS.get(codes[n]) == "timeout"]
    try:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "sample.json").write_text(json.dumps(sample, indent=1) + "\n")
        (args.out / "sample.txt").write_text("".join(f"{n}\n" for n in to_run))
    except OSError as exc:
        print(f"mutation sample: cannot write to {args.out}: {exc}", file=sys.stderr)
        return 1
    total = sum(len(v) for v in sample.values())
    print(f"mutation sample: {total} mutants drawn from {len(sample)} modules (seed {args.seed}); {len(to_run)} to run "
          f"({args.out / 'sample.json'}, {args.out / 'sample.txt'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
