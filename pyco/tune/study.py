"""Study files: what to tune, on which plant, against what, read from TOML and checked before any run.

A study file (``docs/tune.md`` has the full format)::

    [plant]
    fmu = "fmus/Pendulum.fmu"            # relative to the study file
    parameters = { b = 0.1 }             # optional, set before each run
    interface = "me"                     # optional: "cs" | "me" (default: CS if the FMU has it)
    [scenario]
    stop_time = 5.0
    step = 0.01
    reference = { output = "phi", kind = "step", value = 0.5, at = 0.0 }
    [controller]
    kind = "pid"                         # pid | state-feedback | lqr | "package.module:BlockClass"
    measure = "phi"
    actuate = "tau"
    limits = [-2.0, 2.0]
    [variables]
    kp = [0.0, 50.0]
    [objectives]
    minimise = ["iae", "effort"]
    [optimiser]
    algorithm = "nsga2"
    population = 40
    generations = 30
    seed = 1

:func:`load_study` reads it into a :class:`Study` and checks everything that can be checked
without running: files, tables and keys, numbers, bounds, and that every name exists in the plant
(roles from the plant's TOML, else the FMU's own names) and in the controller. A mistake raises
:class:`StudyError` with one line saying what is wrong and where.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Mapping

from ..metrics import MEASURES
from ..master import grid_steps

__all__ = ["StudyError", "PlantSpec", "Reference", "ScenarioSpec", "ControllerSpec", "DesignVariable",
           "OptimiserSpec", "Study", "load_study", "parse_study", "BUDGETS", "ALGORITHMS", "Budget"]

ALGORITHMS = ("nsga2", "de", "pso")  # pymoo's NSGA-II (any number of objectives); DE and PSO (one objective)
SINGLE_OBJECTIVE = ("de", "pso")
BUDGETS = ("smoke", "default")
SMOKE = (8, 3)  # population, generations of the smoke budget unless the study sets [optimiser.smoke]


class StudyError(ValueError):
    """The study file is wrong; the message says what and where, in one line."""


@dataclass(frozen=True)
class PlantSpec:
    """Parameters
    ----------
    fmu:
        The plant FMU (resolved against the study file's folder); its roles come from the TOML of
        the same stem beside it (:mod:`pyco.plant`), else its own names.
    parameters:
        Plant parameters set before each run (by role or FMU variable name).
    interface:
        ``"cs"`` (the FMU steps itself), ``"me"`` (Model Exchange: pyco integrates it) or
        ``None``: Co-Simulation when the FMU has it, else Model Exchange.
    """

    fmu: Path
    parameters: Mapping[str, float] = field(default_factory=dict)
    interface: str | None = None


@dataclass(frozen=True)
class Reference:
    """Parameters
    ----------
    output:
        The plant output (role) that should follow the reference.
    kind:
        ``"step"`` (``initial`` before ``at``, ``value`` from it on) or ``"constant"`` (``value``
        throughout).
    value:
        The reference after the step (or throughout).
    at:
        Time of the step (s).
    initial:
        The reference before the step (``from`` in the file; default 0).
    """

    output: str
    kind: str = "step"
    value: float = 1.0
    at: float = 0.0
    initial: float = 0.0

    @property
    def step_size(self) -> float:
        """``value - initial`` for a step; 0 for a constant reference."""
        return self.value - self.initial if self.kind == "step" else 0.0


@dataclass(frozen=True)
class ScenarioSpec:
    """Parameters
    ----------
    stop_time, step:
        Horizon and communication step (s); the controller is sampled at the step.
    reference:
        What the output should follow.
    initial_state:
        Initial state by the plant's ``[initial_state]`` roles.
    bound:
        A plant output beyond +/- this stops a run as diverged (a failed design).
    wall_clock_limit:
        Seconds after which a run stops as timed out (a failed design); ``None``: no limit.
    tolerance:
        The integrator's relative tolerance (:attr:`pyco.master.RunSettings.tolerance`: the
        FMU's for Co-Simulation, pyco's CVode for Model Exchange); ``None``: the FMU's default.
    """

    stop_time: float
    step: float
    reference: Reference
    initial_state: Mapping[str, float] = field(default_factory=dict)
    bound: float = 1e6
    wall_clock_limit: float | None = 60.0
    tolerance: float | None = None


@dataclass(frozen=True)
class ControllerSpec:
    """Parameters
    ----------
    kind:
        ``pid``, ``state-feedback``, ``lqr`` or a user block ``"package.module:BlockClass"``.
    measure:
        The plant outputs (roles) the controller reads.
    actuate:
        The plant input (role) it writes.
    limits:
        Actuator limits ``(lower, upper)`` or ``None``.
    fixed:
        Controller values that are not tuned (e.g. ``kd = 0.0``), from the ``[controller]`` table.
    args:
        Constructor arguments of a user block that are not tuned (``[controller.args]``).
    operating_point:
        Where an ``lqr`` plant is linearised: FMU start values and inputs by FMU name
        (``[controller.operating_point]``).
    """

    kind: str
    measure: tuple[str, ...]
    actuate: str
    limits: tuple[float, float] | None = None
    fixed: Mapping[str, float] = field(default_factory=dict)
    args: Mapping[str, Any] = field(default_factory=dict)
    operating_point: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class DesignVariable:
    """Parameters
    ----------
    name:
        The variable (a controller parameter).
    lower, upper:
        Its bounds.
    log:
        Searched in log10 (LQR weights): bounds must then be positive.
    """

    name: str
    lower: float
    upper: float
    log: bool = False


@dataclass(frozen=True)
class Budget:
    """Population and generations of one budget."""

    name: str
    population: int
    generations: int


@dataclass(frozen=True)
class OptimiserSpec:
    """Parameters
    ----------
    algorithm:
        One of :data:`ALGORITHMS`.
    population, generations:
        The ``default`` budget.
    seed:
        Random seed.
    smoke:
        ``(population, generations)`` of the ``smoke`` budget.
    """

    algorithm: str = "nsga2"
    population: int = 40
    generations: int = 30
    seed: int = 1
    smoke: tuple[int, int] = SMOKE

    def budget(self, name: str) -> Budget:
        """The population and generations of budget ``name`` (``smoke`` or ``default``)."""
        if name == "default":
            return Budget(name, self.population, self.generations)
        if name == "smoke":
            return Budget(name, *self.smoke)
        raise StudyError(f"budget must be one of {', '.join(BUDGETS)}, got {name!r}")


@dataclass(frozen=True)
class Study:
    """A resolved study: every default filled in, every path absolute."""

    path: Path
    plant: PlantSpec
    scenario: ScenarioSpec
    controller: ControllerSpec
    variables: tuple[DesignVariable, ...]
    objectives: tuple[str, ...]
    optimiser: OptimiserSpec

    @property
    def variable_names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.variables)

    def as_dict(self) -> dict:
        """The resolved study as plain data (paths as strings), for ``study.json``."""
        def plain(v):
            if isinstance(v, Path):
                return str(v)
            if isinstance(v, dict):
                return {k: plain(x) for k, x in v.items()}
            if isinstance(v, (list, tuple)):
                return [plain(x) for x in v]
            if isinstance(v, float) and not math.isfinite(v):
                return str(v)
            return v

        return plain(asdict(self))


# -- parsing -------------------------------------------------------------------------------------

_TABLES = {
    "plant": {"fmu", "parameters", "interface"},
    "scenario": {"stop_time", "step", "reference", "initial_state", "bound", "wall_clock_limit", "tolerance"},
    "controller": None,  # kind-specific keys, checked in pyco.tune.controllers
    "variables": None,
    "objectives": {"minimise", "minimize"},
    "optimiser": {"algorithm", "population", "generations", "seed", "smoke"},
}
_REFERENCE_KEYS = {"output", "kind", "value", "at", "from"}
CONTROLLER_KEYS = {"kind", "measure", "actuate", "limits", "args", "operating_point"}


def _number(where: str, v: Any, positive: bool = False, finite: bool = True) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise StudyError(f"{where} must be a number, got {v!r}")
    v = float(v)
    if finite and not math.isfinite(v):
        raise StudyError(f"{where} must be finite, got {v}")
    if positive and not v > 0:
        raise StudyError(f"{where} must be positive, got {v:g}")
    return v


def _integer(where: str, v: Any, least: int, most: int | None = None) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise StudyError(f"{where} must be a whole number, got {v!r}")
    if v < least:
        raise StudyError(f"{where} must be at least {least}, got {v}")
    if most is not None and v > most:
        raise StudyError(f"{where} must be at most {most}, got {v}")
    return v


# a generation's designs, results and pymoo's arrays are held in memory at once: 10^11 asked for
# terabytes (a MemoryError deep in pymoo); a million runs a generation is beyond any sensible search
MAX_POPULATION = 1_000_000


def _table(data: Mapping, name: str, required: bool = True) -> dict:
    t = data.get(name)
    if t is None:
        if required:
            raise StudyError(f"the study has no [{name}] table")
        return {}
    if not isinstance(t, dict):
        raise StudyError(f"[{name}] must be a table")
    allowed = _TABLES.get(name)
    if allowed is not None:
        unknown = sorted(set(t) - allowed)
        if unknown:
            raise StudyError(f"[{name}] has unknown keys {', '.join(unknown)}; it takes {', '.join(sorted(allowed))}")
    return t


def _names(where: str, v: Any) -> tuple[str, ...]:
    items = [v] if isinstance(v, str) else v
    if not isinstance(items, list) or not items or not all(isinstance(s, str) and s for s in items):
        raise StudyError(f"{where} must be a name or a list of names, got {v!r}")
    if len(set(items)) != len(items):
        raise StudyError(f"{where} names a signal twice: {items}")
    return tuple(items)


def _numbers_table(where: str, v: Any) -> dict[str, float]:
    if not isinstance(v, dict):
        raise StudyError(f"{where} must be a table of name = number")
    return {k: _number(f"{where}.{k}", x) for k, x in v.items()}


def parse_study(data: Mapping[str, Any], path: Path) -> Study:
    """A :class:`Study` from parsed TOML (names are not checked against the plant yet).

    Parameters
    ----------
    data:
        The parsed study file.
    path:
        The study file (relative paths in it are resolved against its folder).
    """
    unknown = sorted(set(data) - set(_TABLES))
    if unknown:
        raise StudyError(f"unknown tables {', '.join(f'[{u}]' for u in unknown)}; a study has "
                         + ", ".join(f"[{t}]" for t in _TABLES))
    base = path.resolve().parent

    p = _table(data, "plant")
    if "fmu" not in p or not isinstance(p["fmu"], str):
        raise StudyError("[plant] needs fmu = \"path/to/plant.fmu\" (relative to the study file)")
    fmu = (base / p["fmu"]).resolve()
    interface = p.get("interface")
    if interface not in (None, "cs", "me"):
        raise StudyError(f"[plant] interface must be \"cs\" (Co-Simulation) or \"me\" (Model Exchange), got {interface!r}")
    plant = PlantSpec(fmu=fmu, parameters=_numbers_table("[plant] parameters", p.get("parameters", {})),
                      interface=interface)

    s = _table(data, "scenario")
    for key in ("stop_time", "step", "reference"):
        if key not in s:
            raise StudyError(f"[scenario] needs {key}")
    stop, step = _number("[scenario] stop_time", s["stop_time"], positive=True), _number("[scenario] step", s["step"],
                                                                                         positive=True)
    if grid_steps(stop, step) is None:
        raise StudyError(f"[scenario] stop_time {stop:g} is not a whole number of steps of {step:g} "
                         f"({stop / step:.6g} steps)")
    r = s["reference"]
    if not isinstance(r, dict):
        raise StudyError("[scenario] reference must be a table, e.g. { output = \"y\", kind = \"step\", value = 1.0 }")
    unknown = sorted(set(r) - _REFERENCE_KEYS)
    if unknown:
        raise StudyError(f"[scenario] reference has unknown keys {', '.join(unknown)}; "
                         f"it takes {', '.join(sorted(_REFERENCE_KEYS))}")
    if not isinstance(r.get("output"), str):
        raise StudyError("[scenario] reference needs output = \"<plant output>\"")
    kind = r.get("kind", "step")
    if kind not in ("step", "constant"):
        raise StudyError(f"[scenario] reference kind must be step or constant, got {kind!r}")
    if "value" not in r:
        raise StudyError("[scenario] reference needs value = <number>")
    ref = Reference(output=r["output"], kind=kind, value=_number("[scenario] reference value", r["value"]),
                    at=_number("[scenario] reference at", r.get("at", 0.0)),
                    initial=_number("[scenario] reference from", r.get("from", 0.0)))
    if kind == "step":
        if ref.step_size == 0:
            raise StudyError("[scenario] reference: a step needs value different from its from (default 0)")
        if not (0 <= ref.at < stop):
            raise StudyError(f"[scenario] reference at = {ref.at:g} must be within [0, stop_time = {stop:g})")
        if ref.at > 0 and grid_steps(ref.at, step) is None:
            # the sampled loop sees the step at the next grid point, while overshoot and settling
            # time would be measured from at: every design's metrics off by the difference
            raise StudyError(f"[scenario] reference at = {ref.at:g} is not a whole number of steps of {step:g}: "
                             "the step would act at the next communication point")
        if (grid_steps(stop - ref.at, step) or 0) < 2:
            raise StudyError(f"[scenario] reference at = {ref.at:g} leaves less than two steps before stop_time "
                             f"= {stop:g}: nothing of the response would be measured")
    elif "from" in r or ref.at != 0:
        raise StudyError(f"[scenario] reference: {'from' if 'from' in r else 'at'} applies to kind = \"step\" "
                         "only (a constant reference is value from t = 0)")
    limit = s.get("wall_clock_limit", 60.0)
    scenario = ScenarioSpec(
        stop_time=stop, step=step, reference=ref,
        initial_state=_numbers_table("[scenario] initial_state", s.get("initial_state", {})),
        bound=_number("[scenario] bound", s.get("bound", 1e6), positive=True),
        wall_clock_limit=None if limit is False else _number("[scenario] wall_clock_limit", limit, positive=True),
        tolerance=_number("[scenario] tolerance", s["tolerance"], positive=True) if "tolerance" in s else None)

    c = _table(data, "controller")
    if not isinstance(c.get("kind"), str) or not c["kind"]:
        raise StudyError("[controller] needs kind = \"pid\" | \"state-feedback\" | \"lqr\" | \"package.module:Class\"")
    if "actuate" not in c or not isinstance(c["actuate"], str):
        raise StudyError("[controller] needs actuate = \"<plant input>\"")
    measure = _names("[controller] measure", c["measure"]) if "measure" in c else (ref.output,)
    limits = None
    if "limits" in c:
        lim = c["limits"]
        if not isinstance(lim, list) or len(lim) != 2:
            raise StudyError(f"[controller] limits must be [lower, upper], got {lim!r}")
        lo, hi = (_number("[controller] limits", v, finite=False) for v in lim)
        if not lo < hi:
            raise StudyError(f"[controller] limits [{lo:g}, {hi:g}]: the lower limit must be below the upper")
        limits = (lo, hi)
    args = c.get("args", {})
    if not isinstance(args, dict):
        raise StudyError("[controller] args must be a table of constructor arguments")
    op = _numbers_table("[controller] operating_point", c.get("operating_point", {}))
    fixed = {k: _number(f"[controller] {k}", v) for k, v in c.items() if k not in CONTROLLER_KEYS}
    controller = ControllerSpec(kind=c["kind"], measure=measure, actuate=c["actuate"], limits=limits, fixed=fixed,
                                args=dict(args), operating_point=op)

    v = _table(data, "variables")
    if not v:
        raise StudyError("[variables] is empty: name at least one design variable as name = [lower, upper]")
    log = controller.kind == "lqr"
    variables = []
    for name, b in v.items():
        if not isinstance(b, list) or len(b) != 2:
            raise StudyError(f"[variables] {name} must be [lower, upper], got {b!r}")
        lo, hi = (_number(f"[variables] {name}", x) for x in b)
        if not lo < hi:
            raise StudyError(f"[variables] {name} = [{lo:g}, {hi:g}]: the lower bound must be below the upper"
                             + (" (bounds reversed?)" if lo > hi else ""))
        if log and lo <= 0:
            raise StudyError(f"[variables] {name} = [{lo:g}, {hi:g}]: LQR weights are searched in log scale, "
                             "so their bounds must be positive")
        variables.append(DesignVariable(name, lo, hi, log=log))
    clash = sorted(set(fixed) & set(v))
    if clash:
        raise StudyError(f"{', '.join(clash)} appear both in [variables] (tuned) and in [controller] (fixed)")

    o = _table(data, "objectives")
    if "minimise" in o and "minimize" in o:
        raise StudyError("[objectives]: give minimise or minimize, not both")
    objectives = _names("[objectives] minimise", o.get("minimise", o.get("minimize")))
    bad = [x for x in objectives if x not in MEASURES]
    if bad:
        raise StudyError(f"[objectives] unknown {', '.join(map(repr, bad))}; the measures are {', '.join(MEASURES)}")
    if ref.kind == "constant" and set(objectives) & {"overshoot", "settling_time"}:
        # relative to the initial deviation, which is 0 (and the measures undefined) when the
        # plant starts on the reference: not something to optimise blind
        raise StudyError("[objectives] overshoot and settling_time need a step reference (kind = \"step\")")

    opt = _table(data, "optimiser", required=False)
    algorithm = opt.get("algorithm", "nsga2")
    if algorithm not in ALGORITHMS:
        raise StudyError(f"[optimiser] algorithm {algorithm!r} is not wired in; choose one of {', '.join(ALGORITHMS)}")
    if algorithm in SINGLE_OBJECTIVE and len(objectives) != 1:
        raise StudyError(f"[optimiser] algorithm {algorithm} minimises one objective; the study has "
                         f"{len(objectives)}: use nsga2")
    pop = _integer("[optimiser] population", opt.get("population", 40), 2, MAX_POPULATION)
    gens = _integer("[optimiser] generations", opt.get("generations", 30), 1)
    seed = _integer("[optimiser] seed", opt.get("seed", 1), 0)
    smoke = opt.get("smoke", {"population": SMOKE[0], "generations": SMOKE[1]})
    if not isinstance(smoke, dict) or set(smoke) - {"population", "generations"}:
        raise StudyError("[optimiser] smoke must be { population = N, generations = M }")
    smoke = (_integer("[optimiser] smoke population", smoke.get("population", SMOKE[0]), 2, MAX_POPULATION),
             _integer("[optimiser] smoke generations", smoke.get("generations", SMOKE[1]), 1))
    optimiser = OptimiserSpec(algorithm=algorithm, population=pop, generations=gens, seed=seed, smoke=smoke)
    return Study(path=path.resolve(), plant=plant, scenario=scenario, controller=controller,
                 variables=tuple(variables), objectives=objectives, optimiser=optimiser)


def load_study(path: str | Path) -> Study:
    """Read and check a study file, including every name against the plant and the controller.

    Parameters
    ----------
    path:
        The study file (TOML).
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise StudyError(f"{path}: no such study file") from None
    except IsADirectoryError:
        raise StudyError(f"{path} is a folder, not a study file") from None
    except tomllib.TOMLDecodeError as exc:
        raise StudyError(f"{path}: not valid TOML: {exc}") from None
    except UnicodeDecodeError:
        raise StudyError(f"{path}: not a text file") from None
    study = parse_study(data, path)
    from .controllers import check_study

    check_study(study)
    return study
