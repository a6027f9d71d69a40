"""The files of a finished study: tables, figures, ``report.md`` and ``study.json``.

In the output folder:

* ``front.csv``: the non-dominated finished designs (design variables, then objectives);
* ``evaluations.csv``: every run with its measures and status;
* ``picked.csv``: the picked points (least of each objective, the knee) with every measure;
* ``front.png``: the front in objective space, picked points marked;
* ``response.png``: the measured output of the picked points and of the open loop against the
  reference, and their control signals (axis units from the model description);
* ``report.md``: the study in words, the tables and the figures;
* ``study.json``: the resolved study, the seed, the budget, pyco's version, the plant FMU's GUID
  and SHA-256, and the counts.
"""

from __future__ import annotations

import json
import math
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import numpy as np
import pandas as pd

from ..metrics import MEASURES
from ..optim.checkpoint import file_digest
from .run import TuneOutcome, study_identity

__all__ = ["write_report", "pyco_version"]

CSV_FORMAT = "%.17g"  # every digit: the CSVs hold the values the optimiser saw


def pyco_version() -> str:
    try:
        return version("pyco")
    except PackageNotFoundError:  # running from a source tree without installing
        return "unknown"


def _units(outcome: TuneOutcome) -> dict[str, str]:
    from ..plant import Plant

    units = {}
    with Plant(outcome.study.plant.fmu, interface=outcome.study.plant.interface) as plant:
        for role in (*plant.roles.outputs, *plant.roles.inputs):
            u = plant.variable(role).unit
            if u:
                units[role] = u
    return units


def measure_unit(measure: str, y: str | None, u: str | None) -> str:
    """The unit of a measure from the output's and the control's units (``None``: unknown)."""
    y, u = y or "?", u or "?"
    return {"iae": f"{y}·s", "ise": f"{y}²·s", "itae": f"{y}·s²", "effort": f"{u}·s", "peak_u": u,
            "overshoot": "fraction of the step", "settling_time": "s"}[measure]


def _fmt(v) -> str:
    if isinstance(v, str):
        return v
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if isinstance(v, float) and math.isinf(v):
        return "inf"
    return f"{v:.6g}"


def _md_table(df: pd.DataFrame) -> str:
    head = "| " + " | ".join(map(str, df.columns)) + " |"
    sep = "|" + "|".join("---:" if pd.api.types.is_numeric_dtype(df[c]) else "---" for c in df.columns) + "|"
    body = ["| " + " | ".join(_fmt(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join([head, sep, *body])


def picked_table(outcome: TuneOutcome) -> pd.DataFrame:
    """One row per picked point: its name, the design values, every measure of its re-simulation."""
    def measures(m) -> dict:  # a failed run has no measures (its penalties are for the optimiser)
        return {k: (math.nan if m.penalised else getattr(m, k)) for k in MEASURES}

    rows = []
    for name, i in outcome.picks.items():
        m = outcome.runs[name].summary
        rows.append({"point": name, **{v: float(outcome.front.at[i, v]) for v in outcome.scenario.variables},
                     **measures(m), "status": m.status})
    m = outcome.runs["open loop"].summary
    rows.append({"point": "open loop", **{v: math.nan for v in outcome.scenario.variables}, **measures(m),
                 "status": m.status if not m.penalised else f"{m.status} at t = {m.stop_time:g} s"})
    return pd.DataFrame(rows, columns=["point", *outcome.scenario.variables, *MEASURES, "status"])


def _plot_front(outcome: TuneOutcome, units: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    obj = outcome.study.objectives
    y_u, u_u = units.get(outcome.scenario.signals.measured), units.get(outcome.scenario.signals.actuated)
    label = {o: f"{o} [{measure_unit(o, y_u, u_u)}]" for o in obj}
    ev = outcome.evaluations
    ok = ev[ev["status"] == "ok"]
    front = outcome.front
    if len(obj) == 1:
        fig, ax = plt.subplots(figsize=(8, 4.5))
        o = obj[0]
        vals = ok[o].replace([np.inf], np.nan)
        ax.plot(ok["evaluation"], vals, ".", ms=4, color="0.6", label=f"finished runs ({len(ok)})")
        best = ev[o].where(ev["status"] == "ok").replace([np.inf], np.nan).cummin()
        ax.plot(ev["evaluation"], best, "-", color="C0", label="best so far")
        ax.set_xlabel("evaluation")
        ax.set_ylabel(label[o])
        pairs = []
    else:
        pairs = [(i, j) for i in range(len(obj)) for j in range(i + 1, len(obj))]
        n = len(pairs)
        cols = min(n, 3)
        rows = -(-n // cols)
        size = (8.0, 5.0) if n == 1 else (5.2, 4.2)
        fig, axes = plt.subplots(rows, cols, figsize=(size[0] * cols + 2.5, size[1] * rows), squeeze=False)
        for extra in axes.flat[n:]:
            extra.set_visible(False)
        for ax, (i, j) in zip(axes.flat, pairs):
            a, b = obj[i], obj[j]
            fin = ok[np.isfinite(ok[a]) & np.isfinite(ok[b])]
            ax.plot(fin[a], fin[b], ".", ms=3, color="0.75", label=f"finished runs ({len(ok)})", zorder=1)
            ax.plot(front[a], front[b], "o", ms=5, color="C0", label=f"front ({len(front)} designs)", zorder=2)
            for k, (name, r) in enumerate(outcome.picks.items()):
                # shrinking stars: picks that are the same design stay visible one inside the other
                ax.plot(front.at[r, a], front.at[r, b], "*", ms=max(17 - 4 * k, 6), color=f"C{k + 1}", label=name,
                        zorder=3 + k, markeredgecolor="k", markeredgewidth=0.5)
            ax.set_xlabel(label[a])
            ax.set_ylabel(label[b])
            span = [front[c].replace([np.inf], np.nan) for c in (a, b)]
            for setter, s in ((ax.set_xscale, span[0]), (ax.set_yscale, span[1])):
                if len(s.dropna()) and (s > 0).all() and s.max() / max(s.min(), 1e-300) > 50:
                    setter("log")
            ax.grid(True, which="both", alpha=0.3)
        ax = axes.flat[n - 1]
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    failed = int((ev["status"] != "ok").sum())
    fig.suptitle(f"{outcome.study.path.stem}: {len(ev)} runs, {failed} failed (penalised), "
                 f"front of {len(front)}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plot_response(outcome: TuneOutcome, units: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = outcome.scenario.signals
    fig, (ay, au) = plt.subplots(2, 1, figsize=(10, 6.5), sharex=True)
    first = next(iter(outcome.runs.values()))
    d0 = first.data
    ay.plot(d0["time"], d0[s.reference], "--", color="k", linewidth=1.4, label=f"reference {s.reference}", zorder=5)
    for k, name in enumerate(outcome.picks):
        d = outcome.runs[name].data
        width = max(2.8 - 0.7 * k, 0.8)  # thinner on top: picks that are the same design stay visible
        ay.plot(d["time"], d[s.measured], color=f"C{k + 1}", linewidth=width, label=name, zorder=2 + k)
        au.plot(d["time"], d[s.actuated], color=f"C{k + 1}", linewidth=width, label=name, zorder=2 + k)
    ol = outcome.runs["open loop"]
    ay.plot(ol.data["time"], ol.data[s.measured], ":", color="0.3", linewidth=1.6, zorder=10,  # dotted, on top
            label=f"open loop ({s.actuated} = 0)" + ("" if ol.ok else f", {ol.status.value}"))
    lim = outcome.study.controller.limits
    if lim:
        for v in lim:
            if math.isfinite(v):
                au.axhline(v, color="0.6", linestyle="-.", linewidth=0.9)
        au.plot([], [], "-.", color="0.6", label="limits")
    y_u, u_u = units.get(s.measured), units.get(s.actuated)
    ay.set_ylabel(f"{s.measured} [{y_u}]" if y_u else s.measured)
    au.set_ylabel(f"{s.actuated} [{u_u}]" if u_u else s.actuated)
    au.set_xlabel("time [s]")
    for ax in (ay, au):
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:  # nothing labelled when every run failed: no legend (nor warning)
            ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    fig.suptitle(f"{outcome.study.path.stem}: picked designs against the reference")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_report(outcome: TuneOutcome, out: Path) -> dict[str, Path]:
    """Write every file of the study to ``out``; returns them by name.

    Parameters
    ----------
    outcome:
        What :func:`pyco.tune.run.tune` produced.
    out:
        The output folder.
    """
    out.mkdir(parents=True, exist_ok=True)
    study = outcome.study
    files = {name: out / name for name in ("front.csv", "evaluations.csv", "picked.csv", "report.md", "study.json")}
    outcome.front.to_csv(files["front.csv"], index=False, float_format=CSV_FORMAT)
    outcome.evaluations.to_csv(files["evaluations.csv"], index=False, float_format=CSV_FORMAT)
    picked = picked_table(outcome) if outcome.runs else pd.DataFrame()
    picked.to_csv(files["picked.csv"], index=False, float_format=CSV_FORMAT)
    units = _units(outcome)
    if outcome.runs:
        files["front.png"], files["response.png"] = out / "front.png", out / "response.png"
        _plot_front(outcome, units, files["front.png"])
        _plot_response(outcome, units, files["response.png"])

    from ..fmi import FMU

    with FMU(study.plant.fmu) as fmu:
        guid, model = fmu.guid, fmu.model_description.modelName
    failed = int((outcome.evaluations["status"] != "ok").sum())
    by_status = outcome.evaluations["status"].value_counts().to_dict()
    info = {
        "study": study.as_dict(), "seed": study.optimiser.seed, "pyco_version": pyco_version(),
        "budget": {"name": outcome.budget.name, "population": outcome.budget.population,
                   "generations": outcome.budget.generations},
        "plant": {"fmu": str(study.plant.fmu), "model": model, "guid": guid, "sha256": file_digest(study.plant.fmu)},
        "identity": study_identity(study, outcome.budget),
        "runs": len(outcome.evaluations), "failed": failed, "status": by_status, "front": len(outcome.front),
        "seconds": round(outcome.seconds, 1),
    }
    files["study.json"].write_text(json.dumps(info, indent=2, default=str) + "\n")  # (TOML dates as text)

    c, r = study.controller, study.scenario.reference
    y_u, u_u = units.get(r.output), units.get(c.actuate)
    lines = [f"# Tuning study `{study.path.name}`", "",
             f"Plant `{study.plant.fmu.name}` ({model}); controller **{c.kind}** measuring "
             f"{', '.join(c.measure)}, actuating {c.actuate}"
             + (f" within [{c.limits[0]:g}, {c.limits[1]:g}] {u_u or ''}" if c.limits else "") + ".",
             f"Reference: {r.kind} of {r.output}"
             + (f" from {r.initial:g} to {r.value:g} {y_u or ''} at t = {r.at:g} s" if r.kind == "step"
                else f" = {r.value:g} {y_u or ''}")
             + f"; {study.scenario.stop_time:g} s at a step of {study.scenario.step:g} s.",
             f"Minimising {', '.join(study.objectives)} over {', '.join(study.variable_names)} with "
             f"{study.optimiser.algorithm}, budget {outcome.budget.name}: population {outcome.budget.population}, "
             f"{outcome.budget.generations} generations, seed {study.optimiser.seed}.", "",
             f"**{len(outcome.evaluations)} runs, {failed} failed** (penalised: "
             + (", ".join(f"{n} {k}" for k, n in by_status.items() if k != "ok") or "none")
             + f"), **front of {len(outcome.front)} designs** (`front.csv`; every run in `evaluations.csv`).", ""]
    units_line = "Units: " + ", ".join(f"{m} [{measure_unit(m, y_u, u_u)}]" for m in MEASURES) + "."
    if outcome.picks:
        lines += ["## Picked points", "",
                  "Least of each objective and the knee (nearest the utopia point, objectives normalised over "
                  "the front), re-simulated; the open loop holds the input at 0. " + units_line, ""]
    else:
        lines += ["## No design finished", "",
                  "Nothing to pick: see `evaluations.csv` (`status`, `message`) for why the runs failed. "
                  "The open loop holds the input at 0. " + units_line, ""]
    lines += [_md_table(picked), "", "![front](front.png)", "", "![response](response.png)", ""]
    linear = outcome.scenario.design.linear
    if linear is not None:
        model = linear[0]
        poles = ", ".join(f"{p.real:.4g}" + (f"{'+' if p.imag >= 0 else '-'}{abs(p.imag):.4g}j" if p.imag else "")
                          for p in model.poles)
        lines += ["## Linearisation (lqr)", "",
                  f"At {', '.join(f'{n} = {v:.6g}' for n, v in zip(model.states, model.x0))}"
                  + (f"; {', '.join(f'{n} = {v:.6g}' for n, v in zip(model.inputs, model.u0))}" if model.inputs else "")
                  + f" ({model.method}); {'an equilibrium' if model.equilibrium else 'not an equilibrium'}; "
                  f"open-loop poles {poles} ({'stable' if model.stable else 'not stable'}).", ""]
        if outcome.picks:
            lines += ["Gains of the picked designs, u = u_op - K (y - y_ref) over "
                      + ", ".join(outcome.study.controller.measure) + ":", ""]
            for name, i in outcome.picks.items():
                block = outcome.scenario.design.controller({v: float(outcome.front.at[i, v])
                                                            for v in outcome.scenario.variables})
                lines.append(f"- {name}: K = [{', '.join(f'{k:.6g}' for k in block.gains)}]")
            lines.append("")
    n_show = 30
    lines += [f"## Front{' (first %d of %d, all in front.csv)' % (n_show, len(outcome.front)) if len(outcome.front) > n_show else ''}",
              "", _md_table(outcome.front.head(n_show)) if len(outcome.front) else "(empty)", "",
              f"pyco {pyco_version()}, plant GUID {guid}, {info['seconds']} s.", ""]
    files["report.md"].write_text("\n".join(lines))
    return files
