"""Modelica -> an explicit ODE in CasADi expressions, via pymoca.

pymoca gives the flat model as implicit residual equations ``0 = r(der(x), z, x, u, p, t)``.  This
module solves them, one equation for one unknown at a time, into

    der(x) = ode(t, x, u, p),   z = out(t, x, u, p),   q = derived(p),   x0 = init(p)

where ``p`` are the free parameters, ``q`` the parameters bound to expressions of other
parameters (kept symbolic so that changing ``m`` at run time keeps ``N1`` consistent) and ``z``
the algebraic variables (outputs and locals).  What cannot be solved that way (an algebraic loop,
an equation non-linear in its unknown, a structurally singular system) is refused with the
equation's line.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca

from .source import equation_lines, tokenize
from .unsupported import UnsupportedModelError, check_supported

__all__ = ["ModelVariable", "Experiment", "FlatModel", "translate"]


@dataclass(frozen=True)
class ModelVariable:
    """One scalar of the exported model, with what modelDescription.xml needs to say about it."""

    name: str
    description: str = ""
    unit: str | None = None
    causality: str = "local"  # parameter | calculatedParameter | input | output | local
    variability: str = "continuous"  # fixed | tunable | continuous
    start: float | None = None
    min: float | None = None
    max: float | None = None
    initial: str | None = None  # for states: exact/approx when the start value can be set
    nominal: float | None = None


@dataclass(frozen=True)
class Experiment:
    start_time: float = 0.0
    stop_time: float = 1.0
    tolerance: float = 1e-10
    step_size: float | None = None


@dataclass
class FlatModel:
    """The explicit ODE of one Modelica model, ready for C code generation."""

    name: str
    description: str
    source_text: str
    states: list[ModelVariable]
    derivatives: list[ModelVariable]
    inputs: list[ModelVariable]
    algebraics: list[ModelVariable]
    parameters: list[ModelVariable]
    derived: list[ModelVariable]
    experiment: Experiment
    functions: dict[str, ca.Function] = field(repr=False)
    front_end: str = "pymoca"  # which Modelica front-end read the model (named in generationTool)
    event_indicators: int = 0  # relations watched for events (rumoca route: c/fmu_hybrid.c)

    @property
    def variables(self) -> list[ModelVariable]:
        """All variables in value-reference order (the layout fmu.c expects)."""
        return [*self.states, *self.derivatives, *self.inputs, *self.algebraics, *self.parameters, *self.derived]


def _modifier(symbol, name: str) -> str | None:
    """A string modifier such as ``unit`` as written in the declaration (pymoca keeps it only there)."""
    for arg in getattr(symbol.class_modification, "arguments", None) or []:
        comp = getattr(arg.value, "component", None)
        if comp is not None and comp.name == name and arg.value.modifications:
            value = getattr(arg.value.modifications[0], "value", None)
            return None if value is None else str(value).strip('"')
    return None


def _is_symbolic(value) -> bool:
    return isinstance(value, (ca.MX, ca.SX))


def _to_float(expr) -> float:
    value = float(ca.evalf(expr)) if _is_symbolic(expr) else float(expr)
    if not math.isfinite(value):
        raise UnsupportedModelError(f"a start or parameter value evaluates to {value}")
    return value


def _bound(value, known_subst, default_zero: bool = False) -> float | None:
    """A ``min``/``max``/``nominal`` as the number modelDescription.xml writes, or ``None``.

    pymoca fills absent bounds with -inf/inf and an absent nominal with the integer 0; those are
    left out. A bound that depends on a parameter has no single value to write: it is left out,
    as the rumoca route does (a missing bound is conservative; a stale one would be wrong).
    """
    if _is_symbolic(value):
        value = known_subst([value])[0]
        if ca.symvar(value):
            return None
        value = float(ca.evalf(value))
    elif default_zero and type(value) is int and value == 0:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def _declaration_line(source: str, name: str) -> int | None:
    """The line of ``Real name`` in a flat model (pymoca's AST has no line numbers)."""
    tokens = tokenize(source)
    for prev, tok in zip(tokens, tokens[1:]):
        if tok.text == name and prev.text == "Real":
            return tok.line
    return None


def _der_unit(unit: str | None) -> str | None:
    if not unit:
        return None
    if unit.endswith("/s"):
        return unit + "2"
    if unit.endswith("/s2"):
        return unit[:-1] + "3"
    return unit + "/s"


def _experiment(cls) -> Experiment:
    values: dict[str, float] = {}
    annotation = getattr(cls, "annotation", None)
    for arg in getattr(annotation, "arguments", []) or []:
        comp = getattr(arg.value, "component", None)
        if comp is None or comp.name != "experiment":
            continue
        for mod in arg.value.modifications:
            for sub in getattr(mod, "arguments", []):
                name = sub.value.component.name
                values[name] = float(sub.value.modifications[0].value)
    return Experiment(
        start_time=values.get("StartTime", 0.0),
        stop_time=values.get("StopTime", 1.0),
        tolerance=values.get("Tolerance", 1e-10),
        step_size=values.get("Interval"),
    )


def translate(path: str | Path, model: str | None = None) -> FlatModel:
    """Parse a Modelica file and solve its model into an explicit ODE.

    Parameters
    ----------
    path:
        The ``.mo`` file.
    model:
        Name of the model inside it; default: the file's stem.

    Raises
    ------
    UnsupportedModelError
        For constructs the exporter does not translate, naming the construct and its line.
    """
    import pymoca.backends.casadi.generator as generator
    import pymoca.parser

    path = Path(path)
    source = path.read_text()
    model = model or path.stem
    check_supported(source)
    tree = pymoca.parser.parse(source)
    if tree is None or model not in tree.classes:
        raise UnsupportedModelError(f"{path}: no model named {model!r}")
    cls = tree.classes[model]
    symbols = cls.symbols
    casadi_model = generator.generate(tree, model)
    if casadi_model.initial_equations:
        raise UnsupportedModelError(f"{model}: initial equations are not supported: use start values with fixed=true")

    def meta(name: str) -> tuple[str, str | None]:
        sym = symbols.get(name)
        return (sym.comment if sym is not None else "", _modifier(sym, "unit") if sym is not None else None)

    # Constants, then free and derived parameters.
    subs_syms: list[ca.MX] = [c.symbol for c in casadi_model.constants]
    subs_vals: list = [c.value for c in casadi_model.constants]
    free_syms: list[ca.MX] = []
    free_vals: list[float] = []
    derived_syms: list[ca.MX] = []
    derived_exprs: list[ca.MX] = []
    for par in casadi_model.parameters:
        value = par.value
        if _is_symbolic(value):
            value = ca.substitute([value], subs_syms, subs_vals)[0]
        if _is_symbolic(value) and ca.symvar(value):
            derived_syms.append(par.symbol)
            derived_exprs.append(value)
        else:
            if not _is_symbolic(value) and isinstance(value, float) and math.isnan(value):
                raise UnsupportedModelError(f"{model}: parameter {par.symbol.name()} has no value")
            free_syms.append(par.symbol)
            free_vals.append(_to_float(value))
    # Bindings may refer to parameters declared later or to other derived ones: substitute to a
    # fixed point, so every derived expression depends on free parameters only.
    for _ in range(len(derived_exprs) + 1):
        new_exprs = ca.substitute(derived_exprs, derived_syms, derived_exprs) if derived_exprs else []
        if all(ca.is_equal(a, b, 100) for a, b in zip(new_exprs, derived_exprs)):
            break
        derived_exprs = new_exprs
    else:
        raise UnsupportedModelError(f"{model}: parameter bindings refer to each other in a cycle")
    for sym, expr in zip(derived_syms, derived_exprs):
        unknown = [v.name() for v in ca.symvar(expr) if not any(ca.is_equal(v, f) for f in free_syms)]
        if unknown:
            raise UnsupportedModelError(f"{model}: parameter {sym.name()} depends on {unknown}, which are not parameters")

    # min/max/nominal as declared, from pymoca's variables (the route's modelDescription writes
    # them like the rumoca route's: the front ends are cross-checked on them, front_end.py)
    declared = {v.symbol.name(): v for group in (casadi_model.states, casadi_model.alg_states, casadi_model.inputs,
                                                 casadi_model.parameters) for v in group}

    def bounds(name: str) -> tuple[float | None, float | None, float | None]:
        v = declared.get(name)
        if v is None:
            return None, None, None
        subst = lambda e: ca.substitute(list(e), subs_syms, subs_vals)  # noqa: E731  (constants only)
        return _bound(v.min, subst), _bound(v.max, subst), _bound(v.nominal, subst, default_zero=True)

    # min/max of the values known at export time: a violated bound is an error in the model
    # (the same refusal, in the same words, as the rumoca route's in solve.py)
    for sym, value in zip(free_syms, free_vals):
        vmin, vmax, _ = bounds(sym.name())
        if (vmin is not None and value < vmin) or (vmax is not None and value > vmax):
            line = _declaration_line(source, sym.name())
            raise UnsupportedModelError(
                f"{model}: {'' if line is None else f'line {line}: '}parameter {sym.name()} = {value:g} is outside "
                f"its range [{vmin if vmin is not None else '-inf'}, {vmax if vmax is not None else 'inf'}]")

    states = [s.symbol for s in casadi_model.states]
    ders = [s.symbol for s in casadi_model.der_states]
    algs = [s.symbol for s in casadi_model.alg_states]
    inputs = [s.symbol for s in casadi_model.inputs]
    t = casadi_model.time
    unknowns = ders + algs

    def known_subst(exprs):
        exprs = ca.substitute(list(exprs), subs_syms, subs_vals)
        return ca.substitute(exprs, derived_syms, derived_exprs)

    residuals = known_subst(casadi_model.equations)
    lines = equation_lines(source, model)
    line_of = (lambda i: f"line {lines[i]}") if len(lines) == len(residuals) else (lambda i: f"equation {i + 1}")

    if len(residuals) != len(unknowns):
        raise UnsupportedModelError(
            f"{model}: {len(residuals)} equations for {len(unknowns)} unknowns "
            f"({', '.join(u.name() for u in unknowns)}): the system is not square"
        )

    # Solve one equation for one unknown at a time (a block-triangular system of 1x1 blocks).
    solved: dict[int, ca.MX] = {}
    pending = list(range(len(residuals)))
    res = list(residuals)
    while pending:
        progress = False
        for i in list(pending):
            present = [j for j, w in enumerate(unknowns) if j not in solved and ca.depends_on(res[i], w)]
            if len(present) > 1:
                continue
            if not present:
                raise UnsupportedModelError(
                    f"{model}: {line_of(i)}: the equation determines no remaining unknown (structurally singular system)"
                )
            j = present[0]
            w = unknowns[j]
            slope = ca.jacobian(res[i], w)
            if ca.depends_on(slope, w):
                raise UnsupportedModelError(
                    f"{model}: {line_of(i)}: the equation is non-linear in {w.name()}, which the exporter does not solve"
                )
            value = -ca.substitute(res[i], w, ca.MX(0)) / slope
            solved[j] = value
            res = [ca.substitute(r, w, value) for r in res]
            pending.remove(i)
            progress = True
        if not progress:
            names = sorted({unknowns[j].name() for i in pending for j in range(len(unknowns))
                            if j not in solved and ca.depends_on(res[i], unknowns[j])})
            raise UnsupportedModelError(
                f"{model}: algebraic loop: {', '.join(line_of(i) for i in pending)} must be solved "
                f"simultaneously for {', '.join(names)}; the exporter solves only explicit chains"
            )

    x = ca.vertcat(*states) if states else ca.MX(0, 1)
    u = ca.vertcat(*inputs) if inputs else ca.MX(0, 1)
    p = ca.vertcat(*free_syms) if free_syms else ca.MX(0, 1)
    xdot = ca.vertcat(*[solved[j] for j in range(len(ders))]) if ders else ca.MX(0, 1)
    z = ca.vertcat(*[solved[len(ders) + k] for k in range(len(algs))]) if algs else ca.MX(0, 1)
    q = ca.vertcat(*derived_exprs) if derived_exprs else ca.MX(0, 1)
    x0_list = []
    for s in casadi_model.states:
        start = s.start
        start = known_subst([start])[0] if _is_symbolic(start) else ca.MX(float(start))
        x0_list.append(start)
    x0 = ca.vertcat(*x0_list) if x0_list else ca.MX(0, 1)

    for name, expr in (("der(x)", xdot), ("outputs", z)):
        stray = [s.name() for s in ca.symvar(expr) if not any(ca.is_equal(s, k) for k in [t, *states, *inputs, *free_syms])]
        if stray:
            raise UnsupportedModelError(f"{model}: {name} depend on unresolved symbols {stray}")

    functions = {
        "ode": ca.Function("pyco_ode", [t, x, u, p], [xdot], ["t", "x", "u", "p"], ["xdot"]).expand(),
        "out": ca.Function("pyco_out", [t, x, u, p], [z], ["t", "x", "u", "p"], ["z"]).expand(),
        "derived": ca.Function("pyco_derived", [p], [q], ["p"], ["q"]).expand(),
        "init": ca.Function("pyco_init", [p], [x0], ["p"], ["x0"]).expand(),
    }

    outputs = set(casadi_model.outputs)
    dyn = ca.vertcat(xdot, z)

    def var(sym, causality, variability, start=None, unit=None, initial=None):
        desc, u_ = meta(sym.name())
        vmin, vmax, nominal = bounds(sym.name())
        return ModelVariable(sym.name(), desc, unit if unit is not None else u_, causality, variability, start,
                             vmin, vmax, initial, nominal)

    state_vars = []
    for s, start in zip(casadi_model.states, x0_list):
        # as in solve.py: a literal start value (or none, which is 0) is the state's initial value,
        # settable before initialization: initial="exact" with fixed = true, "approx" without (FMI
        # 2.0, section 2.2.7; fixed = false makes the start a guess). A start bound to parameters
        # is "calculated" from them. fmu.c cannot set a state's start: front_end.py hands such
        # models to the rumoca route, whose fmu_hybrid.c can.
        literal = None if ca.symvar(start) else float(ca.evalf(start))
        initial = None if literal is None else ("exact" if bool(s.fixed) else "approx")
        state_vars.append(var(s.symbol, "output" if s.symbol.name() in outputs else "local", "continuous",
                              literal, initial=initial))
    der_vars = [
        ModelVariable(f"der({v.name})", f"Time derivative of {v.name}", _der_unit(v.unit), "local", "continuous")
        for v in state_vars
    ]
    input_vars = [var(s.symbol, "input", "continuous", _to_float(known_subst([s.start])[0] if _is_symbolic(s.start) else s.start))
                  for s in casadi_model.inputs]
    alg_vars = [var(s, "output" if s.name() in outputs else "local", "continuous") for s in algs]
    par_vars = [
        var(s, "parameter", "tunable" if ca.depends_on(dyn, s) else "fixed", v)
        for s, v in zip(free_syms, free_vals)
    ]
    derived_vars = [var(s, "calculatedParameter", "tunable") for s in derived_syms]

    return FlatModel(
        name=model,
        description=cls.comment or "",
        source_text=source,
        states=state_vars,
        derivatives=der_vars,
        inputs=input_vars,
        algebraics=alg_vars,
        parameters=par_vars,
        derived=derived_vars,
        experiment=_experiment(cls),
        functions=functions,
    )
