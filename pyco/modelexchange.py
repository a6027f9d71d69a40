"""Model Exchange FMUs stepped like co-simulation ones: pyco integrates them between communication points.

An ME FMU gives its state derivatives and event indicators; the importer integrates. An
:class:`MEInstance` has the API of :class:`pyco.fmi.Instance` and does, in ``do_step(t, h)``,
what fmpy's own ``simulate_fmu`` does between two output points (the same loop, the same solver,
so both give the same trajectories):

* integrate with SUNDIALS CVode (BDF, fmpy's ``CVodeSolver``, relative tolerance the run's
  ``tolerance``, else the FMU's default experiment's, else 1e-5; at most (stop - start) / 50 per
  internal step) up to ``t + h``;
* stop at **state events** (a root of an event indicator, found by CVode), **time events** (the
  FMU's ``nextEventTime``) and **step events** (``completedIntegratorStep``), and handle each in
  event mode: ``newDiscreteStates`` / ``updateDiscreteStates`` until no new discrete states are
  needed (a bouncing ball's velocity is re-initialised there), then restart the solver;
* a value written between steps (an input, a tunable parameter from a schedule) is an event at
  that communication point: it is applied in event mode, the only mode where FMI allows tunable
  parameters and discrete inputs to change, and the solver restarts (piecewise-constant inputs
  make a corner it must not smooth over).

``terminateSimulation`` from the FMU raises :class:`pyco.fmi.FMUTerminated` at the time reached.

For linearization (:meth:`MEInstance.derivatives`, :meth:`MEInstance.states`) the instance also
exposes the continuous states and their derivatives at the current point.
"""

from __future__ import annotations

import math
from collections import deque
from pathlib import Path
from typing import Sequence

import numpy as np

from .fmi import FMU, FMICalls, FMUError, FMUTerminated, TypedStepper, fmi2_get_values, fmi2_set_values
from .variables import Variable

__all__ = ["MEInstance"]


class _HeldInputs:
    """CVode's input hook: inputs are held between communication points, so nothing to apply."""

    def apply(self, *args, **kwargs) -> None:
        return None

    def nextEvent(self, time: float) -> float:
        return math.inf


MAX_EVENTS = 100_000  # events in one communication step beyond which a model is taken to chatter


def _close(a: float, b: float) -> bool:
    # fmpy's own isclose for event and output times, so both meet the same points
    return abs(a - b) <= 1e-9 * max(abs(a), abs(b), 1.0) or a == b


class MEInstance(FMICalls):
    """One instantiated Model Exchange FMU (FMI 2.0 or 3.0), stepped by integration.

    Parameters
    ----------
    fmu:
        The opened :class:`pyco.fmi.FMU` (with ``interface="me"``).
    name:
        The instance name.
    """

    def __init__(self, fmu: FMU, name: str = "pyco"):
        self.fmu = fmu
        self.log: deque[str] = deque(maxlen=200)
        md = fmu.model_description
        self._v3 = fmu.fmi_version == 3
        self.nx = int(md.numberOfContinuousStates or 0)
        self.nz = int(md.numberOfEventIndicators or 0)
        self._needs_completed = bool(md.modelExchange.needsCompletedIntegratorStep)
        kwargs = dict(guid=fmu.guid, unzipDirectory=str(fmu.unzip_dir), modelIdentifier=fmu.model_identifier,
                      instanceName=name)
        try:
            if self._v3:
                from fmpy.fmi3 import FMU3Model

                self._model = FMU3Model(**kwargs)
                self._model.instantiate(logMessage=self._on_log3)
            else:
                from fmpy.fmi2 import FMU2Model, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

                self._model = FMU2Model(**kwargs)
                self._callbacks = fmi2CallbackFunctions()
                self._callbacks.logger = fmi2CallbackLoggerTYPE(self._on_log2)
                self._model.instantiate(callbacks=self._callbacks)
        except Exception as exc:
            raise FMUError("fmi2Instantiate" if not self._v3 else "fmi3InstantiateModelExchange", 3, self.log) from exc
        self._experiment: tuple[float, float | None, float | None] = (0.0, None, None)
        self._solver = None
        self.time = 0.0
        self._next_event: float | None = None
        self._pending: list = []  # writes made in continuous-time mode, applied in event mode at the next step
        # the value last written to each variable ((kind, value reference) -> value): a write of the same
        # value in continuous-time mode is no input event (a held input restarted CVode every step)
        self._written: dict = {}

    # -- logging and calls -----------------------------------------------------------------------

    def _on_log2(self, env, instance, status, category, message):
        self._log(status, category, message)

    def _on_log3(self, env, status, category, message):
        self._log(status, category, message)

    def _fn(self, name: str) -> str:
        return ("fmi3" if self._v3 else "fmi2") + name

    # -- the life cycle --------------------------------------------------------------------------

    def setup_experiment(self, start_time: float = 0.0, tolerance: float | None = None,
                         stop_time: float | None = None) -> None:
        self._experiment = (float(start_time), tolerance, stop_time)
        if not self._v3:
            # as fmpy's simulateME: the tolerance goes to the solver, not to the FMU
            self._call("fmi2SetupExperiment", self._model.setupExperiment, None, float(start_time), stop_time)

    def enter_initialization_mode(self) -> None:
        start, _, stop = self._experiment
        if self._v3:
            self._call("fmi3EnterInitializationMode", self._model.enterInitializationMode, None, start, stop)
        else:
            self._call("fmi2EnterInitializationMode", self._model.enterInitializationMode)

    def exit_initialization_mode(self) -> None:
        self._call(self._fn("ExitInitializationMode"), self._model.exitInitializationMode)
        self.time = self._experiment[0]
        self._event_iteration(self.time, entering=False)
        self._call(self._fn("EnterContinuousTimeMode"), self._model.enterContinuousTimeMode)
        self._make_solver()
        self._pending = []

    def _make_solver(self) -> None:
        from fmpy.sundials import CVodeSolver

        start, tol, stop = self._experiment
        span = (stop - start) if stop is not None and stop > start else 1.0
        m = self._model
        self._solver = None  # free the old one first (it holds the FMU's callbacks)
        self._solver = CVodeSolver(
            nx=self.nx, nz=self.nz, get_x=m.getContinuousStates, set_x=m.setContinuousStates,
            get_dx=m.getContinuousStateDerivatives if self._v3 else m.getDerivatives, get_z=m.getEventIndicators,
            input=_HeldInputs(), get_nominals=m.getNominalsOfContinuousStates, set_time=m.setTime,
            startTime=self.time, maxStep=span / 50.0, relativeTolerance=self._tolerance(tol))

    def _tolerance(self, tol: float | None) -> float:
        # as fmpy.simulate_fmu: the run's (RunSettings checks it), else the FMU's default
        # experiment's (None where it is not positive and finite: FMU.experiment), else 1e-5
        if tol is not None:
            return float(tol)
        default = self.fmu.experiment().tolerance
        return default if default is not None else 1e-5

    def _event_iteration(self, t: float, entering: bool = True) -> None:
        """Event mode at ``t``: update discrete states until settled; ``FMUTerminated`` if the FMU ends the run."""
        if entering:
            self._call(self._fn("EnterEventMode"), self._model.enterEventMode)
        update = self._model.updateDiscreteStates if self._v3 else self._model.newDiscreteStates
        needed, terminate = True, False
        next_defined, next_time = False, 0.0
        while needed and not terminate:
            needed, terminate, _, _, next_defined, next_time = self._call(self._fn("NewDiscreteStates"), update)
        if terminate:
            raise FMUTerminated(f"{self._fn('NewDiscreteStates')} returned terminateSimulation", t, self.log)
        self._next_event = float(next_time) if next_defined else None

    def reset(self) -> None:
        self.log.clear()
        self._solver = None
        self._pending = []
        self._written = {}
        self._call(self._fn("Reset"), self._model.reset)

    # -- values ----------------------------------------------------------------------------------

    def _unchanged(self, keys: list, values: list) -> bool:
        """Whether every value is the one last written there (floats bit for bit, sign of zero included)."""
        for key, v in zip(keys, values):
            if key not in self._written:
                return False
            w = self._written[key]
            if type(w) is not type(v) or not w == v:  # NaN is never unchanged: written again
                return False
            if isinstance(v, float) and math.copysign(1.0, v) != math.copysign(1.0, w):
                return False
        return True

    def set_real(self, vrs: Sequence[int], values: Sequence[float]) -> None:
        values = [float(v) for v in values]
        keys = [("float", int(r)) for r in vrs]
        if self._solver is not None:  # continuous-time mode: applied in event mode at the next step
            if not self._unchanged(keys, values):
                self._pending.append((self.set_real, list(vrs), values))
                self._written.update(zip(keys, values))  # what the FMU will hold: the last write wins
            return
        self._written.update(zip(keys, values))
        if self._v3:
            self._call("fmi3SetFloat64", self._model.setFloat64, list(vrs), values)
        else:
            self._call("fmi2SetReal", self._model.setReal, list(vrs), values)

    def get_real(self, vrs: Sequence[int]) -> list[float]:
        if self._v3:
            return self._call("fmi3GetFloat64", self._model.getFloat64, list(vrs))
        return self._call("fmi2GetReal", self._model.getReal, list(vrs))

    def set_values(self, variables: Sequence[Variable], values: Sequence) -> None:
        keys = [(v.kind, v.value_reference) for v in variables]
        if self._solver is not None:  # continuous-time mode: applied in event mode at the next step
            if not self._unchanged(keys, list(values)):
                self._pending.append((self.set_values, list(variables), list(values)))
                self._written.update(zip(keys, values))
            return
        self._written.update(zip(keys, values))
        if self._v3:
            from .fmi3 import fmi3_set_values

            fmi3_set_values(self, self._model, variables, values)
        else:
            fmi2_set_values(self, self._model, variables, values)

    def get_values(self, variables: Sequence[Variable]) -> list:
        if self._v3:
            from .fmi3 import fmi3_get_values

            return fmi3_get_values(self, self._model, variables)
        return fmi2_get_values(self, self._model, variables)

    # -- stepping --------------------------------------------------------------------------------

    def do_step(self, t: float, h: float) -> None:
        """Integrate from ``t`` to ``t + h``, handling every event on the way."""
        if self._solver is None:
            raise FMUError(self._fn("DoStep (Model Exchange)"), 3, ["the instance is not initialized"])
        target = t + h
        time = self.time
        if self._pending:
            # values written at this communication point: an input event, as fmpy handles one (and
            # the only mode where tunable parameters and discrete inputs may change)
            self._call(self._fn("EnterEventMode"), self._model.enterEventMode)
            pending, self._pending = self._pending, []
            solver, self._solver = self._solver, None  # so the writes go to the FMU now
            try:
                for write, refs, values in pending:
                    write(refs, values)
            finally:
                self._solver = solver
            self._event_iteration(time, entering=False)
            self._call(self._fn("EnterContinuousTimeMode"), self._model.enterContinuousTimeMode)
            self._solver.reset(time)
        m = self._model
        events = 0
        while time < target and not _close(time, target):
            t_next = target
            time_event = False
            if self._next_event is not None and t_next > self._next_event and not _close(t_next, self._next_event):
                t_next = self._next_event
            if self._next_event is not None and _close(t_next, self._next_event):
                time_event = True
            try:
                state_event, _, time = self._solver.step(time, t_next)
            except RuntimeError as exc:  # CVode failed (stiffness, a non-finite derivative, ...)
                self.time = time
                raise FMUError(f"CVode at t = {time:.6g}", 3, [*self.log, str(exc)]) from exc
            self._call(self._fn("SetTime"), m.setTime, time)
            step_event = False
            if self._needs_completed:
                step_event, terminate = self._call(self._fn("CompletedIntegratorStep"), m.completedIntegratorStep)
                if terminate:
                    self.time = time
                    raise FMUTerminated(f"{self._fn('CompletedIntegratorStep')} returned terminateSimulation",
                                        time, self.log)
            if time_event or state_event or step_event:
                self.time = time
                events += 1
                if events > MAX_EVENTS:  # as pyco's own Co-Simulation FMUs say it (fmu_hybrid.c)
                    raise FMUError(f"event handling at t = {time:.6g}", 3, [*self.log, f"more than {MAX_EVENTS} events in one "
                                   "communication step: the model chatters (events accumulate)"])
                self._event_iteration(time)
                self._call(self._fn("EnterContinuousTimeMode"), m.enterContinuousTimeMode)
                self._solver.reset(time)
        self.time = target

    def terminated_at(self) -> float | None:
        return None

    def stepper(self, inputs: Sequence[Variable], outputs: Sequence[Variable]) -> TypedStepper:
        return TypedStepper(self, inputs, outputs)

    # -- what a linearization needs ----------------------------------------------------------------

    def states(self) -> np.ndarray:
        """The continuous states at the current point."""
        x = np.zeros(self.nx)
        if self.nx:
            self._call(self._fn("GetContinuousStates"), self._model.getContinuousStates,
                       x.ctypes.data_as(_double_p()), self.nx)
        return x

    def set_states(self, x: Sequence[float]) -> None:
        """Overwrite the continuous states (then :meth:`derivatives` gives f(x, u))."""
        arr = np.ascontiguousarray(x, dtype=float)
        self._call(self._fn("SetContinuousStates"), self._model.setContinuousStates,
                   arr.ctypes.data_as(_double_p()), self.nx)

    def set_inputs_now(self, variables: Sequence[Variable], values: Sequence) -> None:
        """Write continuous inputs at once, in continuous-time mode (where FMI allows exactly these).

        For evaluating ``f(x, u)`` and ``g(x, u)`` at a point (linearization); the loop's writes go
        through :meth:`set_values`, which applies them as an event at the next step.
        """
        bad = [v.name for v in variables if v.causality != "input" or v.variability != "continuous"]
        if bad:
            raise ValueError(f"only continuous inputs can be set in continuous-time mode, not {', '.join(bad)}")
        solver, self._solver = self._solver, None
        try:
            self.set_values(variables, values)
        finally:
            self._solver = solver

    def derivatives(self) -> np.ndarray:
        """dx/dt at the current point (states, inputs and time as set)."""
        dx = np.zeros(self.nx)
        if self.nx:
            get = self._model.getContinuousStateDerivatives if self._v3 else self._model.getDerivatives
            self._call(self._fn("GetDerivatives"), get, dx.ctypes.data_as(_double_p()), self.nx)
        return dx

    @property
    def provides_directional_derivatives(self) -> bool:
        """Whether the FMU declares ``fmi2/3GetDirectionalDerivative`` for Model Exchange."""
        if not self._v3:
            return bool(self.fmu.model_description.modelExchange.providesDirectionalDerivative)
        # fmpy does not read FMI 3.0's attribute (named providesDirectionalDerivatives there)
        import xml.etree.ElementTree as ET

        me = ET.parse(Path(self.fmu.unzip_dir) / "modelDescription.xml").getroot().find("ModelExchange")
        return me is not None and me.get("providesDirectionalDerivatives") in ("true", "1")

    def directional_derivative(self, unknowns: Sequence[Variable], knowns: Sequence[Variable],
                               seed: Sequence[float]) -> np.ndarray:
        """The FMU's own ``d unknowns / d knowns . seed`` at the current point (FMI 2.0 and 3.0)."""
        unknown_vrs = [v.value_reference for v in unknowns]
        known_vrs = [v.value_reference for v in knowns]
        return np.array(self._call(self._fn("GetDirectionalDerivative"), self._model.getDirectionalDerivative,
                                   unknown_vrs, known_vrs, [float(d) for d in seed]), dtype=float)

    def state_names(self) -> list[str]:
        """Names of the continuous states, in the FMU's order (each derivative's ``derivative`` state)."""
        md = self.fmu.model_description
        return [d.variable.derivative.name if d.variable.derivative is not None else d.variable.name
                for d in md.derivatives]

    def get_state(self):
        return (self._call(self._fn("GetFMUstate"), self._model.getFMUstate if not self._v3 else self._model.getFMUState),
                self.time)

    def set_state(self, state) -> None:
        s, time = state
        self._call(self._fn("SetFMUstate"), self._model.setFMUstate if not self._v3 else self._model.setFMUState, s)
        self.time = time
        if self._solver is not None:
            self._solver.reset(time)

    def free_state(self, state) -> None:
        self._call(self._fn("FreeFMUstate"), self._model.freeFMUstate if not self._v3 else self._model.freeFMUState,
                   state[0])

    def terminate(self) -> None:
        self._call(self._fn("Terminate"), self._model.terminate)

    def free(self) -> None:
        if self._model is not None:
            self._solver = None
            self._model.freeInstance()
            self._model = None


def _double_p():
    import ctypes

    return ctypes.POINTER(ctypes.c_double)
