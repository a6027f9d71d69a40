"""A thin FMI layer over fmpy: open, instantiate, reset, typed set/get, step.

This module (with :mod:`pyco.fmi3` for FMI 3.0 Co-Simulation and :mod:`pyco.modelexchange` for
Model Exchange FMUs, which the master steps by integrating them itself) is all that talks to fmpy
and ctypes. Every kind of FMU gives the master the same small API, :class:`Instance`'s:
``reset``, ``setup_experiment``, ``enter_initialization_mode``, ``exit_initialization_mode``,
``set_values``/``get_values`` (typed, by :class:`~pyco.variables.Variable`), ``do_step``,
``stepper(inputs, outputs)`` for the loop, ``terminate``, ``free``. It adds what fmpy leaves to the
caller:

* **checks with clear messages** when an FMU is opened: missing file, not a zip archive, no model
  description, FMI 1.0, array or clocked variables (FMI 3.0), no binary for this platform (with the
  way out when the FMU carries ``sources/``);
* **the FMU ending the run** (``fmi2Discard`` with ``fmi2Terminated``, FMI 3.0's
  ``terminateSimulation``) raised as :class:`FMUTerminated`, which the master reports as its own
  status, not as an error;
* **a fast path** (:class:`Stepper`): the FMI functions bound once as raw ctypes pointers with
  preallocated arrays, which is what makes a Python co-simulation loop cost little more than the
  FMU itself (measured on these machines: declaring ``argtypes`` costs ~20 % per call).

Every FMI error raises :class:`FMUError` carrying the messages the FMU logged.
"""

from __future__ import annotations

import ctypes
import difflib
import functools
import hashlib
import os
import shlex
import shutil
import subprocess
import tempfile
import warnings
import weakref
import zipfile
import zlib
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import fmpy
import numpy as np
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

from .variables import Variable, VariableValueError, variable_from_fmpy

__all__ = [
    "BatchStepper",
    "FMUError",
    "FMUTerminated",
    "FMUFormatError",
    "MissingInterfaceError",
    "UnsupportedFMUError",
    "UnknownVariableError",
    "Variable",
    "VariableValueError",
    "FMU",
    "Instance",
    "Stepper",
]

_STATUS = {0: "OK", 1: "Warning", 2: "Discard", 3: "Error", 4: "Fatal", 5: "Pending"}


class FMUFormatError(ValueError):
    """The file is not an FMU pyco can run (missing, corrupt, wrong FMI version or kind, no binary)."""


class UnsupportedFMUError(FMUFormatError):
    """A well-formed FMU using what pyco cannot run yet (array or clock variables)."""


class MissingInterfaceError(FMUFormatError):
    """The FMU lacks the interface asked for (``interface`` is ``"cs"`` or ``"me"``)."""

    def __init__(self, message: str, interface: str):
        super().__init__(message)
        self.interface = interface


class UnknownVariableError(KeyError):
    """A variable name the FMU does not have; the message lists the ones it has."""

    def __str__(self) -> str:  # KeyError would quote the whole message
        return str(self.args[0])


class FMUError(RuntimeError):
    """An FMI call returned an error status; ``log`` holds the FMU's own messages."""

    def __init__(self, call: str, status: int, log: Sequence[str] = ()):
        self.call = call
        self.status = status
        self.log = list(log)
        detail = ("; FMU log: " + " | ".join(self.log[-5:])) if self.log else ""
        super().__init__(f"{call} returned {_STATUS.get(status, status)}{detail}")


class FMUTerminated(FMUError):
    """The FMU ended the simulation itself (``fmi2Discard`` + ``fmi2Terminated``, FMI 3.0's
    ``terminateSimulation``): not a failure; ``time`` is the last time it reached."""

    def __init__(self, call: str, time: float, log: Sequence[str] = ()):
        self.time = float(time)
        FMUError.__init__(self, call, 2, log)
        detail = ("; FMU log: " + " | ".join(self.log[-3:])) if self.log else ""
        self.args = (f"the FMU ended the simulation at t = {self.time:.6g} ({call}){detail}",)

    def __str__(self) -> str:
        return self.args[0]



def _unknown(names: Sequence[str], known: Sequence[str], what: str, fmu: str) -> UnknownVariableError:
    bad = ", ".join(repr(n) for n in names)
    hints = []
    for n in names:
        close = difflib.get_close_matches(n, known, n=3)
        if close:
            hints.append(f"{n!r}: did you mean {', '.join(close)}?")
    listing = ", ".join(known)
    return UnknownVariableError(
        f"{fmu} has no {what} named {bad}. " + (" ".join(hints) + " " if hints else "") + f"It has: {listing}"
    )


def _fmi_version(path: Path) -> str:
    """The ``fmiVersion`` attribute, read before fmpy parses the rest (FMI 1.0 and 3.0 differ)."""
    import xml.etree.ElementTree as ET

    try:
        if path.is_dir():
            root = ET.parse(path / "modelDescription.xml").getroot()
        else:
            with zipfile.ZipFile(path) as zf, zf.open("modelDescription.xml") as f:
                root = ET.parse(f).getroot()
    except (ET.ParseError, KeyError, OSError) as exc:
        raise FMUFormatError(f"{path}: cannot read modelDescription.xml: {exc}") from exc
    return root.get("fmiVersion", "")


MAX_EXTRACT_BYTES = 1 << 30  # default limit on an FMU's extracted size (PYCO_MAX_EXTRACT_BYTES overrides)


def check_archive(path: Path, entries: Sequence[zipfile.ZipInfo], limit: int | None = None) -> None:
    """Refuse an archive with entries outside its directory or a declared size above ``limit`` bytes.

    The check uses the sizes the archive declares; :mod:`zipfile` never extracts more than an
    entry declares (it fails the entry's checksum instead), so the limit holds for what lands on disk.
    """
    if limit is None:
        text = os.environ.get("PYCO_MAX_EXTRACT_BYTES") or str(MAX_EXTRACT_BYTES)
        try:
            limit = int(float(text))
        except ValueError:
            raise ValueError(f"PYCO_MAX_EXTRACT_BYTES must be a number of bytes, got {text!r}") from None
    for e in entries:
        parts = e.filename.replace("\\", "/").split("/")
        if e.filename.startswith(("/", "\\")) or ".." in parts or ":" in parts[0]:
            raise FMUFormatError(f"{path} is not a safe FMU: entry {e.filename!r} points outside the archive")
    total = sum(e.file_size for e in entries)
    if total > limit:
        raise FMUFormatError(f"{path} would extract to {total / 2**20:.1f} MiB, over the limit of {limit / 2**20:.0f} MiB "
                             "(set PYCO_MAX_EXTRACT_BYTES to allow more)")


@dataclass(frozen=True)
class Experiment:
    """An FMU's default experiment: start, stop, step size and tolerance, ``None`` where not given."""

    start: float | None
    stop: float | None
    step: float | None
    tolerance: float | None


class FMU:
    """An FMI 2.0 or 3.0 FMU on disk: checked, extracted once, its variables indexed.

    Parameters
    ----------
    path:
        The ``.fmu`` file (or a directory holding an extracted FMU).
    compile_sources:
        When the FMU has no binary for this platform but carries ``sources/``, build one with
        fmpy's ``build_platform_binary`` (needs cmake and a C compiler) instead of failing.
    interface:
        ``"cs"`` (Co-Simulation: the FMU steps itself), ``"me"`` (Model Exchange: pyco integrates
        it, :mod:`pyco.modelexchange`) or ``None``: Co-Simulation when the FMU has it, else Model
        Exchange.
    max_extract_bytes:
        Refuse an FMU whose entries declare more than this many bytes (default:
        ``PYCO_MAX_EXTRACT_BYTES`` or 1 GiB).
    """

    def __init__(self, path: str | Path, compile_sources: bool = False, interface: str | None = None,
                 max_extract_bytes: int | None = None):
        self.path = Path(path)
        if not self.path.exists():
            raise FMUFormatError(f"{self.path}: no such file")
        if interface not in (None, "cs", "me"):
            raise FMUFormatError(f"interface must be 'cs' or 'me', got {interface!r}")
        self._tmp: str | None = None
        self._cleanup: weakref.finalize | None = None
        if self.path.is_dir():
            self.unzip_dir = self.path
        else:
            if not zipfile.is_zipfile(self.path):
                raise FMUFormatError(f"{self.path} is not an FMU: it is not a zip archive")
            with zipfile.ZipFile(self.path) as zf:
                names = set(zf.namelist())
                check_archive(self.path, zf.infolist(), max_extract_bytes)
                try:
                    bad = zf.testzip()
                except (zlib.error, zipfile.BadZipFile, EOFError) as exc:  # a deflated member that cannot inflate
                    raise FMUFormatError(f"{self.path} is corrupt: {exc}") from None
            if bad is not None:
                raise FMUFormatError(f"{self.path} is corrupt: {bad} fails its checksum")
            if "modelDescription.xml" not in names:
                raise FMUFormatError(f"{self.path} is not an FMU: it has no modelDescription.xml")
        version = _fmi_version(self.path)
        if not (version.startswith("2.") or version.startswith("3.")):
            raise FMUFormatError(
                f"{self.path} is an FMI {version or '(unknown)'} FMU; pyco runs FMI 2.0 and 3.0 FMUs: "
                "re-export the model as FMI 2.0 or 3.0"
            )
        try:
            md = fmpy.read_model_description(str(self.path), validate=False)
        except Exception as exc:  # fmpy raises plain Exceptions for malformed XML
            raise FMUFormatError(f"{self.path}: cannot read modelDescription.xml: {exc}") from exc
        self.variables: dict[str, Variable] = {v.name: variable_from_fmpy(v) for v in md.modelVariables}
        unsupported = [f"{v.name} ({'array' if v.dimensions else v.type if v.kind == 'clock' else 'clocked'})"
                       for v in self.variables.values() if v.dimensions or v.kind == "clock" or v.clocked]
        if unsupported:
            raise UnsupportedFMUError(
                f"{self.path} uses what pyco does not support yet: array and clock variables "
                f"({', '.join(unsupported[:8])}{', ...' if len(unsupported) > 8 else ''}); pyco runs scalar "
                "Float/Int/UInt/Boolean/String/Enumeration/Binary variables without clocks"
            )
        self.fmi_version: int = 3 if version.startswith("3.") else 2
        has = {"cs": md.coSimulation is not None, "me": md.modelExchange is not None}
        if interface is None:
            interface = "cs" if has["cs"] else "me" if has["me"] else None
            if interface is None:
                raise FMUFormatError(f"{self.path} declares neither Co-Simulation nor Model Exchange")
        elif not has[interface]:
            kind = {"cs": "Co-Simulation", "me": "Model Exchange"}
            other = "me" if interface == "cs" else "cs"
            raise MissingInterfaceError(
                f"{self.path} has no {kind[interface]} interface (it has {kind[other]}: "
                f"use interface={other!r} / --interface {other})", interface
            )
        self.interface: str = interface
        self.model_description = md
        self.kind = md.coSimulation if interface == "cs" else md.modelExchange
        self.model_identifier: str = self.kind.modelIdentifier
        self.guid: str = md.guid
        platforms = fmpy.supported_platforms(str(self.path))
        if fmpy.platform not in platforms:
            if "c-code" in platforms and compile_sources:
                self._extract()
                from fmpy.build import build_platform_binary

                build = Path(tempfile.mkdtemp(prefix="pyco-build-"))
                try:
                    build_platform_binary(self.unzip_dir, build_dir=build)
                except BaseException:
                    self.close()  # no extracted directory left behind by a failed build
                    raise
                finally:
                    shutil.rmtree(build, ignore_errors=True)
            elif "c-code" in platforms:
                raise FMUFormatError(
                    f"{self.path} has no binary for {fmpy.platform} (it has: "
                    f"{', '.join(p for p in platforms if p != 'c-code') or 'none'}), but it carries "
                    "sources/: open it with compile_sources=True (CLI: --compile) to build one"
                )
            else:
                raise FMUFormatError(
                    f"{self.path} has no binary for {fmpy.platform} and no sources to build one "
                    f"(it has: {', '.join(platforms) or 'none'})"
                )
        if not self.path.is_dir() and self._tmp is None:
            self._extract()

    def _extract(self) -> None:
        if self._tmp is None and not self.path.is_dir():
            self._tmp = tempfile.mkdtemp(prefix=f"pyco-{self.path.stem}-")
            # removed by close(), or when the FMU is collected or the interpreter exits
            self._cleanup = weakref.finalize(self, shutil.rmtree, self._tmp, ignore_errors=True)
            try:
                fmpy.extract(str(self.path), unzipdir=self._tmp)
            except OSError as exc:  # a full or unwritable temp directory
                self.close()
                raise FMUFormatError(f"{self.path}: cannot extract it to {tempfile.gettempdir()}: {exc}") from None
            self.unzip_dir = Path(self._tmp)

    # -- names ---------------------------------------------------------------------------------

    def variable(self, name: str, *, causality: Sequence[str] | None = None, what: str = "variable") -> Variable:
        """Look a variable up by name, optionally requiring one of ``causality``."""
        return self.lookup([name], causality=causality, what=what)[0]

    def lookup(self, names: Sequence[str], *, causality: Sequence[str] | None = None,
               what: str = "variable") -> list[Variable]:
        """Variables for ``names``; unknown names raise one error listing what the FMU has."""
        pool = [v for v in self.variables.values() if causality is None or v.causality in causality]
        known = {v.name: v for v in pool}
        missing = [n for n in names if n not in known]
        if missing:
            raise _unknown(missing, list(known), what, self.path.name)
        return [known[n] for n in names]

    @property
    def default_experiment(self):
        return self.model_description.defaultExperiment

    def experiment(self) -> "Experiment":
        """The default experiment as numbers (fmpy keeps the attributes as strings; absent ones are
        ``None``, and so is a tolerance that is not positive and finite: it is no tolerance, CVode
        refuses it and RunSettings would too, so every caller takes it as none declared)."""
        de = self.model_description.defaultExperiment

        def num(x):
            try:
                return None if x in (None, "") else float(x)
            except (TypeError, ValueError):
                return None

        if de is None:
            return Experiment(None, None, None, None)
        tol = num(de.tolerance)
        return Experiment(num(de.startTime), num(de.stopTime), num(de.stepSize),
                          tol if tol is not None and np.isfinite(tol) and tol > 0 else None)

    @property
    def can_be_instantiated_only_once(self) -> bool:
        return bool(self.kind.canBeInstantiatedOnlyOncePerProcess)

    def instantiate(self, name: str = "pyco") -> "Instance":
        """Load the binary and create one instance (reuse it across runs with :meth:`Instance.reset`).

        Every kind of FMU gives an object with :class:`Instance`'s methods: FMI 2.0 Co-Simulation
        an :class:`Instance`, FMI 3.0 Co-Simulation a :class:`pyco.fmi3.Instance3`, Model Exchange
        a :class:`pyco.modelexchange.MEInstance`.
        """
        if self.interface == "me":
            from .modelexchange import MEInstance

            return MEInstance(self, name)
        if self.fmi_version == 3:
            from .fmi3 import Instance3

            return Instance3(self, name)
        return Instance(self, name)

    def close(self) -> None:
        """Remove the extracted directory (the FMU cannot be instantiated afterwards)."""
        if self._cleanup is not None:
            self._cleanup()
            self._cleanup = None
        self._tmp = None

    def __enter__(self) -> "FMU":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"FMU({str(self.path)!r}, model={self.model_description.modelName!r})"


class FMICalls:
    """What every kind of instance shares (FMI 2.0/3.0, CS/ME): the FMU's log and FMI calls through
    fmpy that raise :class:`FMUError` with that log."""

    log: deque

    def _log(self, status, category, message) -> None:
        """Keep one message the FMU logged (fmpy's logger callbacks of every version end here)."""
        text = message.decode(errors="replace") if isinstance(message, bytes) else str(message)
        cat = category.decode(errors="replace") if isinstance(category, bytes) else str(category)
        self.log.append(f"[{_STATUS.get(status, status)}] {cat}: {text}")

    def _call(self, name: str, fn, *args):
        try:
            return fn(*args)
        except Exception as exc:  # fmpy raises FMICallException (with a status) on a failing call
            if not hasattr(exc, "status"):
                raise  # a bug on this side of the call, not the FMU's: never report it as an FMI error
            raise FMUError(name, exc.status, self.log) from exc


class Instance(FMICalls):
    """One instantiated co-simulation slave; the FMI calls, each raising :class:`FMUError` on failure."""

    def __init__(self, fmu: FMU, name: str = "pyco"):
        self.fmu = fmu
        self.log: deque[str] = deque(maxlen=200)
        cwd = os.getcwd()
        try:
            self._slave = FMU2Slave(guid=fmu.guid, unzipDirectory=str(fmu.unzip_dir),
                                    modelIdentifier=fmu.model_identifier, instanceName=name)
        except Exception as exc:  # not a shared library, one without the FMI functions (fmpy: plain Exception)
            os.chdir(cwd)  # fmpy loads from inside the binaries directory and does not come back on failure
            raise FMUFormatError(f"{fmu.path}: its binary for {fmpy.platform} cannot be loaded: {exc}") from None
        self._callbacks = fmi2CallbackFunctions()
        # The message arrives unformatted when an FMU passes printf arguments (ctypes cannot read
        # C varargs). fmpy's addLoggerProxy would format it, but it keeps one global slot for the
        # Python logger, so with two instances alive it calls the wrong (or a freed) callback.
        # pyco.export's FMUs pass the finished message.
        self._callbacks.logger = fmi2CallbackLoggerTYPE(self._on_log)
        try:
            self._slave.instantiate(callbacks=self._callbacks)
        except Exception as exc:
            raise FMUError("fmi2Instantiate", 3, self.log) from exc
        self._component = self._slave.component
        self._lib = self._slave.dll
        self._do_step = None  # fmi2DoStep without fmpy's wrapper (which raises on Discard, losing the status)

    def _on_log(self, env, instance, status, category, message):
        self._log(status, category, message)

    def _check(self, call: str, status: int) -> None:
        if status > 1:
            raise FMUError(call, status, self.log)

    def setup_experiment(self, start_time: float = 0.0, tolerance: float | None = None,
                         stop_time: float | None = None) -> None:
        self._call("fmi2SetupExperiment", self._slave.setupExperiment, tolerance, start_time, stop_time)

    def enter_initialization_mode(self) -> None:
        self._call("fmi2EnterInitializationMode", self._slave.enterInitializationMode)

    def exit_initialization_mode(self) -> None:
        self._call("fmi2ExitInitializationMode", self._slave.exitInitializationMode)

    def reset(self) -> None:
        self.log.clear()
        self._call("fmi2Reset", self._slave.reset)

    def set_real(self, vrs: Sequence[int], values: Sequence[float]) -> None:
        self._call("fmi2SetReal", self._slave.setReal, list(vrs), [float(v) for v in values])

    def get_real(self, vrs: Sequence[int]) -> list[float]:
        return self._call("fmi2GetReal", self._slave.getReal, list(vrs))

    def set_values(self, variables: Sequence[Variable], values: Sequence) -> None:
        """Write ``values`` (already checked by :meth:`Variable.coerce`) to ``variables``."""
        fmi2_set_values(self, self._slave, variables, values)

    def get_values(self, variables: Sequence[Variable]) -> list:
        """Current values of ``variables``: float, int, bool or str by type."""
        return fmi2_get_values(self, self._slave, variables)

    def do_step(self, t: float, h: float) -> None:
        """One communication step; raises :class:`FMUTerminated` when the FMU ends the simulation."""
        if self._do_step is None:
            self._do_step = self._lib["fmi2DoStep"]
            self._do_step.restype = ctypes.c_int
        status = self._do_step(ctypes.c_void_p(self._component), ctypes.c_double(t), ctypes.c_double(h), ctypes.c_int(1))
        if status > 1:
            _raise_step(self, status, t)

    def terminated_at(self) -> float | None:
        """After a discarded step: the last time reached when the FMU ended the simulation, else ``None``."""
        try:
            if self._slave.getBooleanStatus(3):  # fmi2Terminated
                return self._slave.getRealStatus(2)  # fmi2LastSuccessfulTime
        except Exception:  # an FMU without the status functions: not a termination we can tell
            return None
        return None

    def get_state(self):
        return self._call("fmi2GetFMUstate", self._slave.getFMUstate)

    def set_state(self, state) -> None:
        self._call("fmi2SetFMUstate", self._slave.setFMUstate, state)

    def free_state(self, state) -> None:
        self._call("fmi2FreeFMUstate", self._slave.freeFMUstate, state)

    def stepper(self, inputs: Sequence[Variable], outputs: Sequence[Variable]) -> "Stepper | TypedStepper":
        """The fast path for one loop: set ``inputs``, step, get ``outputs``.

        Real-only loops get raw ctypes pointers (:class:`Stepper`); any other type the typed calls.
        """
        if all(v.kind == "float" for v in (*inputs, *outputs)):
            return Stepper(self, [v.value_reference for v in inputs], [v.value_reference for v in outputs])
        return TypedStepper(self, inputs, outputs)

    def terminate(self) -> None:
        self._call("fmi2Terminate", self._slave.terminate)

    def free(self) -> None:
        if self._slave is not None:
            self._slave.freeInstance()
            self._slave = None


_FMI2_SET = {"float": ("fmi2SetReal", "setReal"), "int": ("fmi2SetInteger", "setInteger"),
             "bool": ("fmi2SetBoolean", "setBoolean"), "str": ("fmi2SetString", "setString")}
_FMI2_GET = {"float": ("fmi2GetReal", "getReal"), "int": ("fmi2GetInteger", "getInteger"),
             "bool": ("fmi2GetBoolean", "getBoolean"), "str": ("fmi2GetString", "getString")}


def fmi2_set_values(owner, fmu2, variables: Sequence[Variable], values: Sequence) -> None:
    """Typed FMI 2.0 writes through fmpy's ``fmu2`` (a slave or a model), one call per type present."""
    for kind, idx in _by_kind(variables).items():
        if kind not in _FMI2_SET:
            raise VariableValueError(f"{variables[idx[0]].name}: FMI 2.0 has no {kind} variables")
        call, method = _FMI2_SET[kind]
        vals = [values[i] for i in idx]
        if kind == "str":
            vals = [str(v) for v in vals]  # fmpy encodes them
        elif kind == "float":
            vals = [float(v) for v in vals]
        elif kind == "int":
            vals = [int(v) for v in vals]
        else:
            vals = [bool(v) for v in vals]
        owner._call(call, getattr(fmu2, method), [variables[i].value_reference for i in idx], vals)


def fmi2_get_values(owner, fmu2, variables: Sequence[Variable]) -> list:
    """Typed FMI 2.0 reads through fmpy's ``fmu2``, values in the order asked."""
    out: list = [None] * len(variables)
    for kind, idx in _by_kind(variables).items():
        call, method = _FMI2_GET[kind]
        vals = owner._call(call, getattr(fmu2, method), [variables[i].value_reference for i in idx])
        for i, v in zip(idx, vals):
            out[i] = _typed(kind, v)
    return out


def _by_kind(variables: Sequence[Variable]) -> dict[str, list[int]]:
    groups: dict[str, list[int]] = {}
    for i, v in enumerate(variables):
        groups.setdefault(v.kind, []).append(i)
    return groups


def _typed(kind: str, v):
    if kind == "bool":
        return bool(v)
    if kind == "str":
        return v.decode(errors="replace") if isinstance(v, bytes) else ("" if v is None else str(v))
    if kind == "int":
        return int(v)
    return v


def _raise_step(instance, status: int, t: float):
    """A failed step: :class:`FMUTerminated` when the FMU ended the run (Discard + Terminated), else the error."""
    if status == 2:
        t_end = instance.terminated_at()
        if t_end is not None:
            raise FMUTerminated("fmi2DoStep returned Discard and fmi2Terminated", t_end, instance.log)
    raise FMUError("fmi2DoStep", status, instance.log)


class Stepper:
    """Raw ctypes pointers and preallocated arrays for the per-step calls of one Real-only loop.

    ``step(t, h, values)`` sets the inputs, calls ``fmi2DoStep`` and returns the outputs as a list
    of floats; a failing call raises :class:`FMUError` with the FMU's log (:class:`FMUTerminated`
    when the FMU ended the simulation: the outputs are then those at its last time).
    """

    def __init__(self, instance: Instance, inputs: Sequence[int], outputs: Sequence[int]):
        lib = instance._lib
        self._instance = instance
        self._comp = ctypes.c_void_p(instance._component)
        # lib[name] gives a fresh pointer without fmpy's argtypes: the cheaper call form
        self._set = lib["fmi2SetReal"]
        self._get = lib["fmi2GetReal"]
        self._step = lib["fmi2DoStep"]
        for fn in (self._set, self._get, self._step):
            fn.restype = ctypes.c_int
        self.n_in = len(inputs)
        self.n_out = len(outputs)
        self._in_vr = (ctypes.c_uint * max(self.n_in, 1))(*inputs)
        self._out_vr = (ctypes.c_uint * max(self.n_out, 1))(*outputs)
        self._in_val = (ctypes.c_double * max(self.n_in, 1))()
        self._out_val = (ctypes.c_double * max(self.n_out, 1))()
        self._n_in = ctypes.c_size_t(self.n_in)
        self._n_out = ctypes.c_size_t(self.n_out)
        self._t = ctypes.c_double()
        self._h = ctypes.c_double()
        self._true = ctypes.c_int(1)

    def read(self) -> list[float]:
        status = self._get(self._comp, self._out_vr, self._n_out, self._out_val)
        if status > 1:
            raise FMUError("fmi2GetReal", status, self._instance.log)
        return self._out_val[: self.n_out]

    def write(self, values: Sequence[float]) -> None:
        """Set the inputs without stepping (in initialization mode, before the first step)."""
        buf = self._in_val
        for i, v in enumerate(values):
            buf[i] = v
        if self.n_in:
            status = self._set(self._comp, self._in_vr, self._n_in, buf)
            if status > 1:
                raise FMUError("fmi2SetReal", status, self._instance.log)

    def step(self, t: float, h: float, values: Sequence[float]) -> list[float]:
        buf = self._in_val
        for i, v in enumerate(values):
            buf[i] = v
        if self.n_in:
            status = self._set(self._comp, self._in_vr, self._n_in, buf)
            if status > 1:
                raise FMUError("fmi2SetReal", status, self._instance.log)
        self._t.value = t
        self._h.value = h
        status = self._step(self._comp, self._t, self._h, self._true)
        if status > 1:
            _raise_step(self._instance, status, t)
        status = self._get(self._comp, self._out_vr, self._n_out, self._out_val)
        if status > 1:
            raise FMUError("fmi2GetReal", status, self._instance.log)
        return self._out_val[: self.n_out]


class TypedStepper:
    """The loop's calls for any variable types and any instance (FMI 2.0/3.0, CS or ME).

    Same interface as :class:`Stepper`; inputs are checked by kind (a Real value for an Integer
    input is refused, not truncated) and outputs come back typed.
    """

    def __init__(self, instance, inputs: Sequence[Variable], outputs: Sequence[Variable]):
        self._instance = instance
        self.inputs = list(inputs)
        self.outputs = list(outputs)
        self.n_in = len(self.inputs)
        self.n_out = len(self.outputs)
        self._float_in = all(v.kind == "float" for v in self.inputs)

    def read(self) -> list:
        return self._instance.get_values(self.outputs) if self.outputs else []

    def write(self, values: Sequence) -> None:
        if not self.n_in:
            return
        if self._float_in:
            vals = [float(v) for v in values]
        else:
            vals = [v if var.kind == "float" else var.coerce(_scalar(v), check_range=False)
                    for var, v in zip(self.inputs, values)]
        self._instance.set_values(self.inputs, vals)

    def step(self, t: float, h: float, values: Sequence) -> list:
        self.write(values)
        self._instance.do_step(t, h)
        return self.read()


def _scalar(v):
    """numpy scalars as Python ones, so a block's ``np.float64(2.0)`` passes as an integer 2."""
    return v.item() if isinstance(v, np.generic) else v


# -- batches ---------------------------------------------------------------------------------------


def private_cache_dir(*parts: str) -> Path:
    """A per-user cache directory only its owner can enter (mode 0700), created if missing.

    ``PYCO_CACHE_DIR`` (else ``$XDG_CACHE_HOME/pyco``, else ``~/.cache/pyco``) joined with
    ``parts``. A directory that exists but belongs to someone else, or that others can write, is
    refused (``PermissionError``): what sits in it could have been planted.
    """
    root = Path(os.environ.get("PYCO_CACHE_DIR") or Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "pyco")
    path = root.joinpath(*parts)
    path.mkdir(mode=0o700, parents=True, exist_ok=True)
    for d in [root, *(root.joinpath(*parts[: i + 1]) for i in range(len(parts)))]:
        st = d.stat()
        if st.st_uid != os.getuid():
            raise PermissionError(f"cache directory {d} belongs to another user; set PYCO_CACHE_DIR to a directory of yours")
        if st.st_mode & 0o077:
            os.chmod(d, 0o700)  # ours but open to others: close it (what is already inside gets verified)
    return path


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _build_helper(cc: list[str], src: Path, lib: Path) -> str | None:
    """Compile the helper to ``lib`` (with its hash beside it); the failure's reason, or ``None``."""
    tmp = lib.with_name(f".{lib.name}.{os.getpid()}.tmp")
    try:
        proc = subprocess.run([*cc, "-O2", "-shared", "-fPIC", "-o", str(tmp), str(src)], capture_output=True, text=True)
    except OSError as exc:
        return f"{shlex.join(cc)} could not be run: {exc}"
    if proc.returncode != 0:
        tmp.unlink(missing_ok=True)
        last = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ["no output"]
        return f"{shlex.join(cc)} failed: {last[0]}"
    digest = lib.with_suffix(".sha256")
    digest.write_text(_sha256(tmp) + "\n")
    os.replace(tmp, lib)
    return None


@functools.lru_cache(maxsize=None)
def _batch_helper() -> ctypes.CDLL | None:
    """The compiled batch loop (``pyco/c/step_batch.c``), built once per source version and compiler.

    It lives in a private cache (:func:`private_cache_dir`) with its SHA-256 beside it, checked
    before every load: a truncated, tampered or foreign library is rebuilt, never loaded. ``CC``
    may carry flags (``CC="gcc -O2"``). Returns ``None`` when it cannot be built (no compiler, a
    failing build), with one warning saying why and what it costs; :class:`BatchStepper` then
    loops in Python.
    """
    src = Path(__file__).with_name("c") / "step_batch.c"
    cc = shlex.split(os.environ.get("CC") or "gcc")
    digest = hashlib.sha256(src.read_bytes() + "\0".join(cc).encode()).hexdigest()[:16]
    try:
        lib = private_cache_dir() / f"step_batch-{digest}.so"
    except OSError as exc:
        return _no_helper(f"no private cache directory: {exc}")
    if not cc or shutil.which(cc[0]) is None:
        return _no_helper(f"no C compiler ({shlex.join(cc) or 'CC is empty'} not found; set CC)")
    for attempt in range(2):
        recorded = lib.with_suffix(".sha256")
        if lib.exists() and recorded.exists() and recorded.read_text().strip() == _sha256(lib):
            try:
                helper = ctypes.CDLL(str(lib))
                helper.pyco_step_batch, helper.pyco_get_batch  # noqa: B018 (a library without them is not ours)
                return helper
            except (OSError, AttributeError):
                pass
        if attempt == 0:
            lib.unlink(missing_ok=True)
            why = _build_helper(cc, src, lib)
            if why is not None:
                return _no_helper(why)
    return _no_helper(f"the library built at {lib} does not load")


def _no_helper(why: str) -> None:
    warnings.warn(f"pyco: the compiled batch helper is not available ({why}); batches step in a Python loop "
                  "instead, about 4.5x slower per batch step", RuntimeWarning, stacklevel=3)
    return None


class BatchStepper:
    """Set inputs, step and get outputs for N instances of one FMU in one call per step.

    ``u`` is an ``(N, n_in)`` array, the outputs come back as an ``(N, n_out)`` array, and
    ``status`` holds each instance's last FMI status; an instance whose call fails is reported
    there and left out of later steps (``active``), the others go on. An instance whose FMU ended
    the simulation has its last time in ``terminated`` (NaN for the others) and its outputs at
    that time in ``y``.

    Parameters
    ----------
    instances:
        The instances (all of the same FMU).
    inputs, outputs:
        Variables written before and read after each step.
    compiled:
        Use the compiled helper (default: when a C compiler is available and the loop is FMI 2.0
        Co-Simulation with Real variables only); else a Python loop over each instance's stepper.
    """

    def __init__(self, instances: Sequence[Instance], inputs: Sequence[Variable], outputs: Sequence[Variable],
                 compiled: bool | None = None):
        self.instances = list(instances)
        n = len(self.instances)
        self.n = n
        self.n_in, self.n_out = len(inputs), len(outputs)
        text = any(v.kind in ("str", "bytes") for v in (*inputs, *outputs))
        dtype = object if text else float
        self.u = np.zeros((n, max(self.n_in, 1)), dtype=dtype)
        self.y = np.zeros((n, max(self.n_out, 1)), dtype=dtype)
        self.status = np.zeros(n, dtype=np.intc)
        self.active = np.ones(n, dtype=np.intc)
        self.terminated = np.full(n, np.nan)
        self.failures = 0  # instances whose last step failed
        fast = all(type(inst) is Instance for inst in self.instances) and all(
            v.kind == "float" for v in (*inputs, *outputs))
        helper = _batch_helper() if compiled is not False and fast else None
        if compiled and helper is None:
            raise RuntimeError("the compiled batch helper is not available (no C compiler, or not an FMI 2.0 "
                               "Co-Simulation loop of Real variables)")
        self.compiled = helper is not None
        if helper is not None:
            in_vrs = [v.value_reference for v in inputs]
            out_vrs = [v.value_reference for v in outputs]
            self._in_vr = np.asarray(in_vrs, dtype=np.uintc) if self.n_in else np.zeros(1, np.uintc)
            self._out_vr = np.asarray(out_vrs, dtype=np.uintc) if self.n_out else np.zeros(1, np.uintc)
            lib = self.instances[0]._lib
            self._fns = [ctypes.cast(lib[name], ctypes.c_void_p) for name in ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal")]
            self._comps = (ctypes.c_void_p * n)(*[inst._component for inst in self.instances])
            self._step = helper.pyco_step_batch
            self._get = helper.pyco_get_batch
            for fn in (self._step, self._get):
                fn.restype = ctypes.c_int
            p = ctypes.c_void_p
            self._args = [self._fns[0], self._fns[1], self._fns[2], self._comps, p(self.active.ctypes.data),
                          ctypes.c_int(n), p(self._in_vr.ctypes.data), ctypes.c_size_t(self.n_in),
                          p(self.u.ctypes.data)]
            self._tail = [p(self._out_vr.ctypes.data), ctypes.c_size_t(self.n_out), p(self.y.ctypes.data),
                          p(self.status.ctypes.data)]
            self._t, self._h = ctypes.c_double(), ctypes.c_double()
        else:
            self._steppers = [inst.stepper(list(inputs), list(outputs)) for inst in self.instances]

    def read(self) -> np.ndarray:
        """Outputs of every instance (after initialization)."""
        if self.compiled:
            self._get(self._fns[2], self._comps, ctypes.c_int(self.n), ctypes.c_void_p(self._out_vr.ctypes.data),
                      ctypes.c_size_t(self.n_out), ctypes.c_void_p(self.y.ctypes.data),
                      ctypes.c_void_p(self.status.ctypes.data))
        else:
            for i, s in enumerate(self._steppers):
                try:
                    self.y[i, : self.n_out] = s.read()
                    self.status[i] = 0
                except FMUError as exc:
                    self.status[i] = exc.status
        self._deactivate_failed()
        return self.y

    def write(self) -> None:
        """Set every active instance's inputs from ``self.u`` without stepping (initialization mode)."""
        for i, inst in enumerate(self.instances):
            if self.active[i] and self.n_in:
                if self.compiled:
                    inst.set_real([int(v) for v in self._in_vr[: self.n_in]], self.u[i, : self.n_in].tolist())
                else:
                    self._steppers[i].write(self.u[i, : self.n_in].tolist())

    def step(self, t: float, h: float) -> np.ndarray:
        """Step every active instance with the inputs in ``self.u``; returns ``self.y``."""
        if self.compiled:
            self._t.value, self._h.value = t, h
            self.failures = self._step(*self._args, self._t, self._h, *self._tail)
            if self.failures:
                for i in np.nonzero((self.status == 2) & (self.active != 0))[0]:
                    t_end = self.instances[i].terminated_at()
                    if t_end is not None:
                        self.terminated[i] = t_end
                        self.y[i, : self.n_out] = self.instances[i].get_real([int(v) for v in self._out_vr[: self.n_out]])
                self._deactivate_failed()
        else:
            for i, s in enumerate(self._steppers):
                if self.active[i]:
                    try:
                        self.y[i, : self.n_out] = s.step(t, h, self.u[i, : self.n_in].tolist())
                        self.status[i] = 0
                    except FMUTerminated as exc:
                        self.status[i] = exc.status
                        self.terminated[i] = exc.time
                        try:
                            self.y[i, : self.n_out] = s.read()
                        except FMUError:
                            pass
                    except FMUError as exc:
                        self.status[i] = exc.status
            self.failures = int((self.status > 1).sum())
            self._deactivate_failed()
        return self.y

    def _deactivate_failed(self) -> None:
        self.active[self.status > 1] = 0

    def error(self, i: int) -> FMUError:
        """The error of instance ``i`` (after its status went above Warning), with its FMU's log."""
        if not np.isnan(self.terminated[i]):
            return FMUTerminated("fmi2DoStep", float(self.terminated[i]), self.instances[i].log)
        return FMUError("fmi2SetReal/fmi2DoStep/fmi2GetReal", int(self.status[i]), self.instances[i].log)
