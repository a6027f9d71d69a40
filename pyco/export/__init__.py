"""Modelica -> FMI 2.0 FMU (Co-Simulation and Model Exchange), without a Modelica tool.

Two routes (see ``docs/export.md`` and :mod:`.front_end`): a file holding one flat model goes
through pymoca (:mod:`.translate`, the route the committed FMUs were built with, kept byte for
byte); everything else (types, connectors, ``extends``, arrays, functions, events) is flattened by
rumoca (:mod:`.flatten`) and solved into an explicit ODE (:mod:`.solve`).  CasADi generates C for
the right-hand side (:mod:`.codegen`), a generic C wrapper implements the FMI 2.0 API around it
with DOPRI5 in ``fmi2DoStep`` (``c/fmu.c``; ``c/fmu_hybrid.c`` adds events and settable state
starts for the rumoca route; ``c/fmu_rk4.c`` swaps in fixed-step RK4, :mod:`.solver` and
``docs/solver.md``), and :mod:`.package` compiles and zips it deterministically.

Install the pinned exporter packages with ``pip install .[fmu]``; running FMUs does not need them.
"""

from __future__ import annotations

import dataclasses
import hashlib
import uuid
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from .description import model_description, source_files
from .package import ExportError, compile_binary, write_fmu
from .solver import DEFAULT_SOLVER, Solver, parse_solver
from .unsupported import UnsupportedModelError

__all__ = ["ExportError", "UnsupportedModelError", "ExportResult", "Solver", "parse_solver", "export_fmu", "guid_for"]

EXPORTER_VERSION = "1"  # the pymoca route; its FMUs (fmus/*.fmu) are reproduced byte for byte
EXPORTER_VERSION_RUMOCA = "2"
_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")


@dataclass(frozen=True)
class ExportResult:
    path: Path
    guid: str
    model_name: str


def _tool_versions(front_end: str) -> str:
    import casadi

    if front_end == "pymoca":
        import pymoca

        return f"pyco.export {EXPORTER_VERSION} (pymoca {pymoca.__version__}, CasADi {casadi.__version__})"
    import rumoca

    return f"pyco.export {EXPORTER_VERSION_RUMOCA} (rumoca {rumoca.version()}, CasADi {casadi.__version__})"


def guid_for(texts: list[str]) -> str:
    """A GUID derived from the generated sources, so the same model and exporter give the same GUID."""
    digest = hashlib.sha256("\0".join(texts).encode()).digest()
    return "{" + str(uuid.UUID(bytes=digest[:16], version=5)) + "}"


def export_fmu(modelica_file: str | Path, output: str | Path, model: str | None = None, cc: str = "gcc",
               solver: Solver = DEFAULT_SOLVER) -> ExportResult:
    """Build an FMI 2.0 FMU (ME + CS, ``binaries/linux64`` and ``sources/``) from a Modelica file.

    Parameters
    ----------
    modelica_file:
        The ``.mo`` file: a model of Real variables without events, written flat or from
        components (types, connectors, ``extends``, arrays, functions); see ``docs/export.md``.
    output:
        Where to write the ``.fmu``.
    model:
        The model's name inside the file (``Package.Model`` for a model in a package); default:
        the file's stem.
    cc:
        The C compiler used for ``binaries/linux64``.
    solver:
        The integrator inside ``fmi2DoStep`` (:class:`Solver`; default DOPRI5 at the model's
        tolerance). Any other choice is named in ``generationTool``; see ``docs/solver.md``.

    Raises
    ------
    UnsupportedModelError
        The model uses a construct the exporter refuses (the message names it and its line), or
        ``solver`` is RK4 and the model has events.
    ExportError
        Compiling failed.
    """
    from .codegen import generate_functions, model_header
    from .front_end import choose, translate_with

    modelica_file = Path(modelica_file)
    if not modelica_file.is_file():
        raise FileNotFoundError(f"{modelica_file}: no such file")
    front_end = choose(modelica_file.read_text())
    flat = translate_with(front_end, modelica_file, model)
    tool = _tool_versions(flat.front_end)
    if not solver.is_default_for(flat.experiment.tolerance):
        # only a non-default build says so: the default's generationTool (and bytes) stay as they were
        tool += f" with solver {solver.label()}"
    if solver.method == "dopri5" and solver.tolerance is not None:
        # the compiled default and DefaultExperiment agree, so a master passing either gets it
        flat = dataclasses.replace(flat, experiment=dataclasses.replace(flat.experiment, tolerance=solver.tolerance))
    if solver.method == "rk4" and flat.event_indicators > 0:
        raise UnsupportedModelError(
            f"{flat.name}: --solver {solver.label()} refused: the model has {flat.event_indicators} event "
            "relation(s), and fixed RK4 substeps would see a state event only at the end of the substep "
            "it falls in and apply its reinit() up to a substep late; use --solver dopri5[:tol], which "
            "locates events by bisection")
    rk4_substeps = solver.substeps if solver.method == "rk4" else None
    c_dir = resources.files(__package__) / "c"
    c_files = source_files(flat, solver.method)
    # fmu_rk4.c includes the wrapper it modifies, so both go into sources/
    wrapper = [("fmu_hybrid.c" if flat.front_end == "rumoca" else "fmu.c")] if solver.method == "rk4" else []
    sources = {name: (c_dir / name).read_text() for name in (*_HEADERS, c_files[0], *wrapper)}
    sources.update(generate_functions(flat))
    placeholder = "{00000000-0000-0000-0000-000000000000}"
    draft = [model_header(flat, placeholder, rk4_substeps), model_description(flat, placeholder, tool, solver.method),
             *sorted(sources.values()), flat.source_text]
    guid = guid_for(draft)
    sources["model.h"] = model_header(flat, guid, rk4_substeps)
    binary = compile_binary(sources, flat.name, c_files, cc=cc)
    entries = {f"sources/{name}": text.encode() for name, text in sources.items()}
    entries[f"sources/{modelica_file.name}"] = flat.source_text.encode()
    entries["modelDescription.xml"] = model_description(flat, guid, tool, solver.method).encode()
    entries[f"binaries/linux64/{flat.name}.so"] = binary
    output = Path(output)
    write_fmu(output, entries)
    return ExportResult(output, guid, flat.name)
