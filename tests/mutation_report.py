"""The mutation report: mutmut's results in mutants/ as a score per module and the surviving mutants.

    python tests/mutation_report.py [--out results/mutation] [--equivalents docs/mutation.md]
                                    [--sample results/mutation/sample.json]

Run by ``make mutation`` after ``mutmut run``, from the repository root. Writes ``report.md`` (a
table per module, then every surviving mutant with its diff) and ``mutants.csv`` (one row per
mutant). Mutants listed as equivalent in ``docs/mutation.md`` (a backquoted mutant name in a table
row under "## Equivalent mutants") are left out of the score and shown with their reason.

The score of a module is (killed + timeout) / (checked mutants - equivalent - skipped): a mutant no
fast test reaches ("no tests") counts as surviving; a partial run scores what it checked.

With ``--sample`` (JSON: module path -> the mutant names drawn at random from it, as ``make
mutation-sample`` draws them) only the drawn mutants are scored, and the whole scope's score is
estimated from them, stratified by module (each module weighted by its number of mutants), with
a 95 % interval (normal approximation of the stratified proportion, finite-population corrected;
a module whose drawn mutants were all killed gets the variance of (k + 0.5) / (n + 1) rather
than none).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import re
import sys
from collections import Counter
from pathlib import Path

# mutmut's exit codes (mutmut/stats.py, version pinned in pyproject.toml's dev extra)
STATUS = {1: "killed", 3: "killed", 0: "survived", 5: "no tests", 33: "no tests", 34: "skipped", 35: "suspicious",
          36: "timeout", 37: "killed", -24: "timeout", 24: "timeout", 152: "timeout", 255: "timeout",
          -11: "segfault", -9: "segfault", None: "not checked", 2: "interrupted"}
KILLED = {"killed", "timeout", "segfault"}  # a mutant that crashes the test process is caught too


def equivalents(path: Path) -> dict[str, str]:
    """Mutant name -> reason, from the table under '## Equivalent mutants'."""
    if not path.exists():
        return {}
    out, inside = {}, False
    for line in path.read_text().splitlines():
        if line.startswith("## "):
            inside = line.strip().lower().startswith("## equivalent mutants")
        elif inside and line.startswith("|"):
            m = re.match(r"\|\s*`([^`]+)`\s*\|\s*(.*?)\s*\|\s*$", line)
            if m:
                out[m.group(1)] = m.group(2)
    return out


def collect(root: Path) -> list[tuple[str, str, str, float]]:
    """(module path, mutant name, status, seconds) for every mutant mutmut recorded."""
    rows = []
    for meta in sorted((root / "mutants").rglob("*.py.meta")):
        data = json.loads(meta.read_text())
        module = str(meta.relative_to(root / "mutants"))[: -len(".meta")]
        durations = data.get("durations_by_key", {})
        for name, code in data.get("exit_code_by_key", {}).items():
            rows.append((module, name, STATUS.get(code, "suspicious"), float(durations.get(name, 0.0))))
    return rows


def diff_of(name: str, module: str) -> str:
    """The changed lines of one mutant (mutmut's own diff, context dropped)."""
    try:
        from mutmut.mutation.diff_apply import get_diff_for_mutant

        diff = get_diff_for_mutant(name, path=module)
    except Exception as exc:  # a report without one diff beats no report
        return f"(no diff: {exc})"
    return "\n".join(ln for ln in diff.splitlines()
                     if ln[:1] in "+-" and not ln.startswith(("+++", "---")))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("results/mutation"))
    parser.add_argument("--equivalents", type=Path, default=Path("docs/mutation.md"))
    parser.add_argument("--sample", type=Path, help="score only these mutants (JSON: module -> names) and "
                                                    "estimate the whole scope's score from them")
    args = parser.parse_args(argv)
    root = Path.cwd()
    rows = collect(root)
    if not rows:
        print("mutation report: no results in mutants/; run `make mutation` first", file=sys.stderr)
        return 2
    sizes = Counter(module for module, *_ in rows)  # every mutant of the scope, drawn or not
    sample = None
    if args.sample is not None:
        try:
            drawn = json.loads(args.sample.read_text())
            sample = {n for names in drawn.values() for n in names}
            if not all(isinstance(n, str) for n in sample):
                raise ValueError("expected module -> list of mutant names")
        except (OSError, ValueError, AttributeError, TypeError) as exc:
            print(f"mutation report: --sample {args.sample}: {exc}", file=sys.stderr)
            return 2
        missing = sample - {n for _, n, _, _ in rows}
        if missing:
            print(f"mutation report: --sample names {len(missing)} mutants this run does not have "
                  f"(e.g. {sorted(missing)[0]}): the code changed since the sample was drawn", file=sys.stderr)
            return 2
        rows = [r for r in rows if r[1] in sample]
    equiv = equivalents(args.equivalents)
    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / "mutants.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["module", "mutant", "status", "equivalent", "seconds"])
        for module, name, status, sec in rows:
            w.writerow([module, name, status, equiv.get(name, ""), f"{sec:.3f}"])

    by_module: dict[str, Counter] = {}
    for module, name, status, _ in rows:
        c = by_module.setdefault(module, Counter())
        c["mutants"] += 1
        if name in equiv and status not in KILLED:
            c["equivalent"] += 1
        else:
            c[status] += 1
    lines = ["# Mutation report", "",
             "mutmut over the core (`make mutation`); score = (killed + timeout) / (mutants - not checked - equivalent - skipped).",
             "A partial run scores the mutants it checked; 'not checked' says how many it did not reach.",
             "", "| module | mutants | killed | timeout | survived | no tests | equivalent | other | not checked | score |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    total = Counter()
    for module, c in sorted(by_module.items()):
        total.update(c)
        lines.append(_row(module, c))
    lines.append(_row("**all**", total))
    if sample is not None:
        est, half, covered = stratified_score(by_module, sizes)
        left = sorted(set(sizes) - set(covered))
        share = sum(sizes[m] for m in covered)
        if covered:
            estimate = (f"**Estimated score** of the {share} mutants of the modules with checked mutants in the "
                        f"sample (of the scope's {sum(sizes.values())}): **{est:.1%}**, 95 % interval "
                        f"{max(0.0, est - half):.1%} to {min(1.0, est + half):.1%} (stratified by module, each "
                        "weighted by its number of mutants).")
        else:
            estimate = "**No estimate**: no drawn mutant has been checked yet."
        lines += ["", estimate + (f" Not covered (no checked drawn mutant that is not equivalent): {', '.join(left)}."
                                  if left and covered else "")]
        unreached = sum(c["not checked"] for c in by_module.values())
        if unreached:
            lines += ["", f"**If every one of the {unreached} drawn mutants not checked had survived**, the same "
                          f"estimate over every module would be **{worst_case_score(by_module, sizes):.1%}** (a floor "
                          "for what the unreached can do, not an interval)."]
    survivors = [(m, n, s) for m, n, s, _ in rows
                 if s not in KILLED and s not in ("skipped", "not checked") and n not in equiv]
    lines += ["", f"## Surviving mutants ({len(survivors)})", ""]
    for module, name, status in survivors:
        lines += [f"### `{name}` ({status})", "", "```diff", diff_of(name, module), "```", ""]
    eq = [(m, n) for m, n, s, _ in rows if n in equiv and s not in KILLED]
    if eq:
        lines += [f"## Equivalent mutants ({len(eq)}, from {args.equivalents})", ""]
        lines += [f"- `{n}`: {equiv[n]}" for _, n in eq]
    stale = sorted(set(equiv) - {n for _, n, _, _ in rows})
    if stale:
        lines += ["", "Listed as equivalent but not among this run's mutants (renumbered? update the list): "
                  + ", ".join(f"`{n}`" for n in stale)]
    (args.out / "report.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines[4: 6 + len(by_module) + 1]))
    if sample is not None:
        print(next(ln for ln in lines if ln.startswith(("**Estimated", "**No estimate"))))
        print(next((ln for ln in lines if ln.startswith("**If every")), ""))
    print(f"report: {args.out / 'report.md'}; {len(survivors)} surviving mutants")
    return 0


def stratified_score(by_module: dict[str, Counter], sizes: Counter) -> tuple[float, float, list[str]]:
    """The score estimated from per-module random samples, the half-width of its 95 % interval, and the
    modules it covers (those with at least one checked, non-equivalent drawn mutant).

    Module m has ``sizes[m]`` mutants; of its ``n`` checked (drawn) ones ``e`` are equivalent and
    ``k`` killed. Its share of non-equivalent mutants is estimated as ``N (n - e) / n``, its score as
    ``k / (n - e)``; the scope's score is the weighted mean of the module scores.
    """
    strata, covered = [], []
    for module, c in by_module.items():
        n = c["mutants"] - c["not checked"] - c["skipped"]
        live = n - c["equivalent"]
        if live <= 0:
            continue
        k = c["killed"] + c["segfault"] + c["timeout"]
        strata.append((sizes[module] * live / n, k, live, sizes[module], n))
        covered.append(module)
    if not strata:
        return math.nan, math.nan, []
    weight = sum(w for w, *_ in strata)
    est = sum(w * k / live for w, k, live, _, _ in strata) / weight
    var = 0.0
    for w, k, live, size, n in strata:
        p = k / live if 0 < k < live else (k + 0.5) / (live + 1)
        var += (w / weight) ** 2 * p * (1 - p) / live * max(0.0, 1 - n / size)
    return est, 1.96 * math.sqrt(var), covered


def worst_case_score(by_module: dict[str, Counter], sizes: Counter) -> float:
    """:func:`stratified_score`'s estimate with every drawn mutant not checked counted as surviving."""
    num = den = 0.0
    for module, c in by_module.items():
        n = c["mutants"] - c["skipped"]
        live = n - c["equivalent"]
        if live <= 0:
            continue
        w = sizes[module] * live / n
        num += w * (c["killed"] + c["segfault"] + c["timeout"]) / live
        den += w
    return num / den if den else math.nan


def _row(module: str, c: Counter) -> str:
    killed = c["killed"] + c["segfault"]
    other = c["suspicious"] + c["interrupted"]
    denominator = c["mutants"] - c["not checked"] - c["equivalent"] - c["skipped"]
    score = f"{(killed + c['timeout']) / denominator:.1%}" if denominator else "-"
    return (f"| {module} | {c['mutants']} | {killed} | {c['timeout']} | {c['survived']} | {c['no tests']} | "
            f"{c['equivalent']} | {other} | {c['not checked']} | {score} |")


if __name__ == "__main__":
    sys.exit(main())
