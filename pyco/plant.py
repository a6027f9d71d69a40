"""A plant: an FMU plus the roles of its variables, so controllers are written against roles.

The roles come from a TOML file beside the FMU (``fmus/DFJM.toml`` for ``fmus/DFJM.fmu``)::

    fmu = "DFJM.fmu"            # optional when the TOML sits beside an FMU of the same stem
    [inputs]                    # role = FMU variable; the master writes these before each step
    u = "u"
    [outputs]                   # read after each step; become signals named by role
    theta = "theta"
    [parameters]                # readable signals; tunable ones can be written by schedules
    m = "m"
    [initial_state]             # parameters that set the initial state
    theta = "theta0"

Every name is checked against the model description when the plant is loaded, with the FMU's
names listed when one is missing.  An FMU without a TOML gets every input, output and tunable
parameter under its own name.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

from .fmi import FMU, FMUFormatError, Instance, UnknownVariableError, Variable

__all__ = ["PlantRoles", "Plant", "PlantConfigError", "FMUFormatError"]


class PlantConfigError(ValueError):
    """The role file is malformed or does not fit the FMU."""


_SECTIONS = ("inputs", "outputs", "parameters", "initial_state")
_CAUSALITY = {
    "inputs": ("input",),
    "outputs": ("output", "local"),
    "parameters": ("parameter", "calculatedParameter"),
    "initial_state": ("parameter",),
}


@dataclass(frozen=True)
class PlantRoles:
    """Role name -> FMU variable name, per kind of role."""

    inputs: Mapping[str, str] = field(default_factory=dict)
    outputs: Mapping[str, str] = field(default_factory=dict)
    parameters: Mapping[str, str] = field(default_factory=dict)
    initial_state: Mapping[str, str] = field(default_factory=dict)
    description: str = ""

    @classmethod
    def from_toml(cls, path: str | Path) -> tuple["PlantRoles", Path | None]:
        """Read a role file; returns the roles and the FMU path it names (if it names one)."""
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except FileNotFoundError:
            raise PlantConfigError(f"{path}: no such file") from None
        except tomllib.TOMLDecodeError as exc:
            raise PlantConfigError(f"{path}: not valid TOML: {exc}") from exc
        unknown = set(data) - {*_SECTIONS, "fmu", "description"}
        if unknown:
            raise PlantConfigError(f"{path}: unknown keys {sorted(unknown)}; expected fmu, description, {', '.join(_SECTIONS)}")
        sections = {}
        for key in _SECTIONS:
            table = data.get(key, {})
            if not isinstance(table, dict) or not all(isinstance(v, str) for v in table.values()):
                raise PlantConfigError(f"{path}: [{key}] must map role names to FMU variable names (strings)")
            sections[key] = dict(table)
        fmu = data.get("fmu")
        return cls(**sections, description=str(data.get("description", ""))), (path.parent / fmu if fmu else None)

    @classmethod
    def default_for(cls, fmu: FMU) -> "PlantRoles":
        """Every input, output and parameter of ``fmu`` under its own name."""
        vs = [v for v in fmu.variables.values() if v.kind in ("float", "int", "bool", "str", "bytes")]
        return cls(
            inputs={v.name: v.name for v in vs if v.causality == "input"},
            outputs={v.name: v.name for v in vs if v.causality == "output"},
            parameters={v.name: v.name for v in vs if v.causality in ("parameter", "calculatedParameter")},
        )

    def signals(self) -> list[str]:
        """All role names; a role name is unique across the sections (it is one signal)."""
        return [*self.inputs, *self.outputs, *self.parameters]


class Plant:
    """An FMU with validated roles.

    Parameters
    ----------
    path:
        An ``.fmu`` file (its roles are read from the ``.toml`` of the same stem beside it, if
        there is one) or a ``.toml`` role file naming its FMU with ``fmu = "..."``.
    roles:
        Roles to use instead of a TOML file.
    compile_sources:
        Build a binary from the FMU's ``sources/`` when it has none for this platform.
    fmu_names:
        Ignore any role file: every input, output and parameter under the FMU's own name (what
        the open-loop CLI uses for an arbitrary FMU).
    interface:
        ``"cs"``, ``"me"`` or ``None`` (Co-Simulation when the FMU has it), see :class:`pyco.fmi.FMU`.
    """

    def __init__(self, path: str | Path, roles: PlantRoles | None = None, compile_sources: bool = False,
                 fmu_names: bool = False, interface: str | None = None):
        path = Path(path)
        toml_path: Path | None = None
        if fmu_names:
            fmu_path = path
        elif path.suffix == ".toml":
            toml_path = path
            roles_from_file, fmu_path = PlantRoles.from_toml(path)
            roles = roles or roles_from_file
            fmu_path = fmu_path or path.with_suffix(".fmu")
        else:
            fmu_path = path
            if roles is None and path.with_suffix(".toml").exists():
                toml_path = path.with_suffix(".toml")
                roles, named = PlantRoles.from_toml(toml_path)
                if named is not None and named.resolve() != path.resolve():
                    # roles written for another FMU: names they share would be wired silently
                    raise PlantConfigError(f"{toml_path}: its fmu = {named.name!r} names another FMU than {path.name} "
                                           "beside it: correct the key, or open the FMU it names")
        self.fmu = FMU(fmu_path, compile_sources=compile_sources, interface=interface)
        self.roles = roles if roles is not None else PlantRoles.default_for(self.fmu)
        self.role_file = toml_path
        self._instance: Instance | None = None
        self._extra: list[Instance] = []  # more instances for lockstep batches
        try:
            self._validate()
        except BaseException:
            self.fmu.close()  # a plant that fails its checks leaves no extracted directory behind
            raise

    @property
    def instance(self) -> Instance:
        """The plant's one FMU instance, created on first use and reset by every run."""
        if self._instance is None:
            self._instance = self.fmu.instantiate(self.name)
        return self._instance

    @property
    def name(self) -> str:
        return self.fmu.model_description.modelName

    def _validate(self) -> None:
        seen: dict[str, str] = {}
        where = f" (roles from {self.role_file})" if self.role_file else ""
        for section in _SECTIONS:
            mapping = getattr(self.roles, section)
            if section != "initial_state":
                for role in mapping:
                    if role in seen:
                        raise PlantConfigError(f"role {role!r} appears in both [{seen[role]}] and [{section}]{where}")
                    seen[role] = section
            try:
                found = self.fmu.lookup(list(mapping.values()), causality=_CAUSALITY[section],
                                        what=f"{' or '.join(_CAUSALITY[section])} variable")
            except UnknownVariableError as exc:
                raise UnknownVariableError(f"[{section}]{where}: {exc}") from None
            for v in found:
                if v.kind not in ("float", "int", "bool", "str", "bytes"):
                    raise PlantConfigError(f"[{section}]{where}: {v.name} is {v.type}, which pyco cannot exchange")

    def instances(self, n: int) -> list[Instance]:
        """``n`` instances of the FMU for a lockstep batch: the plant's own first, more created as needed."""
        if n > 1 and self.fmu.can_be_instantiated_only_once:
            raise FMUFormatError(f"{self.fmu.path.name} can be instantiated only once per process: no batches")
        while len(self._extra) < n - 1:
            self._extra.append(self.fmu.instantiate(f"{self.name}#{len(self._extra) + 1}"))
        return [self.instance, *self._extra[: n - 1]]

    def discard_instances(self) -> None:
        """Free every instance; the next run instantiates afresh.

        The masters call this after a run the FMU ended or failed: ``fmi2Reset`` is not always
        enough to bring such an FMU back (the Reference FMUs keep their terminate flag across it).
        """
        for inst in [*self._extra, *([self._instance] if self._instance is not None else [])]:
            try:
                inst.terminate()
            except Exception:  # an instance in error state may refuse; it is freed anyway
                pass
            inst.free()
        self._extra = []
        self._instance = None

    def variable(self, role_or_name: str) -> Variable:
        """The FMU variable behind a role name (or an FMU variable name itself)."""
        for section in _SECTIONS:
            mapping = getattr(self.roles, section)
            if role_or_name in mapping:
                return self.fmu.variables[mapping[role_or_name]]
        try:
            return self.fmu.variable(role_or_name)
        except UnknownVariableError as exc:
            roles = self.roles.signals() + list(self.roles.initial_state.values())
            raise UnknownVariableError(f"{exc}. Roles: {', '.join(roles)}") from None

    def role_variables(self, section: str) -> list[Variable]:
        """The FMU variables behind one section's roles (``inputs``, ``outputs``, ...), in role order."""
        return [self.fmu.variables[name] for name in getattr(self.roles, section).values()]

    def is_tunable(self, role: str) -> bool:
        v = self.variable(role)
        return v.causality == "parameter" and v.variability == "tunable"

    def close(self) -> None:
        for inst in self._extra:
            inst.free()
        self._extra = []
        if self._instance is not None:
            try:
                self._instance.terminate()
            except Exception:  # an instance in error state may refuse; it is freed anyway
                pass
            self._instance.free()
            self._instance = None
        self.fmu.close()

    def __enter__(self) -> "Plant":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Plant({self.name!r}, inputs={list(self.roles.inputs)}, outputs={list(self.roles.outputs)})"

