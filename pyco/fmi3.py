"""FMI 3.0 Co-Simulation through fmpy's ``FMU3Slave``, with the API of :class:`pyco.fmi.Instance`.

FMI 3.0 differs from 2.0 where the master sees it in three places, all absorbed here:

* the experiment (start, stop, tolerance) is passed to ``fmi3EnterInitializationMode``, not set
  up before; :meth:`Instance3.setup_experiment` keeps it until then;
* the types are finer (Float32/64, Int8..UInt64, Binary) and an Enumeration is an Int64;
* ``fmi3DoStep`` reports the FMU ending the simulation with ``terminateSimulation`` (and, with
  early return, where it stopped): :class:`pyco.fmi.FMUTerminated`.

Event mode and early return are not requested, so an FMU handles its events inside ``doStep``,
as fmpy's own ``simulate_fmu`` runs it by default. Arrays and clocks are refused when the FMU is
opened (:class:`pyco.fmi.FMU`).
"""

from __future__ import annotations

import ctypes
from collections import deque
from typing import Sequence

from fmpy.fmi3 import FMU3Slave

from .fmi import FMU, FMICalls, FMUError, FMUTerminated, TypedStepper
from .variables import Variable, VariableValueError

__all__ = ["Instance3", "fmi3_get_values", "fmi3_set_values"]

# fmpy method suffix per FMI 3.0 type (Enumeration values travel as Int64)
_METHOD = {"Float64": "Float64", "Float32": "Float32", "Int8": "Int8", "UInt8": "UInt8", "Int16": "Int16",
           "UInt16": "UInt16", "Int32": "Int32", "UInt32": "UInt32", "Int64": "Int64", "UInt64": "UInt64",
           "Enumeration": "Int64", "Boolean": "Boolean", "String": "String", "Binary": "Binary"}


def _groups(variables: Sequence[Variable]) -> dict[str, list[int]]:
    groups: dict[str, list[int]] = {}
    for i, v in enumerate(variables):
        if v.type not in _METHOD:
            raise VariableValueError(f"{v.name}: pyco cannot read or write FMI 3.0 {v.type} variables")
        groups.setdefault(_METHOD[v.type], []).append(i)
    return groups


def fmi3_set_values(owner, fmu3, variables: Sequence[Variable], values: Sequence) -> None:
    """Typed FMI 3.0 writes through fmpy's ``fmu3`` (a slave or a model), one call per type present."""
    for method, idx in _groups(variables).items():
        vals = [values[i] for i in idx]
        if method.startswith("Float"):
            vals = [float(v) for v in vals]
        elif method == "Boolean":
            vals = [bool(v) for v in vals]
        elif method not in ("String", "Binary"):
            vals = [int(v) for v in vals]
        owner._call(f"fmi3Set{method}", getattr(fmu3, f"set{method}"), [variables[i].value_reference for i in idx], vals)


def fmi3_get_values(owner, fmu3, variables: Sequence[Variable]) -> list:
    """Typed FMI 3.0 reads through fmpy's ``fmu3``, values in the order asked."""
    out: list = [None] * len(variables)
    for method, idx in _groups(variables).items():
        vals = owner._call(f"fmi3Get{method}", getattr(fmu3, f"get{method}"), [variables[i].value_reference for i in idx])
        for i, v in zip(idx, vals):
            out[i] = bool(v) if method == "Boolean" else v
    return out


class Instance3(FMICalls):
    """One instantiated FMI 3.0 co-simulation FMU; the methods of :class:`pyco.fmi.Instance`."""

    def __init__(self, fmu: FMU, name: str = "pyco"):
        self.fmu = fmu
        self.log: deque[str] = deque(maxlen=200)
        self._slave = FMU3Slave(guid=fmu.guid, unzipDirectory=str(fmu.unzip_dir),
                                modelIdentifier=fmu.model_identifier, instanceName=name)
        self._experiment: tuple[float, float | None, float | None] = (0.0, None, None)
        try:
            self._slave.instantiate(logMessage=self._on_log)
        except Exception as exc:
            raise FMUError("fmi3InstantiateCoSimulation", 3, self.log) from exc
        self._component = self._slave.component
        self._lib = self._slave.dll
        self._do_step = self._lib["fmi3DoStep"]
        self._do_step.restype = ctypes.c_int
        self._flags = [ctypes.c_bool() for _ in range(3)]
        self._last = ctypes.c_double()

    def _on_log(self, env, status, category, message):
        self._log(status, category, message)

    def setup_experiment(self, start_time: float = 0.0, tolerance: float | None = None,
                         stop_time: float | None = None) -> None:
        self._experiment = (start_time, tolerance, stop_time)

    def enter_initialization_mode(self) -> None:
        start, tol, stop = self._experiment
        self._call("fmi3EnterInitializationMode", self._slave.enterInitializationMode, tol, start, stop)

    def exit_initialization_mode(self) -> None:
        self._call("fmi3ExitInitializationMode", self._slave.exitInitializationMode)

    def reset(self) -> None:
        self.log.clear()
        self._call("fmi3Reset", self._slave.reset)

    def set_real(self, vrs: Sequence[int], values: Sequence[float]) -> None:
        self._call("fmi3SetFloat64", self._slave.setFloat64, list(vrs), [float(v) for v in values])

    def get_real(self, vrs: Sequence[int]) -> list[float]:
        return self._call("fmi3GetFloat64", self._slave.getFloat64, list(vrs))

    def set_values(self, variables: Sequence[Variable], values: Sequence) -> None:
        fmi3_set_values(self, self._slave, variables, values)

    def get_values(self, variables: Sequence[Variable]) -> list:
        return fmi3_get_values(self, self._slave, variables)

    def do_step(self, t: float, h: float) -> None:
        """One communication step; raises :class:`FMUTerminated` when the FMU ends the simulation."""
        event, terminate, early = self._flags
        status = self._do_step(ctypes.c_void_p(self._component), ctypes.c_double(t), ctypes.c_double(h),
                               ctypes.c_bool(True), ctypes.byref(event), ctypes.byref(terminate),
                               ctypes.byref(early), ctypes.byref(self._last))
        if terminate.value and status <= 2:
            reached = self._last.value if early.value else t + h
            raise FMUTerminated("fmi3DoStep returned terminateSimulation", reached, self.log)
        if status > 1:
            raise FMUError("fmi3DoStep", status, self.log)

    def terminated_at(self) -> float | None:
        return None  # fmi3DoStep says so itself (do_step raises FMUTerminated)

    def get_state(self):
        return self._call("fmi3GetFMUState", self._slave.getFMUState)

    def set_state(self, state) -> None:
        self._call("fmi3SetFMUState", self._slave.setFMUState, state)

    def free_state(self, state) -> None:
        self._call("fmi3FreeFMUState", self._slave.freeFMUState, state)

    def stepper(self, inputs: Sequence[Variable], outputs: Sequence[Variable]) -> TypedStepper:
        return TypedStepper(self, inputs, outputs)

    def terminate(self) -> None:
        self._call("fmi3Terminate", self._slave.terminate)

    def free(self) -> None:
        if self._slave is not None:
            self._slave.freeInstance()
            self._slave = None
