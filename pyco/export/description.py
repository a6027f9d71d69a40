"""modelDescription.xml for an FMU built by pyco.export (FMI 2.0, ME and CS in one archive)."""

from __future__ import annotations

from xml.sax.saxutils import quoteattr

from .translate import FlatModel

__all__ = ["SOURCE_FILES", "HYBRID_SOURCE_FILES", "RK4_SOURCE_FILES", "source_files", "model_description"]

# compiled in this order by `make fmu` and by fmpy's compile_platform_binary
SOURCE_FILES = ("fmu.c", "model_functions.c")
# models read by rumoca: the wrapper with events and settable state start values (fmu.c, for
# the pymoca route, has no events; the committed FMUs carry its text, so a change to it means
# rebuilding them with `make fmu`, which a test checks)
HYBRID_SOURCE_FILES = ("fmu_hybrid.c", "model_functions.c")
# --solver rk4: fmu_rk4.c includes fmu.c or fmu_hybrid.c (shipped in sources/ too) and replaces
# its fmi2DoStep
RK4_SOURCE_FILES = ("fmu_rk4.c", "model_functions.c")


def source_files(model: FlatModel, method: str = "dopri5") -> tuple[str, ...]:
    """The C files of ``model``'s FMU, in compile order.

    Parameters
    ----------
    model:
        The translated model; its front-end chooses the wrapper.
    method:
        The solver's method (:class:`pyco.export.solver.Solver`): ``"rk4"`` compiles ``fmu_rk4.c``.
    """
    if method == "rk4":
        return RK4_SOURCE_FILES
    return HYBRID_SOURCE_FILES if model.front_end == "rumoca" else SOURCE_FILES


def _attrs(**kw) -> str:
    return " ".join(f"{k}={quoteattr(str(v))}" for k, v in kw.items() if v is not None)


def model_description(model: FlatModel, guid: str, generation_tool: str, method: str = "dopri5") -> str:
    """Render the complete model description.

    Parameters
    ----------
    model:
        The translated model; its variables are listed in value-reference order.
    guid:
        The GUID, also compiled into the binary (fmi2Instantiate checks it).
    generation_tool:
        Text for the ``generationTool`` attribute, naming the exporter and its pinned versions
        (and the solver, for a build other than the default).
    method:
        The solver's method; it chooses the C files listed in ``SourceFiles``.
    """
    variables = model.variables
    index = {v.name: i + 1 for i, v in enumerate(variables)}  # FMI indices are 1-based
    units = sorted({v.unit for v in variables if v.unit})
    sources = "".join(f'\n      <File name="{name}"/>' for name in source_files(model, method))
    exp = model.experiment

    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        "<fmiModelDescription "
        + _attrs(
            fmiVersion="2.0",
            modelName=model.name,
            guid=guid,
            description=model.description or None,
            generationTool=generation_tool,
            variableNamingConvention="structured",
            numberOfEventIndicators=model.event_indicators,
        )
        + ">",
        f'  <ModelExchange {_attrs(modelIdentifier=model.name, canGetAndSetFMUstate="true", canSerializeFMUstate="true", canNotUseMemoryManagementFunctions="true")}>',
        f"    <SourceFiles>{sources}\n    </SourceFiles>",
        "  </ModelExchange>",
        f'  <CoSimulation {_attrs(modelIdentifier=model.name, canHandleVariableCommunicationStepSize="true", canGetAndSetFMUstate="true", canSerializeFMUstate="true", canNotUseMemoryManagementFunctions="true")}>',
        f"    <SourceFiles>{sources}\n    </SourceFiles>",
        "  </CoSimulation>",
    ]
    if units:
        lines.append("  <UnitDefinitions>")
        lines += [f"    <Unit name={quoteattr(u)}/>" for u in units]
        lines.append("  </UnitDefinitions>")
    lines += [
        "  <LogCategories>",
        '    <Category name="logStatusError" description="Errors, with the reason"/>',
        "  </LogCategories>",
        "  <DefaultExperiment "
        + _attrs(startTime=repr(exp.start_time), stopTime=repr(exp.stop_time), tolerance=repr(exp.tolerance),
                 stepSize=repr(exp.step_size) if exp.step_size else None)
        + "/>",
        "  <ModelVariables>",
    ]
    state_index = {f"der({v.name})": index[v.name] for v in model.states}
    for vr, var in enumerate(variables):
        if var.causality in ("parameter",):
            initial = "exact"
        elif var.causality == "input":
            initial = None
        else:
            initial = var.initial or "calculated"
        attrs = _attrs(
            name=var.name,
            valueReference=vr,
            description=var.description or None,
            causality=var.causality,
            variability=var.variability,
            initial=initial,
        )
        real = _attrs(
            unit=var.unit,
            min=None if var.min is None else repr(var.min),
            max=None if var.max is None else repr(var.max),
            nominal=None if var.nominal is None else repr(var.nominal),
            derivative=state_index.get(var.name),
            start=repr(var.start) if var.start is not None and (var.causality in ("parameter", "input")
                                                                or initial in ("exact", "approx")) else None,
        )
        lines.append(f"    <!-- {vr + 1} -->")
        lines.append(f"    <ScalarVariable {attrs}>")
        lines.append(f"      <Real {real}/>" if real else "      <Real/>")
        lines.append("    </ScalarVariable>")
    lines.append("  </ModelVariables>")

    outputs = [index[v.name] for v in variables if v.causality == "output"]
    derivatives = [index[v.name] for v in model.derivatives]
    # outputs and states with initial="exact" are known at initialization, not unknowns
    exact = {index[v.name] for v in variables if v.initial == "exact"}
    initial_unknowns = sorted(
        {*(i for i in outputs if i not in exact), *derivatives, *(index[v.name] for v in model.derived),
         *(index[v.name] for v in model.states if v.initial != "exact")}
    )
    lines.append("  <ModelStructure>")
    for tag, items in (("Outputs", outputs), ("Derivatives", derivatives), ("InitialUnknowns", initial_unknowns)):
        if items:
            lines.append(f"    <{tag}>")
            lines += [f'      <Unknown index="{i}"/>' for i in items]
            lines.append(f"    </{tag}>")
    lines.append("  </ModelStructure>")
    lines.append("</fmiModelDescription>")
    return "\n".join(lines) + "\n"
