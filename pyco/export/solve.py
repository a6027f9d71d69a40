"""A flat DAE (from :mod:`.flatten`) -> the explicit ODE that the C wrapper integrates.

Three steps, each refusing with the equation's line what it cannot do:

1. Parameters: bindings to literals are free parameters; bindings to other parameters, and
   ``final`` parameters, are calculated parameters; constants are substituted.
2. Derivatives of algebraic variables (``der(flange.s)`` in a damper connected to a mass): the
   variable is solved from the derivative-free equations as ``g(x, p, t)`` and ``der(g)`` is
   written by the chain rule in terms of ``der(x)``.  Anything needing more (true index
   reduction) is refused.
3. The square system in ``der(x)`` and the algebraic variables is ordered into blocks
   (a maximum matching and the strongly connected components of the dependency graph, in
   dependency order).  Each block must be linear in its unknowns (``J w = -r(0)``, a scalar
   division for 1x1 blocks, a linear solve for algebraic loops such as a mechanism's mass
   matrix); a non-linear block is refused.
"""

from __future__ import annotations

import dataclasses
import math
import re

import casadi as ca

from .flatten import Dae, DaeVariable
from .translate import Experiment, FlatModel, ModelVariable, _der_unit
from .unsupported import OMC_HINT, UnsupportedModelError

__all__ = ["solve", "experiment_of"]


def _const(expr) -> float | None:
    sx = ca.SX(expr)
    return float(ca.evalf(sx)) if sx.is_constant() else None


def _subst(exprs: list, syms: list, values: list) -> list:
    if not syms or not exprs:
        return list(exprs)
    out = ca.substitute([ca.SX(e) for e in exprs], list(syms), [ca.densify(ca.SX(v)) for v in values])
    return list(out)


def experiment_of(source: str) -> Experiment:
    """The ``experiment`` annotation's values, read from the source text."""
    match = re.search(r"experiment\s*\(([^)]*)\)", source)
    values: dict[str, float] = {}
    if match:
        for key, val in re.findall(r"(\w+)\s*=\s*([-+0-9.eE]+)", match.group(1)):
            try:
                values[key] = float(val)
            except ValueError:
                pass
    return Experiment(start_time=values.get("StartTime", 0.0), stop_time=values.get("StopTime", 1.0),
                      tolerance=values.get("Tolerance", 1e-10), step_size=values.get("Interval"))


def _where(lines: list, indices) -> str:
    found = sorted({lines[i] for i in indices if lines[i] is not None})
    return ", ".join(f"line {n}" for n in found) if found else "equations"


def _matching(incidence: list[list[int]], n_unknowns: int) -> list[int | None]:
    """Equation matched to each unknown (Kuhn's augmenting paths)."""
    match_of_unknown: list[int | None] = [None] * n_unknowns

    def augment(eq: int, seen: set[int]) -> bool:
        for j in incidence[eq]:
            if j in seen:
                continue
            seen.add(j)
            if match_of_unknown[j] is None or augment(match_of_unknown[j], seen):
                match_of_unknown[j] = eq
                return True
        return False

    for eq in range(len(incidence)):
        augment(eq, set())
    return match_of_unknown


def _blocks(incidence: list[list[int]], unknown_of_eq: list[int]) -> list[list[int]]:
    """Strongly connected components of equation dependencies, dependencies first (Tarjan)."""
    eq_of_unknown = {j: i for i, j in enumerate(unknown_of_eq)}
    edges = [[eq_of_unknown[j] for j in incidence[i] if j != unknown_of_eq[i]] for i in range(len(incidence))]
    index: dict[int, int] = {}
    low: dict[int, int] = {}
    stack: list[int] = []
    on_stack: set[int] = set()
    out: list[list[int]] = []
    counter = 0
    for root in range(len(edges)):
        if root in index:
            continue
        work = [(root, 0)]
        while work:
            v, k = work.pop()
            if k == 0:
                index[v] = low[v] = counter
                counter += 1
                stack.append(v)
                on_stack.add(v)
            if k < len(edges[v]):
                work.append((v, k + 1))
                w = edges[v][k]
                if w not in index:
                    work.append((w, 0))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                out.append(sorted(comp))
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[v])
    return out


def _solve_blocks(model: str, residuals: list, lines: list, unknowns: list) -> dict[int, ca.SX]:
    """Solve ``residuals(unknowns) = 0`` block by block; returns unknown index -> expression."""
    position = {u.name(): j for j, u in enumerate(unknowns)}
    incidence = [sorted({position[s.name()] for s in ca.symvar(r) if s.name() in position}) for r in residuals]
    for i, inc in enumerate(incidence):
        if not inc:
            raise UnsupportedModelError(
                f"{model}: {_where(lines, [i])}: the equation determines no unknown (the system is structurally singular)")
    match = _matching(incidence, len(unknowns))
    unmatched_unknowns = [unknowns[j].name() for j, e in enumerate(match) if e is None]
    if unmatched_unknowns:
        matched = {e for e in match if e is not None}
        free_eqs = [i for i in range(len(residuals)) if i not in matched]
        raise UnsupportedModelError(
            f"{model}: the system is structurally singular: no equation determines {', '.join(unmatched_unknowns)}"
            f" ({_where(lines, free_eqs)} determine nothing new); check the connections and equations")
    unknown_of_eq = [0] * len(residuals)
    for j, e in enumerate(match):
        unknown_of_eq[e] = j
    solved_syms: list[ca.SX] = []
    solved_vals: list[ca.SX] = []
    solution: dict[int, ca.SX] = {}
    for block in _blocks(incidence, unknown_of_eq):
        w_idx = [unknown_of_eq[i] for i in block]
        w = ca.vertcat(*[unknowns[j] for j in w_idx])
        r = ca.vertcat(*_subst([residuals[i] for i in block], solved_syms, solved_vals))
        jac = ca.jacobian(r, w)
        if ca.depends_on(jac, w):
            names = ", ".join(unknowns[j].name() for j in w_idx)
            what = f"the equation is non-linear in {names}" if len(block) == 1 else \
                f"a non-linear algebraic loop in {names}"
            raise UnsupportedModelError(
                f"{model}: {_where(lines, block)}: {what}, which pyco.export does not solve; {OMC_HINT}")
        if jac.is_constant():
            import numpy as np

            if np.linalg.matrix_rank(np.array(ca.DM(jac))) < len(block):
                names = ", ".join(unknowns[j].name() for j in w_idx)
                raise UnsupportedModelError(
                    f"{model}: {_where(lines, block)}: the algebraic loop in {names} is singular "
                    "(its equations are linearly dependent): check the equations")
        rest = ca.substitute(r, w, ca.SX.zeros(w.shape))
        if len(block) == 1:
            values = [-rest / jac]
        else:
            sol = -ca.solve(jac, rest)
            values = [sol[k] for k in range(len(block))]
        for j, v in zip(w_idx, values):
            solution[j] = v
            solved_syms.append(unknowns[j])
            solved_vals.append(v)
    return solution


def solve(dae: Dae, source_text: str) -> FlatModel:
    """Turn the flat DAE into the explicit ODE and metadata :mod:`.codegen` and fmu.c expect.

    Parameters
    ----------
    dae:
        The flattened model.
    source_text:
        The Modelica source (shipped in the FMU, and read for the experiment annotation).
    """
    name = dae.name
    live = [v for v in dae.variables if not v.structural]
    states = [v for v in live if v.kind == "state"]
    algs = [v for v in live if v.kind == "algebraic"]
    inputs = [v for v in live if v.kind == "input"]
    params = [v for v in live if v.kind == "parameter"]
    consts = [v for v in live if v.kind == "constant"]

    # Constants, then parameters: free (literal value), derived (depends on parameters, or final).
    const_syms = [c.symbol for c in consts]
    const_vals = [c.value for c in consts]
    for _ in range(len(consts) + 1):
        new = _subst(const_vals, const_syms, const_vals)
        if all(ca.is_equal(ca.SX(a), ca.SX(b), 50) for a, b in zip(new, const_vals)):
            break
        const_vals = new
    free: list[DaeVariable] = []
    free_vals: list[float] = []
    derived: list[DaeVariable] = []
    derived_exprs: list[ca.SX] = []
    for p in params:
        value = p.value if p.value is not None else p.start
        if value is None:
            raise UnsupportedModelError(f"{name}: line {p.line}: parameter {p.name} has no value: give it a binding (= value)")
        value = _subst([value], const_syms, const_vals)[0]
        number = _const(value)
        if number is not None and not p.final:
            if not math.isfinite(number):
                raise UnsupportedModelError(f"{name}: line {p.line}: parameter {p.name} evaluates to {number}")
            free.append(p)
            free_vals.append(number)
        else:
            derived.append(p)
            derived_exprs.append(value)
    derived_syms = [d.symbol for d in derived]
    for _ in range(len(derived) + 1):
        new = _subst(derived_exprs, derived_syms, derived_exprs)
        if all(ca.is_equal(ca.SX(a), ca.SX(b), 100) for a, b in zip(new, derived_exprs)):
            break
        derived_exprs = new
    else:
        raise UnsupportedModelError(f"{name}: parameter bindings refer to each other in a cycle")
    free_syms = [p.symbol for p in free]
    known_names = {s.name() for s in free_syms}
    for d, expr in zip(derived, derived_exprs):
        stray = [s.name() for s in ca.symvar(ca.SX(expr)) if s.name() not in known_names]
        if stray:
            raise UnsupportedModelError(f"{name}: line {d.line}: parameter {d.name} depends on {stray}, which are not parameters")

    # min/max of the values known at export time: a violated bound is an error in the model.
    for p, value in [*zip(free, free_vals), *((d, _const(e)) for d, e in zip(derived, derived_exprs))]:
        if value is None:
            continue
        if (p.min is not None and value < p.min) or (p.max is not None and value > p.max):
            raise UnsupportedModelError(
                f"{name}: line {p.line}: parameter {p.name} = {value:g} is outside its range "
                f"[{p.min if p.min is not None else '-inf'}, {p.max if p.max is not None else 'inf'}]")

    def known(exprs: list) -> list:
        exprs = _subst(exprs, const_syms, const_vals)
        return _subst(exprs, derived_syms, derived_exprs)

    residuals = known(dae.residuals)
    lines = list(dae.residual_lines)
    t = dae.time
    u = [i.symbol for i in inputs]

    # Step 2: a "state" that the derivative-free equations already determine (a damper's flange
    # connected to a mass, the far side of a lever) is an algebraic variable, and the der() of an
    # algebraic variable follows by the chain rule from its solution g(x, u, p, t).  Repeated until
    # nothing changes: a substituted der() can make another equation derivative-free (v2 = r*v1
    # behind a lever), which demotes the next state.  States with fixed=true are kept first, so the
    # user's choice of states wins.
    all_der_names = {d.name() for d in dae.der.values()}
    def usable(candidates) -> list:
        """Equations whose der() are of candidate states only: they can determine a variable."""
        allowed_ders = {dae.der[c.name].name() for c in candidates}
        return [r for r in residuals
                if all(v.name() in allowed_ders for v in ca.symvar(r) if v.name() in all_der_names)]

    for _ in range(2 * len(states) + 2):
        pure = usable(states)
        state_ders = [dae.der[c.name] for c in states]
        kept: list[DaeVariable] = []
        demoted: list[DaeVariable] = []
        for s in sorted(states, key=lambda v: (not v.fixed, states.index(v))):
            undecided = [c.symbol for c in states if c not in kept]
            solved = _explicit_chain(name, pure, [a.symbol for a in algs] + undecided + state_ders)
            if s.symbol.name() in solved:
                if s.fixed and s.start is not None:
                    _check_consistent_start(name, s, solved[s.symbol.name()], kept, known, free_syms, free_vals, t)
                demoted.append(s)
            else:
                kept.append(s)
        states = [s for s in states if s in kept]
        algs = algs + [s for s in dae.variables if s in demoted]
        x = [s.symbol for s in states]
        xdot = [dae.der[s.name] for s in states]
        z = [a.symbol for a in algs]
        used = {s.name() for r in residuals for s in ca.symvar(r)}
        needed = [a for a in algs if dae.der[a.name].name() in used]
        if not needed and not demoted:
            break
        if not needed:
            continue
        g = _explicit_chain(name, usable(states), z + xdot)
        der_syms, der_vals = [], []
        for a in needed:
            expr = g.get(a.symbol.name())
            if expr is None:
                raise UnsupportedModelError(
                    f"{name}: der({a.name}) is used but {a.name} is not a function of the states alone "
                    f"(the model needs index reduction, which pyco.export does not do); {OMC_HINT}")
            if u and ca.depends_on(expr, ca.vertcat(*u)):
                raise UnsupportedModelError(
                    f"{name}: der({a.name}) would need the time derivative of an input; {OMC_HINT}")
            dval = ca.jtimes(expr, ca.vertcat(*x), ca.vertcat(*xdot)) if x else ca.SX(0)
            der_syms.append(dae.der[a.name])
            der_vals.append(dval + ca.jacobian(expr, t))
        residuals = _subst(residuals, der_syms, der_vals)

    unknowns = xdot + z
    if len(residuals) != len(unknowns):
        raise UnsupportedModelError(
            f"{name}: {len(residuals)} equations for {len(unknowns)} unknowns: the system is not square")
    solution = _solve_blocks(name, residuals, lines, unknowns) if unknowns else {}
    xdot_expr = [solution[j] for j in range(len(xdot))]
    z_expr = [solution[len(xdot) + k] for k in range(len(z))]

    c = [r[0] for r in dae.relations]
    allowed = {s.name() for s in [t, *x, *u, *free_syms, *c]}
    for what, exprs in (("der(x)", xdot_expr), ("the algebraic variables", z_expr)):
        stray = sorted({s.name() for e in exprs for s in ca.symvar(ca.SX(e)) if s.name() not in allowed})
        if stray:
            raise UnsupportedModelError(f"{name}: {what} depend on unresolved symbols {stray}")

    x0 = []
    for s in states:
        start = ca.SX(0) if s.start is None else known([s.start])[0]
        stray = [v.name() for v in ca.symvar(ca.SX(start)) if v.name() not in known_names]
        if stray:
            raise UnsupportedModelError(f"{name}: line {s.line}: the start value of {s.name} depends on {stray}, "
                                        "which are not parameters")
        x0.append(start)

    _check_fixed_non_states(name, [a for a in algs if a.kind == "algebraic"], z_expr, states, x0, u, c, known,
                            free_syms, free_vals, t)

    def vec(items):
        return ca.vertcat(*items) if items else ca.SX(0, 1)

    T, X, U, P = t, vec(x), vec(u), vec(free_syms)
    functions = {
        "derived": ca.Function("pyco_derived", [P], [vec(derived_exprs)], ["p"], ["q"]),
        "init": ca.Function("pyco_init", [P], [vec(x0)], ["p"], ["x0"]),
    }
    functions.update(_event_functions(name, dae, states, algs, xdot_expr, z_expr, known, T, X, U, P, allowed))
    dyn = ca.vertcat(vec(xdot_expr), vec(z_expr), *known([r[1] for r in dae.relations] + [a[2] for a in dae.actions]))

    def var(v: DaeVariable, causality: str, variability: str, start=None) -> ModelVariable:
        return ModelVariable(v.name, v.description, v.unit, causality, variability, start, v.min, v.max,
                             nominal=v.nominal)

    state_vars = []
    for s, start in zip(states, x0):
        # a literal start value can be set before initialization; one bound to parameters follows them
        literal = _const(start)
        v = var(s, "output" if s.causality == "output" else "local", "continuous", literal)
        if literal is not None:
            v = dataclasses.replace(v, initial="exact" if s.fixed else "approx")
        state_vars.append(v)
    der_vars = [ModelVariable(f"der({v.name})", f"Time derivative of {v.name}", _der_unit(v.unit), "local", "continuous")
                for v in state_vars]
    input_vars = []
    for i in inputs:
        start = 0.0 if i.start is None else _const(known([i.start])[0])
        if start is None:
            raise UnsupportedModelError(f"{name}: line {i.line}: the start value of input {i.name} must be a number")
        input_vars.append(var(i, "input", "continuous", start))
    alg_vars = [var(a, "output" if a.causality == "output" else "local", "continuous") for a in algs]
    par_vars = [var(p, "parameter", "tunable" if ca.depends_on(dyn, p.symbol) else "fixed", val)
                for p, val in zip(free, free_vals)]
    derived_vars = [var(d, "calculatedParameter", "fixed" if d.final else "tunable") for d in derived]
    return FlatModel(
        name=name, description=dae.description, source_text=source_text,
        states=state_vars, derivatives=der_vars, inputs=input_vars, algebraics=alg_vars,
        parameters=par_vars, derived=derived_vars, experiment=experiment_of(source_text), functions=functions,
        front_end="rumoca", event_indicators=len(c),
    )


def _check_consistent_start(name, s: DaeVariable, value, kept, known, free_syms, free_vals, t) -> None:
    """A state the equations determine may keep fixed=true only if its start agrees with them."""
    syms = [*free_syms, t, *(k.symbol for k in kept)]
    starts = [known([k.start if k.start is not None else ca.SX(0)])[0] for k in kept]
    vals = [*(ca.SX(v) for v in free_vals), ca.SX(0), *_subst(starts, free_syms, free_vals)]
    got, want = (_const(_subst([e], syms, vals)[0]) for e in (value, known([s.start])[0]))
    if got is not None and want is not None and abs(got - want) > 1e-9 * (1 + abs(want)):
        raise UnsupportedModelError(
            f"{name}: line {s.line}: {s.name} has start = {want:g} with fixed = true, but the equations fix it "
            f"to {got:g} from the other states' start values: make them agree, or drop fixed = true")


def _check_fixed_non_states(name, algs, z_expr, states, x0, u, c, known, free_syms, free_vals, t) -> None:
    """``fixed = true`` on a variable that is not a state asks ``v = start`` at initialization.

    The FMU starts only its states (from their own start values), so such a start would be dropped
    without a word (``Real T(start = 300, fixed = true); U = C*T; der(U) = Q;`` started U at 0).
    It is accepted only where it changes nothing: the equations give the variable its start value
    from start values that are themselves fixed (checked at the parameters' values and at perturbed
    ones). Otherwise refused, naming the state to give the start value to.
    """
    fixed_states = {s.symbol.name() for s in states if s.fixed}
    syms = [*free_syms, t, *(s.symbol for s in states)]
    for a, expr in zip(algs, z_expr):
        if not a.fixed:
            continue
        expr = ca.SX(expr)
        want = known([a.start if a.start is not None else ca.SX(0)])[0]
        deps = [s for s in states if ca.depends_on(expr, s.symbol)]
        free_of_inputs = not (u and ca.depends_on(expr, ca.vertcat(*u))) and not (c and ca.depends_on(expr, ca.vertcat(*c)))
        gaps = []
        for scale, shift in ((1.0, 0.0), (1.37, 0.11)):  # defaults at t = 0, then perturbed parameters and time
            p = [ca.SX(v * scale + shift) for v in free_vals]
            x_start = _subst(x0, free_syms, p)
            got, wanted = (_const(_subst([e], syms, [*p, ca.SX(shift), *x_start])[0]) for e in (expr, want))
            gaps.append((got, wanted))
        start = gaps[0][1]
        shown = f"start = {start:g}" if start is not None else "a start value"
        consistent = free_of_inputs and all(g is not None and w is not None and abs(g - w) <= 1e-9 * (1 + abs(w))
                                            for g, w in gaps)
        if consistent and all(s.symbol.name() in fixed_states for s in deps):
            continue
        carriers = ", ".join(s.name for s in deps)
        if free_of_inputs and all(s.symbol.name() in fixed_states for s in deps):
            got = gaps[0][0]
            fix = f"to {got:g}" if got is not None and got != start else "differently at other parameter values or start times"
            frm = f"from the start values of {carriers}" if deps else "from the parameters"
            raise UnsupportedModelError(
                f"{name}: line {a.line}: {a.name} has {shown} with fixed = true, but {a.name} is not a state and the "
                f"equations fix it {fix} {frm}: make them agree, or drop fixed = true on {a.name}")
        target = f"the state {carriers}" if len(deps) == 1 else (f"the states {carriers}" if deps else "a state")
        raise UnsupportedModelError(
            f"{name}: line {a.line}: {a.name} has {shown} with fixed = true, but {a.name} is not a state"
            f"{f' (the equations compute it from {target})' if deps else ''} and pyco.export starts only states, "
            f"so this start would be ignored: give {target} the start value that matches it (with fixed = true) "
            f"and drop fixed = true on {a.name}")


def _explicit_chain(model: str, residuals: list, z: list) -> dict[str, ca.SX]:
    """Unknowns ``z`` solvable one at a time (linearly) from ``residuals``, in terms of the rest.

    Propagation: an equation with one unsolved unknown left is solved for it, which may leave
    one unknown in others; each equation is substituted once, when it is used.
    """
    zset = {s.name(): s for s in z}
    names = [{v.name() for v in ca.symvar(r)} for r in residuals]
    left = [{n for n in ns if n in zset} for ns in names]
    users: dict[str, list[int]] = {}
    for i, ns in enumerate(left):
        for n in ns:
            users.setdefault(n, []).append(i)
    solved: dict[str, ca.SX] = {}
    queue = [i for i, ns in enumerate(left) if len(ns) == 1]
    while queue:
        i = queue.pop(0)
        if len(left[i]) != 1:
            continue
        (wname,) = left[i]
        inside = [n for n in names[i] if n in solved]
        r = ca.substitute(residuals[i], ca.vertcat(*[zset[n] for n in inside]),
                          ca.vertcat(*[solved[n] for n in inside])) if inside else residuals[i]
        w = zset[wname]
        slope = ca.jacobian(r, w)
        if ca.depends_on(slope, w) or slope.nnz() == 0:
            continue
        solved[wname] = ca.densify(-ca.substitute(r, w, ca.SX(0)) / slope)
        for j in users[wname]:
            left[j].discard(wname)
            if len(left[j]) == 1:
                queue.append(j)
    return solved


def _event_functions(name, dae: Dae, states, algs, xdot_expr, z_expr, known, T, X, U, P, allowed) -> dict:
    """``pyco_*`` with the frozen relations ``c`` as a fifth input, the indicators and the reinit map.

    ``ind(t, x, u, p, c) = g`` (``c_k = g_k > 0`` after an event); ``jump(t, x, u, p, c_old, c_new)``
    is the state after the when-clauses whose relation just became true have applied their reinit().
    """
    c = [r[0] for r in dae.relations]
    C = ca.vertcat(*c) if c else ca.SX(0, 1)
    c_old = ca.SX.sym("c_old", len(c))
    der_syms = [dae.der[s.name] for s in states]
    z_syms = [a.symbol for a in algs]

    def resolved(exprs: list, line) -> list:
        exprs = known(exprs)
        exprs = _subst(exprs, z_syms + der_syms, list(z_expr) + list(xdot_expr))
        stray = sorted({v.name() for e in exprs for v in ca.symvar(ca.SX(e)) if v.name() not in allowed})
        if stray:
            raise UnsupportedModelError(f"{name}: line {line}: an event depends on {stray}, which are not solved")
        return exprs

    g = [resolved([gk], line)[0] for _, gk, line in dae.relations]
    state_index = {s.name: j for j, s in enumerate(states)}
    x_new = [X[j] for j in range(len(states))]
    for trigger, state, value, line in dae.actions:
        if state not in state_index:
            raise UnsupportedModelError(f"{name}: line {line}: reinit({state}, ...) of a variable that is not a state")
        k = next(i for i, ci in enumerate(c) if ca.is_equal(ci, trigger))
        j = state_index[state]
        fired = ca.logic_and(C[k], ca.logic_not(c_old[k]))
        x_new[j] = ca.if_else(fired, resolved([value], line)[0], x_new[j])
    vec = lambda items: ca.vertcat(*items) if items else ca.SX(0, 1)  # noqa: E731
    return {
        "ode": ca.Function("pyco_ode", [T, X, U, P, C], [vec(xdot_expr)], ["t", "x", "u", "p", "c"], ["xdot"]),
        "out": ca.Function("pyco_out", [T, X, U, P, C], [vec(z_expr)], ["t", "x", "u", "p", "c"], ["z"]),
        "ind": ca.Function("pyco_ind", [T, X, U, P, C], [vec(g)], ["t", "x", "u", "p", "c"], ["g"]),
        "jump": ca.Function("pyco_jump", [T, X, U, P, c_old, C], [vec(x_new)], ["t", "x", "u", "p", "c_old", "c"], ["x_new"]),
    }
