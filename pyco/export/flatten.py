"""rumoca's flattening, read into scalar CasADi residuals with every declaration's metadata.

rumoca (a Modelica compiler in Rust, Apache-2.0) resolves types, ``extends``, modifiers,
connectors (``connect`` with ``flow``), arrays, ``for`` equations and functions, and hands over
the flat DAE as an expression graph (``Model.to_dict("dae")``).  This module walks that graph
into CasADi SX expressions, one scalar per array element (``x[1]``, ``x[2]``, as FMI 2.0 names
them), and keeps what ``modelDescription.xml`` needs: causality, units, descriptions, min/max,
start, fixed and ``final``.

Anything in the graph this module does not know is refused with the source line, never
guessed: the graph's layout is checked (every operand and subscript consumed exactly once).
"""

from __future__ import annotations

import itertools
import math
import re
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from .unsupported import OMC_HINT, UnsupportedModelError

__all__ = ["DaeVariable", "Dae", "flatten"]



@dataclass
class DaeVariable:
    """One scalar of the flat model (an array element is one scalar)."""

    name: str
    kind: str  # state | algebraic | input | parameter | constant
    causality: str  # input | output | local | parameter
    symbol: ca.SX
    description: str = ""
    unit: str | None = None
    min: float | None = None
    max: float | None = None
    nominal: float | None = None
    start: ca.SX | None = None  # an expression of parameters
    fixed: bool | None = None
    final: bool = False
    structural: bool = False  # evaluated at export (array sizes); not exported
    value: ca.SX | None = None  # binding of a parameter or constant
    line: int | None = None


@dataclass
class Dae:
    """``0 = residuals(der(x), z, x, u, p, t, c)`` in scalar SX, with its variables.

    ``c`` are the relations that generate events, frozen between events: ``relations[k] =
    (c_k, g_k, line)`` with ``c_k = g_k > 0`` at events; ``actions`` are the ``reinit``s of
    when-clauses: ``(c_k, state name, value, line)``, applied when ``c_k`` becomes true.
    """

    name: str
    description: str
    variables: list[DaeVariable]
    der: dict[str, ca.SX]  # state (or differentiated algebraic) name -> its der() symbol
    residuals: list[ca.SX]
    residual_lines: list[int | None]
    time: ca.SX
    relations: list[tuple[ca.SX, ca.SX, int | None]] = field(default_factory=list)
    actions: list[tuple[ca.SX, str, ca.SX, int | None]] = field(default_factory=list)


_UNARY = {"negate": lambda a: -a, "not": lambda a: ca.logic_not(a)}
_BINARY = {
    "add": lambda a, b: a + b,
    "subtract": lambda a, b: a - b,
    "elem_add": lambda a, b: a + b,
    "elem_subtract": lambda a, b: a - b,
    "elem_multiply": lambda a, b: a * b,
    "elem_divide": lambda a, b: a / b,
    "divide": lambda a, b: a / b,
    "power": lambda a, b: a**b,
    "elem_power": lambda a, b: a**b,
    "greater": lambda a, b: a > b,
    "greater_equal": lambda a, b: a >= b,
    "less": lambda a, b: a < b,
    "less_equal": lambda a, b: a <= b,
    "equal": lambda a, b: a == b,
    "not_equal": lambda a, b: a != b,
    "and": lambda a, b: ca.logic_and(a, b),
    "or": lambda a, b: ca.logic_or(a, b),
}
_ELEMENTWISE = {
    "sin": ca.sin, "cos": ca.cos, "tan": ca.tan, "asin": ca.asin, "acos": ca.acos, "atan": ca.atan,
    "sinh": ca.sinh, "cosh": ca.cosh, "tanh": ca.tanh, "exp": ca.exp, "log": ca.log,
    "log10": lambda a: ca.log(a) / math.log(10), "sqrt": ca.sqrt, "abs": ca.fabs, "sign": ca.sign,
}


_RELATIONS = {"greater", "greater_equal", "less", "less_equal", "equal", "not_equal"}
_IN_ACTION = "in_action"  # env flag: evaluating a reinit() value, where pre(state) is allowed
_NO_EVENT = "no_event"  # env flag: inside noEvent()/smooth()/a function, relations are plain
_CALL_AT = "call_at"  # env key: the node of the function call being inlined


def _is_array(v) -> bool:
    return isinstance(v, np.ndarray)


def _map(f, *args):
    """Apply a scalar function elementwise, broadcasting arrays the Modelica way."""
    if not any(_is_array(a) for a in args):
        return f(*args)
    arrays = np.broadcast_arrays(*[a if _is_array(a) else np.array(a, dtype=object) for a in args])
    out = np.empty(arrays[0].shape, dtype=object)
    for idx in np.ndindex(out.shape):
        out[idx] = f(*[a[idx] for a in arrays])
    return out


def _multiply(a, b):
    if _is_array(a) and _is_array(b):
        if a.ndim == 1 and b.ndim == 1:
            return sum((x * y for x, y in zip(a, b)), ca.SX(0))
        return np.dot(a, b)
    return _map(lambda x, y: x * y, a, b)


def _number(value, what: str, line) -> float:
    """A structural value (an index, a loop bound) as a number: it must not depend on variables."""
    sx = ca.SX(value)
    if not sx.is_constant():
        raise UnsupportedModelError(f"line {line}: {what} depends on a variable or a tunable parameter; {OMC_HINT}")
    return float(ca.evalf(sx))


class _Graph:
    """Evaluates rumoca's expression nodes into SX scalars or numpy object arrays of SX."""

    def __init__(self, storage: dict, symbols: dict[int, object], ders: dict[int, object], time: ca.SX, line_of):
        expr = storage["expressions"]
        self.nodes = expr["nodes"]
        self.provenance = expr.get("provenance", [])
        self.line_of = line_of
        self.symbols, self.ders, self.time = symbols, ders, time
        self.functions = storage.get("functions", [])
        self.domains = storage.get("domains", [])
        self.operands: dict[int, list[int]] = {}
        self.subscripts: dict[int, list[dict]] = {}
        k = s = 0
        for i, node in enumerate(self.nodes):
            body = next(iter(node.values())) if isinstance(node, dict) else None
            if isinstance(body, dict):
                n = body.get("operand_count")
                if n:
                    self.operands[i] = expr["operands"][k:k + n]
                    k += n
                n = body.get("subscript_count")
                if n:
                    self.subscripts[i] = [sub["kind"] for sub in expr["subscripts"][s:s + n]]
                    s += n
        if k != len(expr["operands"]) or s != len(expr["subscripts"]):
            raise UnsupportedModelError("rumoca's expression graph has a layout pyco.export does not read; "
                                        f"check the pinned rumoca version, or {OMC_HINT}")
        self.cache: dict[int, object] = {}
        # relations that generate events: frozen between events as the discrete symbols c[k],
        # with the indicator g[k] (c[k] = g[k] > 0) that the FMU watches for sign changes
        self.relations: list[tuple[ca.SX, ca.SX, int | None]] = []
        self._relation_keys: dict[str, int] = {}
        self.continuous: set[str] = set()  # names of time, states, algebraics, inputs, der()
        self.active_calls: list[int] = []  # the functions being inlined, outermost first

    def line(self, i: int):
        try:
            return self.line_of(self.provenance[i]["span"]["start"])
        except (IndexError, KeyError, TypeError):
            return None

    def refuse(self, i: int, what: str):
        raise UnsupportedModelError(f"line {self.line(i)}: {what} is not supported by pyco.export; {OMC_HINT}")

    def eval(self, i: int, env: dict | None = None):
        """Value of node ``i``; ``env`` binds for-loop binders and function values."""
        if not env and i in self.cache:
            return self.cache[i]
        value = self._eval(i, env or {})
        if not env:
            self.cache[i] = value
        return value

    def _eval(self, i: int, env: dict):
        if not 0 <= i < len(self.nodes):  # rumoca's residual of a mod() points past its expressions
            raise UnsupportedModelError(f"an expression pyco.export cannot read (rumoca's IR refers to expression {i} of "
                                        f"{len(self.nodes)}) is not supported; {OMC_HINT}")
        node = self.nodes[i]
        if node == {"coordinate": "time"} or node == "time":
            return self.time
        (kind, body), = node.items()
        ops = self.operands.get(i, [])
        ev = lambda j: self.eval(j, env)  # noqa: E731
        if kind == "literal":
            (_, value), = body.items()
            if isinstance(value, bool) or isinstance(value, (int, float)):
                return ca.SX(float(value))
            self.refuse(i, f"a literal {value!r}")
        if kind == "coordinate":
            (ck, cv), = body.items()
            if ck == "derivative":
                if cv not in self.ders:
                    self.refuse(i, "der() of this expression")
                return self.ders[cv]
            if ck == "pre_state":
                if not env.get(_IN_ACTION):
                    self.refuse(i, "pre() outside a reinit()")
                return self.symbols[cv]
            if ck == "binder":
                return env[("binder", cv["domain"], cv["ordinal"])]
            if ck == "function_parameter":
                key = ("param", cv["function"], cv["ordinal"])
                if key not in env:  # e.g. a call (a, b) = f(x) of a function with several outputs
                    self.refuse(env.get(_CALL_AT, i), "a function call with several outputs")
                return env[key]
            if cv in self.symbols:
                return self.symbols[cv]
            self.refuse(i, f"a reference of kind {ck}")
        if kind == "function_value":
            key = ("value", body["function"], body["value"])
            if key not in env:
                self.refuse(i, "a function variable read before it is assigned")
            return env[key]
        if kind == "unary":
            op = _UNARY.get(body["operator"])
            if op is None:
                self.refuse(i, f"operator {body['operator']}")
            return _map(op, ev(body["operand"]))
        if kind == "binary":
            name = body["operator"]
            a, b = ev(body["lhs"]), ev(body["rhs"])
            if name == "multiply":
                return _multiply(a, b)
            if name == "power" and (_is_array(a) or _is_array(b)):
                return self._matrix_power(i, body, a, b)
            if name in _RELATIONS and not env.get(_NO_EVENT):
                frozen = self._relation(i, name, a, b)
                if frozen is not None:
                    return frozen
            op = _BINARY.get(name)
            if op is None:
                self.refuse(i, f"operator {name}")
            return _map(op, a, b)
        if kind == "conditional":
            # operands: condition, value, [condition, value]..., else-value
            *pairs, other = [ev(j) for j in ops]
            value = other
            for c, v in reversed(list(zip(pairs[0::2], pairs[1::2]))):
                value = _map(lambda cc, vv, ee: ca.if_else(cc, vv, ee), c, v, value)
            return value
        if kind == "array":
            items = [ev(j) for j in ops]
            return np.array(items, dtype=object) if not any(_is_array(x) for x in items) else np.stack(items)
        if kind == "index":
            base = ev(body["base"])
            if not _is_array(base):
                self.refuse(i, "indexing a scalar")
            idx = []
            for sub in self.subscripts[i]:
                if sub == "whole":  # x[:, 1]: the whole dimension
                    if len(idx) >= base.ndim:
                        self.refuse(i, "more subscripts than the array has dimensions")
                    idx.append(slice(None))
                    continue
                (sk, sv), = sub.items() if isinstance(sub, dict) else ((sub, None),)
                if sk != "index":
                    what = "a range subscript such as x[2:n]" if sk == "slice" else f"a {sk} subscript"
                    self.refuse(i, f"{what} (a slice; a whole dimension x[:, 1] and single indices are supported)")
                if len(idx) >= base.ndim:
                    self.refuse(i, "more subscripts than the array has dimensions")
                k = _number(ev(sv), "an array index", self.line(i))
                if k != int(k) or not 1 <= k <= base.shape[len(idx)]:
                    raise UnsupportedModelError(f"line {self.line(i)}: array index {k:g} is out of range 1..{base.shape[len(idx)]}")
                idx.append(int(k) - 1)
            return base[tuple(idx)]
        if kind == "comprehension":  # {body for i in a:b}; rumoca writes a for-loop sum as sum() of one
            return self._comprehension(i, body, env)
        if kind == "array_update":  # y[k] := v in a function: a copy of y with element k replaced
            return self._array_update(i, body, env)
        if kind == "builtin":
            if body["builtin"] in ("no_event", "smooth"):
                quiet = {**env, _NO_EVENT: True}
                return self._builtin(i, body["builtin"], [self.eval(j, quiet) for j in ops])
            return self._builtin(i, body["builtin"], [ev(j) for j in ops])
        if kind == "call":
            return self._call(i, body, [ev(j) for j in ops])
        if kind == "runtime_quotient_owner":  # mod(), rem(), div(): an integer quotient that changes at events
            self.refuse(i, f"the built-in {body.get('builtin', 'mod')}()")
        self.refuse(i, f"an expression of kind {kind}")

    def _binder_values(self, i: int, d: int) -> list[list[tuple[tuple, ca.SX]]]:
        """Per binder of domain ``d`` (outermost first), its ``(env key, value)`` for each value of its range."""
        levels = []
        for o, b in enumerate(self.domains[d]["domain"]["binders"]):
            if not all(isinstance(b.get(key), int) for key in ("lower", "upper", "step")) or b["step"] == 0:
                self.refuse(i, f"a for-loop or array constructor whose range is not constant ({b.get('display_name')})")
            values = range(int(b["lower"]), int(b["upper"]) + (1 if b["step"] > 0 else -1), int(b["step"]))
            levels.append([(("binder", d, o), ca.SX(float(v))) for v in values])
        return levels

    def _comprehension(self, i: int, body: dict, env: dict):
        levels = self._binder_values(i, body["domain"])
        if any(not level for level in levels):
            self.refuse(i, "an empty for-loop range or array constructor")
        items = [self.eval(body["body"], {**env, **dict(combo)}) for combo in itertools.product(*levels)]
        shape = [len(level) for level in levels]
        if any(_is_array(x) for x in items):
            if len({x.shape if _is_array(x) else () for x in items}) != 1:
                self.refuse(i, "an array constructor whose elements differ in size")
            return np.stack(items).reshape(shape + list(items[0].shape))
        return np.array(items, dtype=object).reshape(shape)

    def _array_update(self, i: int, body: dict, env: dict):
        base = self.eval(body["base"], env)
        value = self.eval(body["value"], env)
        if not _is_array(base):
            self.refuse(i, "an indexed assignment to a scalar")
        idx = []
        for sub in self.subscripts.get(i, []):
            if sub == "whole":
                idx.append(slice(None))
                continue
            (sk, sv), = sub.items() if isinstance(sub, dict) else ((sub, None),)
            if sk != "index" or len(idx) >= base.ndim:
                self.refuse(i, "an assignment to a slice of an array in a function")
            k = _number(self.eval(sv, env), "an array index", self.line(i))
            if k != int(k) or not 1 <= k <= base.shape[len(idx)]:
                raise UnsupportedModelError(f"line {self.line(i)}: array index {k:g} is out of range 1..{base.shape[len(idx)]}")
            idx.append(int(k) - 1)
        out = base.copy()
        target = out[tuple(idx)]
        if _is_array(target):
            out[tuple(idx)] = _as_array(value, list(target.shape), f"line {self.line(i)}: an assignment")
        elif _is_array(value):
            self.refuse(i, "an array assigned to one element")
        else:
            out[tuple(idx)] = value
        return out

    def _matrix_power(self, i: int, body: dict, a, b):
        """``A^k`` of a square matrix: the matrix power (MLS §10.6.8), ``A^0`` the identity.

        Only a literal non-negative Integer ``k`` is read (repeated products); anything else is
        refused, never mapped element-wise (that is ``.^``).
        """
        rhs = self.nodes[body["rhs"]] if 0 <= body["rhs"] < len(self.nodes) else None
        literal = rhs.get("literal") if isinstance(rhs, dict) else None
        k = literal.get("integer") if isinstance(literal, dict) else None
        if _is_array(b):
            self.refuse(i, "'^' with an array exponent (write .^ for an element-wise power)")
        if a.ndim != 2 or a.shape[0] != a.shape[1]:
            self.refuse(i, f"'^' of an array of size {list(a.shape)} (the matrix power needs a square matrix; "
                           "write .^ for an element-wise power)")
        if isinstance(k, bool) or not isinstance(k, int) or k < 0:
            self.refuse(i, "the matrix power A^k with an exponent that is not a literal non-negative Integer "
                           "(write the products out, or .^ for an element-wise power)")
        if k == 0:
            return np.array([[ca.SX(float(r == c)) for c in range(a.shape[0])] for r in range(a.shape[0])], dtype=object)
        out = a
        for _ in range(k - 1):
            out = np.dot(out, a)
        return out

    def _relation(self, i: int, op: str, a, b):
        """The discrete symbol of relation ``a op b`` if it depends on time or variables, else None."""
        if _is_array(a) or _is_array(b):
            self.refuse(i, "a relation between arrays")
        g = (a - b) if op in ("greater", "greater_equal") else (b - a)
        if op in ("equal", "not_equal"):
            self.refuse(i, "== or <> on a continuous variable (it needs events)")
        g = ca.SX(g)
        if not any(v.name() in self.continuous for v in ca.symvar(g)):
            return None
        key = f"{op}:{g}"
        if key not in self._relation_keys:
            self._relation_keys[key] = len(self.relations)
            k = len(self.relations)
            self.relations.append((ca.SX.sym(f"c{k}"), g, i))
        return self.relations[self._relation_keys[key]][0]

    def _builtin(self, i: int, name: str, args: list):
        if name in _ELEMENTWISE:
            return _map(_ELEMENTWISE[name], *args)
        if name in ("smooth",):
            return args[1]
        if name in ("no_event",):
            return args[0]
        if name in ("min", "max"):
            f = ca.fmin if name == "min" else ca.fmax
            if len(args) == 1 and _is_array(args[0]):
                flat = list(args[0].flat)
                out = flat[0]
                for x in flat[1:]:
                    out = f(out, x)
                return out
            return _map(f, *args)
        if name == "atan2":
            return _map(ca.atan2, *args)
        if name == "sum":
            return sum(args[0].flat, ca.SX(0)) if _is_array(args[0]) else args[0]
        if name == "product":
            out = ca.SX(1)
            for x in (args[0].flat if _is_array(args[0]) else [args[0]]):
                out = out * x
            return out
        if name == "size":  # also what x[end] becomes
            if not args or not _is_array(args[0]):
                self.refuse(i, "size() of a scalar")
            shape = args[0].shape
            if len(args) == 1:
                return np.array([ca.SX(float(d)) for d in shape], dtype=object)
            k = _number(args[1], "the dimension in size()", self.line(i))
            if k != int(k) or not 1 <= k <= len(shape):
                raise UnsupportedModelError(f"line {self.line(i)}: size() of dimension {k:g} of an array with "
                                            f"{len(shape)} dimension(s)")
            return ca.SX(float(shape[int(k) - 1]))
        if name == "transpose":
            return args[0].T
        if name in ("fill", "zeros", "ones", "identity"):
            value, sizes = {"fill": (args[:1], args[1:]), "zeros": ([ca.SX(0)], args),
                            "ones": ([ca.SX(1)], args), "identity": ([None], args * 2)}[name]
            dims = [int(_number(a, f"a size in {name}()", self.line(i))) for a in sizes]
            if name == "identity":
                return np.array([[ca.SX(float(r == c)) for c in range(dims[0])] for r in range(dims[0])], dtype=object)
            if _is_array(value[0]):
                self.refuse(i, f"{name}() of an array")
            return np.full(dims, value[0], dtype=object)
        if name in ("promoted_cat1", "promoted_cat2"):
            parts = [a if _is_array(a) else np.array([a], dtype=object) for a in args]
            parts = [p.reshape(1, -1) if p.ndim == 1 and name == "promoted_cat1" else p for p in parts]
            parts = [p.reshape(1, -1) if p.ndim == 1 else p for p in parts]
            return np.concatenate(parts, axis=0 if name == "promoted_cat1" else 1)
        self.refuse(i, f"the built-in {name}()")

    def _call(self, i: int, body: dict, args: list):
        """Inline a function with an algorithm section: assignments, if-statements (as conditional values) and for-loops (unrolled)."""
        fn = self.functions[body["function"]]
        if fn.get("external"):
            self.refuse(i, f"the external function {fn['name']}")
        env = {("param", body["function"], k): a for k, a in enumerate(args)}
        env[_NO_EVENT] = True  # relations in functions generate no events (rumoca lists none)
        env[_CALL_AT] = i  # the call's line, for a refusal from inside the function
        if body.get("derivative") is not None:
            self.refuse(i, f"a derivative of function {fn['name']}")
        f_id = body["function"]
        if f_id in self.active_calls:
            # inlining would not end (rumoca hands over the body, not a bound on the depth)
            chain = " -> ".join(self.functions[f]["name"] for f in [*self.active_calls[self.active_calls.index(f_id):], f_id])
            self.refuse(i, f"a recursive function ({chain}; pyco.export inlines functions, so a function may "
                           "not call itself)")
        self.active_calls.append(f_id)

        def run(statements: list) -> None:
            for stmt in statements:
                (sk, sv), = stmt.items()
                if sk == "assignment":
                    env[("value", f_id, sv["target"])] = self.eval(sv["rhs"], env)
                elif sk == "assignment_group":  # an if-statement, lowered to conditional values
                    for a in sv["assignments"]:
                        env[("value", f_id, a["target"])] = self.eval(a["rhs"], env)
                elif sk == "for":  # unrolled: the range is constant
                    binders = self.domains[sv["domain"]]["domain"]["binders"]
                    if len(binders) != 1 or not all(isinstance(binders[0].get(k), int) for k in ("lower", "upper", "step")):
                        self.refuse(i, f"a for-loop in function {fn['name']} whose range is not constant")
                    b = binders[0]
                    for v in range(b["lower"], b["upper"] + (1 if b["step"] > 0 else -1), b["step"] or 1):
                        env[("binder", sv["domain"], 0)] = ca.SX(float(v))
                        run(sv["statements"])
                else:
                    self.refuse(i, f"a '{sk}' statement in function {fn['name']}")

        try:
            run(fn["statements"])
        finally:
            self.active_calls.pop()
        key = ("value", f_id, body["output"])
        if key not in env:
            self.refuse(i, f"function {fn['name']} never assigns its output")
        return env[key]


def _rumoca_error(rumoca, filename: str, text: str, model: str, exc: Exception) -> str:
    """One line for a model rumoca cannot compile: its first diagnostic, with the line if it has one."""
    first = _one_line(str(exc)) or type(exc).__name__
    try:
        diagnostics = [d for d in rumoca.validate_source(text, model=model, filename=filename) if d.level == "error"]
    except Exception:  # noqa: BLE001 -- the diagnostics only improve the message
        diagnostics = []
    if diagnostics:
        message = diagnostics[0].message
        where = re.search(r"\[[^\]]*?:(\d+):\d+\]", message)
        summary = _diagnostic_text(message) or first
        if where:
            return f"line {where.group(1)}: {summary} (rumoca could not compile {model})"
    where = re.search(r"\s*\[[^\]\s]*?:(\d+):\d+\]", first)  # rumoca names the temporary copy's path
    if where:
        return f"line {where.group(1)}: rumoca could not flatten {model}: {first.replace(where.group(0), '')}"
    return f"rumoca could not flatten {model}: {first}"


def _one_line(text: str) -> str:
    return " ".join(ln.strip() for ln in text.splitlines() if ln.strip())


def _diagnostic_text(message: str) -> str:
    """A rumoca diagnostic (code, "× message" wrapped over "│" lines, a source excerpt, "help: ..."
    wrapped over indented lines) as one line: the whole message and its help, without the excerpt."""
    lines = message.splitlines()
    text: list[str] = []
    help_: list[str] = []
    state = "code"
    for ln in lines:
        bare = ln.strip()
        if state == "code" and bare.startswith("×"):
            state = "message"
            text.append(bare.lstrip("× "))
        elif state == "message":
            if bare.startswith("│") and not bare.startswith("│ ") or bare.startswith("╭") or "╭─[" in bare:
                state = "excerpt"
            elif bare.startswith("│"):
                text.append(bare.lstrip("│ "))
            elif bare:
                text.append(bare)
        elif state in ("excerpt", "help") and bare.startswith("help:"):
            state = "help"
            help_.append(bare)
        elif state == "help":
            if not bare:
                break
            help_.append(bare)
    if not text:  # another layout: its first line of words
        text = [next((ln.strip(" ×│╭─") for ln in lines[1:] if ln.strip(" ×│╭─")), "")]
    return " ".join(text + ([f"({' '.join(help_)})"] if help_ else [])).strip()


def _line_finder(text: str):
    starts = [0] + [k + 1 for k, ch in enumerate(text.encode()) if ch == ord("\n")]

    def line_of(offset: int) -> int:
        import bisect

        return bisect.bisect_right(starts, offset)

    return line_of


def _scalar_names(name: str, dims: list[int]) -> list[str]:
    if not dims:
        return [name]
    return [f"{name}[{','.join(str(k + 1) for k in idx)}]" for idx in itertools.product(*[range(d) for d in dims])]


def _as_array(value, dims: list[int], what: str):
    """A binding or start value shaped like its variable (scalars fill: `each` and defaults)."""
    if not dims:
        if _is_array(value):
            raise UnsupportedModelError(f"{what}: an array value for a scalar")
        return value
    if not _is_array(value):
        return np.full(dims, value, dtype=object)
    if list(value.shape) != list(dims):
        raise UnsupportedModelError(f"{what}: value of size {list(value.shape)} for size {dims}")
    return value


def _default_start(start_node, declaration, provenance) -> bool:
    """Whether a start value is one rumoca made up (its expression points at the declaration itself,
    where a written one, or a type's, points at its own text)."""
    try:
        return provenance[start_node]["span"] == declaration["span"]
    except (IndexError, KeyError, TypeError):
        return False


def flatten(path: str | Path, model: str) -> Dae:
    """Flatten ``model`` in ``path`` with rumoca into scalar residuals and variables.

    Parameters
    ----------
    path:
        The ``.mo`` file.
    model:
        The (possibly dotted, ``Package.Model``) name of the model to flatten.
    """
    import rumoca

    path = Path(path)
    text = path.read_text()
    try:
        # rumoca also reads the other .mo files next to the model: a class found there would be
        # in the FMU but not in the source it ships (and a namesake breaks the load), so the file
        # is flattened alone
        with tempfile.TemporaryDirectory() as alone:
            (Path(alone) / path.name).write_text(text)
            compiled = rumoca.Session().load(str(Path(alone) / path.name), model=model)
            dae = compiled.to_dict("dae")
            flat = compiled.to_dict("flat")
    except rumoca.RumocaError as exc:
        raise UnsupportedModelError(_rumoca_error(rumoca, path.name, text, model, exc)) from None
    storage = dae["storage"]
    line_of = _line_finder(text)

    def span_line(prov) -> int | None:
        try:
            return line_of(prov["span"]["start"])
        except (KeyError, TypeError):
            return None

    for key, what in (("discrete_real_equations", "a discrete equation (an equation in a when-clause: "
                                                  "only reinit() is supported there)"),
                      ("model_event_transactions", "an event"),
                      ("previous_values", "pre() (discrete state)"),
                      ("clocks", "a clock (synchronous features)"),
                      ("delays", "delay()"),
                      ("initialization_equation_operations", "an initial equation (use start values with fixed=true)")):
        items = storage.get(key) or []
        if items:
            first = items[0]
            prov = first.get("provenance") if isinstance(first, dict) else None
            if prov is None and isinstance(first, dict):
                inner = next(iter(first.values()), None)
                prov = inner.get("provenance") if isinstance(inner, dict) else None
            raise UnsupportedModelError(f"line {span_line(prov)}: {what} is not supported by pyco.export; {OMC_HINT}")

    expr = storage.get("expressions") or {}
    for k, node in enumerate(expr.get("nodes") or []):
        if isinstance(node, dict) and "runtime_quotient_owner" in node:
            # an integer quotient that changes at events; rumoca's residuals around it point past
            # its expressions, so refused by name before anything is read
            name = node["runtime_quotient_owner"].get("builtin", "mod")
            provs = expr.get("provenance") or []
            raise UnsupportedModelError(f"line {span_line(provs[k] if k < len(provs) else None)}: the built-in "
                                        f"{name}() (mod, rem and div) is not supported by pyco.export; {OMC_HINT}")

    finals = flat.get("variable_final_flags", {}) or {}
    value_types = storage["value_types"]
    raw = storage["variables"]
    symbols: dict[int, object] = {}
    ders: dict[int, object] = {}
    time = ca.SX.sym("time")
    per_var: list[tuple[dict, list[str], list[int]]] = []
    for k, var in enumerate(raw):
        vt = value_types[var["value_type"]]
        dims = [int(d) for d in vt.get("dimensions") or []]
        if vt["scalar"] not in ("real", "integer", "boolean"):
            what = {"parameter": "parameter ", "constant": "constant "}.get(var["role"], "")
            kind_of = "an enumeration type" if vt["scalar"] == "enumeration" else f"type {vt['scalar']}"
            raise UnsupportedModelError(
                f"line {span_line(var.get('declaration'))}: {what}{var['name']} has {kind_of}, which is not supported "
                "by pyco.export (only Real variables and Integer or Boolean parameters are); "
                + ("use an Integer parameter instead, or build the FMU with OpenModelica (`make fmu-omc`)"
                   if vt["scalar"] == "enumeration" else OMC_HINT))
        if vt["scalar"] != "real" and var["role"] not in ("parameter", "constant"):
            raise UnsupportedModelError(f"line {span_line(var.get('declaration'))}: {var['name']} is a "
                                        f"{vt['scalar'].capitalize()} variable; only Real variables are exported; {OMC_HINT}")
        names = _scalar_names(var["name"], dims)
        syms = [ca.SX.sym(n) for n in names]
        symbols[k] = np.array(syms, dtype=object).reshape(dims) if dims else syms[0]
        dsyms = [ca.SX.sym(f"der({n})") for n in names]
        ders[k] = np.array(dsyms, dtype=object).reshape(dims) if dims else dsyms[0]
        per_var.append((var, names, dims))

    graph = _Graph(storage, symbols, ders, time, line_of)

    # Structural parameters (Integer sizes, Boolean switches) and constants become numbers first;
    # Real parameters stay symbols even when rumoca could evaluate them (final ones are exported).
    for k, (var, names, dims) in enumerate(per_var):
        a = var["attributes"]
        integer = value_types[var["value_type"]]["scalar"] != "real"
        if var["role"] in ("parameter", "constant") and (integer or var["role"] == "constant"):
            if a.get("binding") is None:
                raise UnsupportedModelError(f"line {span_line(var.get('declaration'))}: {var['name']} has no value")
            value = _as_array(graph.eval(a["binding"]), dims, var["name"])
            if all(ca.SX(x).is_constant() for x in (value.flat if dims else [value])):
                graph.symbols[k] = value
                graph.cache.clear()

    variables: list[DaeVariable] = []
    for k, (var, names, dims) in enumerate(per_var):
        a = var["attributes"]
        line = span_line(var.get("declaration"))
        role = var["role"]
        integer = value_types[var["value_type"]]["scalar"] != "real"
        kind = {"state": "state", "algebraic": "algebraic", "output": "algebraic", "input": "input",
                "parameter": "parameter", "constant": "constant"}.get(role)
        if kind is None:
            raise UnsupportedModelError(f"line {line}: {var['name']} is a {role} variable; {OMC_HINT}")

        def attr(name: str):
            j = a.get(name)
            return None if j is None else _as_array(graph.eval(j), dims, f"{var['name']}.{name}")

        def number(value, what):
            # a bound that depends on parameters has no single value to write: it is left out
            # (a missing bound is conservative; a stale one would be wrong)
            return float(ca.evalf(ca.SX(value))) if ca.SX(value).is_constant() else None

        binding, start, vmin, vmax = attr("binding"), attr("start"), attr("min"), attr("max")
        vnominal = attr("nominal")
        structural = not isinstance(graph.symbols[k], (ca.SX, np.ndarray)) or (
            _is_array(graph.symbols[k]) and not all(isinstance(x, ca.SX) and x.is_symbolic() for x in graph.symbols[k].flat)
        ) or (isinstance(graph.symbols[k], ca.SX) and not graph.symbols[k].is_symbolic())
        if integer and not structural:
            raise UnsupportedModelError(f"line {line}: Integer parameter {var['name']} must have a constant value")
        fixed = a.get("fixed")
        if kind == "parameter" and binding is None and not structural:
            # the value would silently be the start's, or 0 with no start: Modelica tools warn, and a
            # forgotten value is the classic wrong result; fixed = false asks an initial equation for it
            if fixed and not all(bool(f) for f in fixed):
                raise UnsupportedModelError(f"line {line}: parameter {var['name']} has fixed = false, which asks an "
                                            "initial equation for its value (not supported): give it a value")
            if start is None or _default_start(a.get("start"), var.get("declaration"), expr.get("provenance") or []):
                raise UnsupportedModelError(f"line {line}: parameter {var['name']} has no value (it would be 0): give "
                                            f"it one (parameter Real {var['name']} = ...)")
        for n, name in enumerate(names):
            idx = np.unravel_index(n, dims) if dims else None
            pick = (lambda v: None if v is None else (v[idx] if dims else v))  # noqa: E731
            sym = (graph.symbols[k][idx] if dims else graph.symbols[k]) if not structural else ca.SX.sym(name)
            variables.append(DaeVariable(
                name=name, kind=kind, causality=a.get("causality") or "local", symbol=sym,
                description=a.get("description") or "", unit=a.get("unit"),
                min=None if pick(vmin) is None else number(pick(vmin), "min"),
                max=None if pick(vmax) is None else number(pick(vmax), "max"),
                nominal=None if pick(vnominal) is None else number(pick(vnominal), "nominal"),
                start=pick(start), fixed=(bool(fixed[n % len(fixed)]) if fixed else None),
                final=bool(finals.get(var["name"], False)), structural=structural,
                value=pick(binding) if not structural else pick(_as_array(graph.symbols[k], dims, name)),
                line=line,
            ))

    graph.continuous = {time.name()} | {
        x.name() for k, (var, _, _) in enumerate(per_var) if var["role"] in ("state", "algebraic", "output", "input")
        for x in (graph.symbols[k].flat if _is_array(graph.symbols[k]) else [graph.symbols[k]])
        if isinstance(x, ca.SX) and x.is_symbolic()
    } | {d.name() for k in ders for d in (ders[k].flat if _is_array(ders[k]) else [ders[k]])}
    graph.cache.clear()
    residuals: list[ca.SX] = []
    residual_lines: list[int | None] = []
    domains = storage.get("domains", [])

    def binder_envs(d: int):
        chain = []
        while d is not None:
            chain.append(d)
            d = domains[d]["parent"]
        levels = []
        for dd in reversed(chain):
            for o, b in enumerate(domains[dd]["domain"]["binders"]):
                if not all(isinstance(b.get(key), int) for key in ("lower", "upper", "step")) or b["step"] == 0:
                    raise UnsupportedModelError(f"a for-loop range that is not constant ({b.get('display_name')}); "
                                                f"{OMC_HINT}")
                values = range(int(b["lower"]), int(b["upper"]) + (1 if b["step"] > 0 else -1), int(b["step"]))
                levels.append([(("binder", dd, o), ca.SX(float(v))) for v in values])
        for combo in itertools.product(*levels):
            yield dict(combo)

    for op in storage["continuous_equation_operations"]:
        (ok, ov), = op.items()
        line = span_line(ov.get("provenance"))
        if ok == "residual":
            values = [graph.eval(ov["residual"])]
        elif ok == "structured":
            if ov.get("scalar_view") == "RowMajorProjection":
                values = [graph.eval(b) for b in ov["bodies"]]
            else:
                values = [graph.eval(b, env) for env in binder_envs(ov["domain"]) for b in ov["bodies"]]
        else:
            raise UnsupportedModelError(f"line {line}: an equation of kind {ok} is not supported by pyco.export; {OMC_HINT}")
        for value in values:
            for r in (value.flat if _is_array(value) else [value]):
                residuals.append(ca.SX(r))
                residual_lines.append(line)

    actions = []
    conditions, relations = storage.get("conditions", []), storage.get("relations", [])
    for action in storage.get("event_actions", []):
        line = span_line(action.get("provenance"))
        (kind, spec), = action["kind"].items()
        if kind == "assert":
            raise UnsupportedModelError(f"line {line}: assert() is not supported by pyco.export (the FMU would "
                                        f"not check it): remove it, or build the FMU with OpenModelica (`make fmu-omc`)")
        if kind != "reinitialize":
            raise UnsupportedModelError(f"line {line}: '{kind}' in a when-clause is not supported by pyco.export "
                                        f"(reinit() is); {OMC_HINT}")
        node = conditions[action["trigger"]]["node"] if action["trigger"] < len(conditions) else None
        if action.get("guard") != action["trigger"] or not isinstance(node, dict) or list(node) != ["relation"]:
            raise UnsupportedModelError(f"line {line}: a when-condition other than one relation (x < 0, time > 1) "
                                        f"is not supported by pyco.export; {OMC_HINT}")
        trigger = graph.eval(relations[node["relation"]]["relation"]["expression"])
        if not any(trigger is c or ca.is_equal(ca.SX(trigger), c) for c, _, _ in graph.relations):
            raise UnsupportedModelError(f"line {line}: this when-condition does not depend on time or a variable; "
                                        f"{OMC_HINT}")
        state = spec["state"]
        if _is_array(graph.symbols[state]) or per_var[state][0]["role"] != "state":
            raise UnsupportedModelError(f"line {line}: reinit() of an array or of a non-state; {OMC_HINT}")
        value = graph.eval(spec["value"], {_IN_ACTION: True})
        actions.append((ca.SX(trigger), per_var[state][1][0], ca.SX(value), line))

    der = {}
    for k, (var, names, dims) in enumerate(per_var):
        for n, name in enumerate(names):
            d = ders[k][np.unravel_index(n, dims)] if dims else ders[k]
            der[name] = d

    description = flat.get("model_description") or ""
    return Dae(name=model.split(".")[-1], description=description if isinstance(description, str) else "",
               variables=variables, der=der, residuals=residuals, residual_lines=residual_lines, time=time,
               relations=[(c, g, graph.line(i)) for c, g, i in graph.relations], actions=actions)
