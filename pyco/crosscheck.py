"""Cross-check: one FMU run open loop through pyco's master and through ``fmpy.simulate_fmu``, compared.

fmpy is an independent importer of the same FMU; where both run it on the same grid with the same
parameters and constant inputs, every output must agree (to the last bit for Co-Simulation, to
the integrator's tolerance for Model Exchange, where both use CVode with the same settings).
``pyco crosscheck`` prints the largest difference per output and fails past a tolerance.
"""

from __future__ import annotations

import contextlib
import io
import re
import threading
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from .master import Master, RunSettings
from .plant import Plant

__all__ = ["OutputDifference", "CrosscheckReport", "crosscheck", "fmpy_reference"]


@dataclass(frozen=True)
class OutputDifference:
    """The largest difference of one output between pyco and fmpy (``max_abs``/``max_rel`` are 0 or 1 for text)."""

    name: str
    type: str
    max_abs: float
    max_rel: float
    ok: bool


@dataclass
class CrosscheckReport:
    """Result of :func:`crosscheck`.

    Attributes
    ----------
    differences:
        One entry per output.
    problems:
        What makes the comparison fail besides values (a missing column, different grids, ...).
    notes:
        Outputs not compared, and why (fmpy does not record String and Binary variables).
    """

    fmu: str
    interface: str
    status: str
    rows: tuple[int, int]
    rtol: float
    atol: float
    differences: list[OutputDifference] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems and all(d.ok for d in self.differences)

    def text(self) -> str:
        lines = [f"{self.fmu} ({self.interface.upper()}): pyco {self.status}, {self.rows[0]} rows; fmpy {self.rows[1]} rows; "
                 f"tolerance |pyco - fmpy| <= {self.atol:g} + {self.rtol:g} |fmpy|"]
        width = max([len(d.name) for d in self.differences] + [6])
        lines.append(f"  {'output'.ljust(width)}  {'type':<12} {'max |diff|':>12} {'max rel':>12}")
        for d in self.differences:
            lines.append(f"  {d.name.ljust(width)}  {d.type:<12} {d.max_abs:12.3e} {d.max_rel:12.3e}"
                         + ("" if d.ok else "  FAIL"))
        lines += [f"  note: {p}" for p in self.notes]
        lines += [f"  problem: {p}" for p in self.problems]
        lines.append("agree" if self.ok else "DISAGREE")
        return "\n".join(lines)


def _fmpy_arguments(plant: Plant, inputs: Mapping[str, object], settings: RunSettings) -> dict:
    """The keyword arguments of ``fmpy.simulate_fmu`` for this comparison; ValueError for an input
    fmpy cannot take (text, binary): the user's to fix, raised before anything runs."""
    signals = None
    if inputs:
        names = list(inputs)
        dtypes = []
        for n in names:
            kind = plant.variable(n).kind
            if kind in ("str", "bytes"):
                raise ValueError(f"crosscheck cannot hand the {kind} input {n} to fmpy.simulate_fmu")
            integer = np.uint64 if plant.variable(n).type == "UInt64" else np.int64  # the range of each
            dtypes.append((plant.variable(n).name, {"float": float, "int": integer, "bool": bool}[kind]))
        try:
            signals = np.array([(settings.start_time, *inputs.values()), (settings.stop_time, *inputs.values())],
                               dtype=[("time", float), *dtypes])
        except OverflowError as exc:
            raise ValueError(f"crosscheck cannot hand these inputs to fmpy.simulate_fmu: {exc}") from None
    outputs = [plant.variable(r).name for r in plant.roles.outputs]
    return dict(filename=str(plant.fmu.path), start_time=settings.start_time, stop_time=settings.stop_time,
                output_interval=settings.step, relative_tolerance=settings.tolerance,
                fmi_type="CoSimulation" if plant.fmu.interface == "cs" else "ModelExchange",
                start_values={plant.variable(k).name: v for k, v in settings.parameters.items()},
                input=signals, output=outputs, **({} if plant.fmu.interface == "cs" else {"record_events": False}))


_CAPTURE = threading.Lock()


def _fmpy_notes(printed: str) -> list[str]:
    """What fmpy printed during its run, as the report's notes (its per-input warnings as one)."""
    missing = re.findall(r'^Warning: missing input for variable "([^"]+)"', printed, flags=re.M)
    others = [line.strip() for line in printed.splitlines()
              if line.strip() and not line.startswith("Warning: missing input for variable")]
    notes = [f"inputs not given ({', '.join(missing)}) are held at their start values by both"] if missing else []
    return notes + [f"fmpy: {line}" for line in others]


def fmpy_reference(plant: Plant, inputs: Mapping[str, object], settings: RunSettings) -> np.ndarray:
    """fmpy's own simulation of ``plant`` on the grid of ``settings`` (structured array, one field per output)."""
    import fmpy

    return fmpy.simulate_fmu(**_fmpy_arguments(plant, inputs, settings))


def crosscheck(plant: Plant, inputs: Mapping[str, object], settings: RunSettings, rtol: float = 1e-6,
               atol: float = 1e-9) -> CrosscheckReport:
    """Run ``plant`` open loop (``inputs`` held constant) through pyco and fmpy and compare every output.

    Parameters
    ----------
    plant:
        The plant (its outputs are compared, under their role names).
    inputs:
        Constant input values by role.
    settings:
        Grid, parameters and tolerance, used by both.
    rtol, atol:
        A value agrees when ``|pyco - fmpy| <= atol + rtol * |fmpy|``.
    """
    from dataclasses import replace

    from .blocks import Constant

    import fmpy

    default = plant.fmu.experiment().tolerance  # None also for one that is not positive and finite
    if settings.tolerance is None and default is not None:
        # fmpy passes the default experiment's tolerance to the FMU (CS) or its solver (ME): so do both here
        settings = replace(settings, tolerance=default)
    arguments = _fmpy_arguments(plant, inputs, settings)  # what fmpy cannot take: refused before any run
    res = Master(plant, [Constant(n, v) for n, v in inputs.items()]).run(settings)
    said = io.StringIO()  # fmpy prints a warning per input not given: a note of the report instead
    ref, failed = None, None
    try:
        # sys.stdout is the process's: one capture at a time, or two threads' would tangle it
        with _CAPTURE, contextlib.redirect_stdout(said):
            ref = fmpy.simulate_fmu(**arguments)
    except Exception as exc:  # fmpy's run failed (an FMU error, CVode): reported, nothing to compare with
        failed = exc
    report = CrosscheckReport(plant.fmu.path.name, plant.fmu.interface, res.status.value,
                              (len(res.data), 0 if ref is None else len(ref)), rtol, atol)
    report.notes += _fmpy_notes(said.getvalue())
    if res.status.value not in ("ok", "terminated"):
        report.problems.append(f"pyco's run stopped: {res.message}")
    if failed is not None:
        first = (str(failed).strip().splitlines() or [""])[0]
        report.problems.append(f"fmpy's run failed: {type(failed).__name__}: {first}")
        return report
    n = min(len(res.data), len(ref))
    if res.status.value == "terminated" and len(res.data) == len(ref) + 1:
        report.notes.append("pyco keeps the row at which the FMU ended the run; fmpy's Model Exchange loop drops it")
    elif len(res.data) != len(ref):
        report.problems.append(f"different number of rows: pyco {len(res.data)}, fmpy {len(ref)}")
    t_p, t_f = res.data["time"].to_numpy()[:n], np.asarray(ref["time"][:n], float)
    if n and not np.allclose(t_p, t_f, rtol=0, atol=1e-9 * max(1.0, abs(settings.stop_time))):
        report.problems.append("the time grids differ")
    for role in plant.roles.outputs:
        var = plant.variable(role)
        if role not in res.data:
            report.problems.append(f"pyco has no column {role}")
            continue
        if var.name not in (ref.dtype.names or ()):
            if var.kind in ("str", "bytes"):  # fmpy's recorder leaves text and binary out
                report.notes.append(f"{role} ({var.type}) not compared: fmpy.simulate_fmu does not record {var.type}")
            else:
                report.problems.append(f"fmpy recorded no {var.name}")
            continue
        a = res.data[role].to_numpy()[:n]
        b = ref[var.name][:n]
        if var.kind in ("str", "bytes"):
            same = [x == (y.decode() if isinstance(y, bytes) and var.kind == "str" else y) for x, y in zip(a, b)]
            bad = float(not all(same))
            report.differences.append(OutputDifference(role, var.type, bad, bad, bad == 0))
            continue
        a, b = a.astype(float), np.asarray(b, dtype=float)
        diff = np.abs(a - b)
        max_abs = float(diff.max()) if n else 0.0
        max_rel = float((diff / np.maximum(np.abs(b), 1e-300)).max()) if n else 0.0
        ok = bool(np.all(diff <= atol + rtol * np.abs(b)))
        report.differences.append(OutputDifference(role, var.type, max_abs, max_rel, ok))
    return report
