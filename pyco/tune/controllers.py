"""The controller library of a study: from ``[controller]`` and design values to blocks.

=====================  ==========================================================================
``pid``                :class:`pyco.blocks.PID` on one measured output; values ``kp``, ``ki``,
                       ``kd`` (tuned in ``[variables]`` or fixed in ``[controller]``; 0 if neither)
``state-feedback``     ``u = offset - K (x - x_ref)`` over the measured outputs
                       (:class:`pyco.blocks.StateFeedback`); values ``k_<output>`` for each measured
                       output (all required), ``offset`` (default 0); ``x_ref`` is the reference for
                       the referenced output, 0 for the others
``lqr``                K from ``control.lqr`` on the plant linearised at
                       ``[controller.operating_point]`` (:mod:`pyco.blocks.lqr`); values
                       ``q_<state>`` for each state of the linearisation and ``r_<input>`` for the
                       actuated input, searched in log10
``"pkg.module:Class"`` a user block, constructed with the design values, ``[controller.args]`` and
                       any of ``reference``, ``measure``, ``actuate``, ``step``, ``limits`` its
                       constructor names
=====================  ==========================================================================

Every controller reads the reference from the signal ``<output>_ref`` (a source block the study
adds) and must write the ``actuate`` plant input. :func:`check_study` builds the controller of
the midpoint design and wires it to the plant, so a wrong name fails before any run.
"""

from __future__ import annotations

import functools
import importlib
import inspect
import math
import sys
from pathlib import Path
from dataclasses import dataclass, field
from typing import Any, Mapping

from ..blocks import Block, Constant, Step
from ..blocks.lqr import LQR
from ..blocks.pid import PID
from ..blocks.linear import StateFeedback
from ..variables import RANGE_ADVICE, VariableValueError
from .study import Study, StudyError

__all__ = ["ControllerDesign", "make_design", "check_study", "reference_signal", "BUILTIN"]

BUILTIN = ("pid", "state-feedback", "lqr")
_CONTEXT = ("reference", "measure", "actuate", "step", "limits")


def reference_signal(study: Study) -> str:
    """The name of the reference signal the controller reads."""
    return f"{study.scenario.reference.output}_ref"


@dataclass(frozen=True)
class ControllerDesign:
    """Everything needed to build a study's blocks for one design, picklable (runs in workers).

    Parameters
    ----------
    kind:
        The controller kind (see the module's table).
    reference:
        Name of the reference signal.
    measure, actuate:
        Measured plant outputs and the actuated input (roles).
    step:
        Communication step (s).
    limits:
        Actuator limits or ``None``.
    fixed:
        Values not tuned.
    args:
        User-block constructor arguments.
    linear:
        For ``lqr``: the plant's :class:`~pyco.linearize.LinearModel` and the FMU names of the
        measured outputs and actuated input.
    ref_value, ref_initial, ref_at, ref_kind:
        The reference source.
    """

    kind: str
    reference: str
    measure: tuple[str, ...]
    actuate: str
    step: float
    limits: tuple[float, float] | None
    fixed: Mapping[str, float] = field(default_factory=dict)
    args: Mapping[str, Any] = field(default_factory=dict)
    linear: Any = None
    ref_output: str = ""
    ref_kind: str = "step"
    ref_value: float = 1.0
    ref_initial: float = 0.0
    ref_at: float = 0.0
    search_path: str | None = None

    @property
    def lower(self) -> float:
        return self.limits[0] if self.limits else -math.inf

    @property
    def upper(self) -> float:
        return self.limits[1] if self.limits else math.inf

    def source(self) -> Block:
        """The reference source block (its signal is recorded for the metrics even when no block reads it,
        as in the open-loop comparison run)."""
        if self.ref_kind == "step":
            block = Step(self.reference, time=self.ref_at, after=self.ref_value, before=self.ref_initial)
        else:
            block = Constant(self.reference, self.ref_value)
        block.recorded = (self.reference,)
        return block

    def controller(self, values: Mapping[str, float]) -> Block:
        """The controller block for design ``values`` (with the fixed values filled in)."""
        v = {**self.fixed, **values}
        if self.kind == "pid":
            return PID(self.reference, self.measure[0], self.actuate, kp=v.get("kp", 0.0), ki=v.get("ki", 0.0),
                       kd=v.get("kd", 0.0), step=self.step, lower=self.lower, upper=self.upper)
        if self.kind == "state-feedback":
            ref = self.ref_output
            return StateFeedback(self.measure, [v[f"k_{m}"] for m in self.measure], output=self.actuate,
                                 offset=v.get("offset", 0.0), references={ref: self.reference} if ref in self.measure else None,
                                 lower=self.lower, upper=self.upper)
        if self.kind == "lqr":
            model, measured_vars, input_var = self.linear
            return LQR(model, measured=self.measure, measured_variables=measured_vars, output=self.actuate,
                       input_variable=input_var, q={s: v[f"q_{s}"] for s in model.states},
                       r=v[f"r_{self.actuate}"], references={self.ref_output: self.reference}
                       if self.ref_output in self.measure else None, lower=self.lower, upper=self.upper)
        return self._user_block(v)

    def __getstate__(self) -> dict:
        # without the resolved class: a checkpoint or a worker gets the design, not a module reference
        state = dict(self.__dict__)
        state.pop("_block_class", None)
        return state

    @functools.cached_property
    def _block_class(self) -> type:
        # once per design, not once per run: load_block_class compares every loaded module of the
        # name with the study's files (about 0.1 ms, 2 s of a 20 000-run study's main process)
        return load_block_class(self.kind, self.search_path)

    def _user_block(self, v: Mapping[str, float]) -> Block:
        cls = self._block_class
        context = {"reference": self.reference, "measure": self.measure[0] if len(self.measure) == 1 else self.measure,
                   "actuate": self.actuate, "step": self.step, "limits": self.limits}
        params = inspect.signature(cls).parameters
        kwargs = {**dict(self.args), **v}
        kwargs.update({k: x for k, x in context.items() if k in params and k not in kwargs})
        return cls(**kwargs)

    def blocks(self, values: Mapping[str, float]) -> list[Block]:
        """The reference source and the controller for design ``values``."""
        return [self.source(), self.controller(values)]


def _same_file(where: str | None, here: Path) -> bool:
    # the same file, or one with the same bytes (two copies of a study's folder, in one process)
    try:
        return where is not None and (Path(where).resolve() == here.resolve() or
                                      Path(where).read_bytes() == here.read_bytes())
    except OSError:
        return False


def _counterpart(name: str, where: str, folder: Path) -> Path:
    """Where module ``name`` (loaded from ``where``) would be in the study's ``folder``."""
    parts = name.split(".")
    if Path(where).name == "__init__.py":
        return folder.joinpath(*parts, "__init__.py")
    return folder.joinpath(*parts[:-1], parts[-1] + Path(where).suffix)


def _study_module_first(kind: str, top: str, folder: Path) -> None:
    """Make the module or package ``top`` found in the study's ``folder`` the one imported (one of
    that name in the working directory or anywhere else on ``sys.path`` would otherwise be found
    first, and the study would tune another controller than the one beside it); refuse when ``top``
    or any of its submodules is already imported in this process from elsewhere (with other bytes:
    two copies of one study folder are the same code)."""
    candidates = (folder / f"{top}.py", folder / top)
    if not any(c.is_file() if c.suffix == ".py" else c.is_dir() for c in candidates):
        if str(folder) not in sys.path:
            sys.path.append(str(folder))  # nothing of that name beside the study: found where it is installed
        return
    for name, loaded in list(sys.modules.items()):
        if loaded is None or (name != top and not name.startswith(top + ".")):
            continue
        where = getattr(loaded, "__file__", None)
        if where is None:  # a namespace package (no __init__.py): its folders
            mine = folder.joinpath(*name.split("."))
            ok = mine.resolve() in [Path(p).resolve() for p in getattr(loaded, "__path__", [])]
            where = ", ".join(map(str, getattr(loaded, "__path__", []))) or "elsewhere"
        else:
            mine = _counterpart(name, where, folder)
            ok = _same_file(where, mine)
        if not ok:
            raise StudyError(f"[controller] kind {kind!r}: a module {name} is already imported from {where}, not the "
                             f"study's {mine}: rename one of them")
    if not sys.path or sys.path[0] != str(folder):
        if str(folder) in sys.path:
            sys.path.remove(str(folder))
        sys.path.insert(0, str(folder))


def load_block_class(kind: str, search_path: str | None = None) -> type:
    """The class named by ``"package.module:BlockClass"`` (the study file's folder is importable)."""
    module, sep, name = kind.partition(":")
    if not sep or not module or not name:
        raise StudyError(f"[controller] kind {kind!r} is not one of {', '.join(BUILTIN)} nor a block "
                         "\"package.module:BlockClass\"")
    if search_path:
        _study_module_first(kind, module.partition(".")[0], Path(search_path))
    try:
        mod = importlib.import_module(module)
    except Exception as exc:
        raise StudyError(f"[controller] kind {kind!r}: cannot import {module}: {exc}") from None
    cls = getattr(mod, name, None)
    if not (isinstance(cls, type) and issubclass(cls, Block)):
        raise StudyError(f"[controller] kind {kind!r}: {module} has no Block subclass named {name}")
    return cls


def _lqr_names(model, actuate: str) -> list[str]:
    return [f"q_{s}" for s in model.states] + [f"r_{actuate}"]


def make_design(study: Study, plant=None) -> ControllerDesign:
    """The :class:`ControllerDesign` of a study (``lqr``: linearises the plant once here).

    Parameters
    ----------
    study:
        The study.
    plant:
        The opened :class:`~pyco.plant.Plant` (to map roles to FMU names for ``lqr``).
    """
    c, ref = study.controller, study.scenario.reference
    linear = None
    if c.kind == "lqr":
        linear = _linearise(study, plant)
    return ControllerDesign(kind=c.kind, reference=reference_signal(study), measure=c.measure, actuate=c.actuate,
                            step=study.scenario.step, limits=c.limits, fixed=dict(c.fixed), args=dict(c.args),
                            linear=linear, ref_output=ref.output, ref_kind=ref.kind, ref_value=ref.value,
                            ref_initial=ref.initial, ref_at=ref.at, search_path=str(study.path.parent))


def _linearise(study: Study, plant):
    from ..linearize import LinearizeError, LinearizeFailed, linearize

    c = study.controller
    md_inputs = {v.name for v in plant.fmu.variables.values() if v.causality == "input"}
    start = {plant.variable(k).name: v for k, v in study.plant.parameters.items()}
    inputs = {}
    for k, v in c.operating_point.items():
        try:
            name = plant.variable(k).name  # a role or an FMU name
        except KeyError:
            raise StudyError(f"[controller] operating_point: the plant has no variable or role {k!r}") from None
        (inputs if name in md_inputs else start)[name] = v
    for role, value in study.scenario.initial_state.items():
        start.setdefault(plant.fmu.variables[plant.roles.initial_state[role]].name, value)
    try:
        model = linearize(plant.fmu.path, parameters=start, inputs=inputs)
    except LinearizeError as exc:
        raise StudyError(f"[controller] kind lqr: {exc}") from None
    except LinearizeFailed as exc:  # the FMU failed: the study could not be prepared (exit 1), said where
        raise LinearizeFailed(f"[controller] kind lqr: {exc}") from None
    measured_vars = tuple(plant.variable(m).name for m in c.measure)
    missing = [m for m, n in zip(c.measure, measured_vars) if n not in model.outputs and n not in model.states]
    if missing:
        raise StudyError(f"[controller] lqr measures {missing}, which are neither outputs nor states of the "
                         f"linearisation (outputs {', '.join(model.outputs)}; states {', '.join(model.states)})")
    return model, measured_vars, plant.variable(c.actuate).name


def _needed(study: Study, design: ControllerDesign) -> tuple[list[str], list[str]]:
    """(required values, optional values) of the study's controller kind."""
    c = study.controller
    if c.kind == "pid":
        return [], ["kp", "ki", "kd"]
    if c.kind == "state-feedback":
        return [f"k_{m}" for m in c.measure], ["offset"]
    if c.kind == "lqr":
        return _lqr_names(design.linear[0], c.actuate), []
    return [], []


def check_study(study: Study) -> None:
    """Check a parsed study against its plant and controller; raises :class:`StudyError`.

    Opens the plant (its FMU and roles), checks every name, and builds and wires the controller of
    the midpoint design, so that nothing found wrong here can surface as a failed run.

    Parameters
    ----------
    study:
        The parsed study (:func:`pyco.tune.study.parse_study`).
    """
    from ..fmi import FMUFormatError, UnknownVariableError
    from ..master import RunSettings, SettingsError, WiringError, start_values, wire
    from ..plant import Plant, PlantConfigError

    p = study.plant
    if not p.fmu.exists():
        raise StudyError(f"[plant] fmu: {p.fmu}: no such file")
    try:
        if p.fmu.suffix.lower() == ".toml":  # Plant() would follow a role file to its FMU; a study names the FMU
            raise FMUFormatError(f"{p.fmu} is not an FMU but a TOML file: name the .fmu (its roles are read from "
                                 "the TOML of the same name beside it)")
        plant = Plant(p.fmu, interface=p.interface)
    except (FMUFormatError, PlantConfigError, UnknownVariableError) as exc:
        raise StudyError(f"[plant] {exc}") from None
    try:
        _check_names(study, plant)
        design = make_design(study, plant)
        required, optional = _needed(study, design)
        c = study.controller
        if c.kind in BUILTIN:
            known = set(required) | set(optional)
            for where, names in (("[variables]", study.variable_names), ("[controller]", tuple(c.fixed))):
                bad = [n for n in names if n not in known]
                if bad:
                    raise StudyError(f"{where} {', '.join(map(repr, bad))}: a {c.kind} controller "
                                     f"{'of ' + ', '.join(c.measure) + ' ' if c.kind != 'pid' else ''}takes "
                                     f"{', '.join(required + optional)}")
            missing = [n for n in required if n not in study.variable_names and n not in c.fixed]
            if missing:
                raise StudyError(f"a {c.kind} controller needs {', '.join(missing)}: tune them in [variables] "
                                 "or fix them in [controller]")
            if c.kind == "lqr":
                bad = [k for k in required if k in c.fixed and not c.fixed[k] > 0]
                if bad:
                    raise StudyError(f"[controller] LQR weights must be positive: {', '.join(bad)}")
            if c.args:
                raise StudyError(f"[controller] args are for user blocks; a {c.kind} controller takes none")
        elif c.operating_point:
            raise StudyError("[controller] operating_point is for kind = \"lqr\" only")
        mid = {v.name: math.sqrt(v.lower * v.upper) if v.log else (v.lower + v.upper) / 2 for v in study.variables}
        try:
            blocks = design.blocks(mid)
        except StudyError:
            raise
        except Exception as exc:  # a user block's constructor, an LQR without a solution, ...
            raise StudyError(f"[controller] {c.kind} cannot be built for the midpoint design {mid}: "
                             f"{type(exc).__name__}: {exc}") from None
        if c.actuate not in blocks[1].outputs:
            raise StudyError(f"[controller] {c.kind} writes {', '.join(blocks[1].outputs) or 'nothing'}, not the "
                             f"actuated input {c.actuate!r}")
        try:
            wiring = wire(plant, blocks)
        except WiringError as exc:
            raise StudyError(f"[controller] {exc}") from None
        _check_record_fits(study, wiring)
        # the start values as every run sets them (a variable set twice, an initial state out of
        # its range), here rather than at the first run
        s = study.scenario
        try:
            start_values(plant, RunSettings(stop_time=s.stop_time, step=s.step, parameters=dict(p.parameters),
                                            initial_state=dict(s.initial_state), tolerance=s.tolerance))
        except (SettingsError, VariableValueError, UnknownVariableError) as exc:
            raise StudyError(str(exc).replace(RANGE_ADVICE, "")) from None
    finally:
        plant.close()


def _check_record_fits(study: Study, wiring) -> None:
    """Refuse a horizon whose one run's record (every signal at every step: a study records all)
    could not be held in this machine's memory, before anything runs (it failed at the first run,
    advising a decimation a study has no key for)."""
    import os

    from ..master import RunSettings, record_slots

    s = study.scenario
    rows = int(round(s.stop_time / s.step)) + 1
    columns = 1 + len(record_slots(wiring, RunSettings(stop_time=s.stop_time, step=s.step)))  # time + what a run records
    need = rows * columns * 8
    try:
        have = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # not a POSIX system: the first run says it
        return
    if need > have:
        raise StudyError(f"[scenario] stop_time / step = {rows - 1} steps: one run's record ({columns} columns) needs "
                         f"{need / 1e9:.3g} GB, more than this machine's {have / 1e9:.3g} GB: use a larger step or a "
                         "shorter stop_time")


def _check_names(study: Study, plant) -> None:
    roles = plant.roles
    where = f"roles from {plant.role_file.name}" if plant.role_file else "the FMU's own names"
    c, ref = study.controller, study.scenario.reference

    def need(what: str, names, pool, kind: str) -> None:
        bad = [n for n in names if n not in pool]
        if bad:
            raise StudyError(f"{what} {', '.join(map(repr, bad))} is not a plant {kind} ({where}); "
                             f"the plant's {kind}s: {', '.join(pool) or 'none'}")

    need("[controller] actuate", [c.actuate], list(roles.inputs), "input")
    act = plant.variable(c.actuate)
    if c.kind in BUILTIN and act.kind != "float":
        # every run would fail at its first step (a Real for an Integer is never truncated): the
        # whole budget spent for a front of nothing, the reason only in evaluations.csv
        raise StudyError(f"[controller] a {c.kind} controller writes real numbers, and {c.actuate!r} ({act.name}) is "
                         f"a{'n' if act.type[0] in 'AEIOU' else ''} {act.type} input: actuate a Real input, or write a block "
                         "of your own that rounds")
    need("[controller] measure", c.measure, list(roles.outputs), "output")
    need("[scenario] reference output", [ref.output], list(roles.outputs), "output")
    if c.kind == "pid" and len(c.measure) != 1:
        raise StudyError(f"[controller] a pid measures one output, got {list(c.measure)}")
    if c.kind == "pid" and c.measure[0] != ref.output:
        raise StudyError(f"[controller] the pid measures {c.measure[0]!r} but the reference is for {ref.output!r}")
    if c.kind in ("state-feedback", "lqr") and ref.output not in c.measure:
        raise StudyError(f"[controller] the reference output {ref.output!r} must be among the measured {list(c.measure)}")
    bad = [n for n in study.scenario.initial_state if n not in roles.initial_state]
    if bad:
        starts = [n for n in bad if n in plant.fmu.variables and plant.fmu.variables[n].settable_at_start]
        advice = (f"; {', '.join(map(repr, starts))} {'takes' if len(starts) == 1 else 'take'} a start value: set "
                  f"{'it' if len(starts) == 1 else 'them'} under [plant] parameters, or name the states in a roles "
                  "file's [initial_state]") if starts else ""
        raise StudyError(f"[scenario] initial_state {', '.join(map(repr, bad))} is not a plant initial-state role "
                         f"({where}); the plant's initial-state roles: {', '.join(roles.initial_state) or 'none'}{advice}")
    for name in study.plant.parameters:
        try:
            v = plant.variable(name)
        except KeyError:
            raise StudyError(f"[plant] parameters: the plant has no parameter {name!r} ({where}); its parameters: "
                             f"{', '.join(roles.parameters) or 'none'}") from None
        if not v.settable_at_start:  # the rule of every run's start values (pyco.master.start_values)
            raise StudyError(f"[plant] parameters: {name!r} ({v.name}) takes no start value "
                             f"(causality={v.causality}, variability={v.variability}, initial={v.initial}); settable: "
                             "parameters, inputs and variables with an exact or approx start")
        try:  # the value too, here rather than at the first run (a study has no allow-out-of-range)
            v.coerce(study.plant.parameters[name])
        except VariableValueError as exc:
            raise StudyError(f"[plant] parameters: {str(exc).replace(RANGE_ADVICE, '')}") from None
    sig = reference_signal(study)
    if sig in roles.signals():
        raise StudyError(f"the reference signal {sig!r} clashes with a plant role of that name")
