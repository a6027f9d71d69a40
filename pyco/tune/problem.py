"""A study as an optimisation problem: design values -> closed-loop run -> tracking measures.

:class:`TuneScenario` is the study's closed loop as :class:`pyco.optim.ControllerProblem` wants it
(``spec(values, tag) -> RunSpec``); its ``reduce`` computes :func:`pyco.metrics.tracking_metrics`
where the run happens, so workers ship back a few numbers, not time series. Design variables
searched in log10 (LQR weights) are decoded here: the optimiser sees ``log10(w)``, the controller
and every output file see ``w``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import partial
from typing import Mapping

import numpy as np

from ..master import RunSettings
from ..metrics import TrackingMetrics, tracking_metrics
from ..optim import ControllerProblem
from ..result import Result
from ..runners import Runner, RunSpec
from ..blocks import Constant
from .controllers import ControllerDesign, make_design
from .study import Study

__all__ = ["TuneScenario", "make_scenario", "make_problem", "summarise", "decode_rows"]


@dataclass(frozen=True)
class _Signals:
    reference: str
    measured: str
    actuated: str
    final: float
    step: float
    at: float


def summarise(result: Result, signals: _Signals) -> TrackingMetrics:
    """The tracking measures of one run (a failed run: penalties, counted as failed).

    Parameters
    ----------
    result:
        The run.
    signals:
        Which recorded columns are the reference, the output and the control, and the step.
    """
    d = result.data
    stop = float(result.stop_time)
    if not result.ok or len(d) == 0:
        return tracking_metrics([], [], [], [], status=result.status.value if not result.ok else "no_data",
                                stop_time=stop, message=result.message)
    return tracking_metrics(d["time"].to_numpy(), d[signals.reference].to_numpy(), d[signals.measured].to_numpy(),
                            d[signals.actuated].to_numpy(), status="ok", stop_time=stop, final=signals.final,
                            step=signals.step, at=signals.at)


@dataclass(frozen=True)
class TuneScenario:
    """The closed loop of a study, without the design values.

    Parameters
    ----------
    plant:
        Path of the plant FMU (roles from the TOML beside it).
    design:
        How to build the blocks of one design.
    settings:
        Run settings (horizon, step, parameters, bound, limits).
    variables:
        Names of the design variables, in decision-vector order.
    log:
        Which of them are searched in log10.
    signals:
        The recorded columns the measures are computed from.
    interface:
        The plant FMU's interface (``"cs"``, ``"me"`` or ``None``, see :class:`pyco.fmi.FMU`).
    """

    plant: str
    design: ControllerDesign
    settings: RunSettings
    variables: tuple[str, ...]
    log: tuple[bool, ...]
    signals: _Signals
    interface: str | None = None

    def decode(self, values: Mapping[str, float]) -> dict[str, float]:
        """Design values as the controller takes them (``10**x`` for log-scaled variables)."""
        return {n: (10.0 ** float(values[n]) if lg else float(values[n])) for n, lg in zip(self.variables, self.log)}

    def spec(self, values: Mapping[str, float], tag=None, keep_data: bool = False) -> RunSpec:
        """The run of one design; ``values`` as in the decision vector (log10 where searched so)."""
        return RunSpec(self.plant, self.design.blocks(self.decode(values)), self.settings, tag=tag,
                       reduce=partial(summarise, signals=self.signals), keep_data=keep_data, interface=self.interface)

    def run_spec(self, values: Mapping[str, float], tag=None, keep_data: bool = True) -> RunSpec:
        """The run of one design given as the controller takes it (no log10)."""
        return RunSpec(self.plant, self.design.blocks(values), self.settings, tag=tag,
                       reduce=partial(summarise, signals=self.signals), keep_data=keep_data, interface=self.interface)

    def open_loop_spec(self, value: float = 0.0, tag="open loop") -> RunSpec:
        """The plant without controller: the actuated input held at ``value``, the reference recorded."""
        return RunSpec(self.plant, [self.design.source(), Constant(self.design.actuate, value)], self.settings, tag=tag,
                       reduce=partial(summarise, signals=self.signals), keep_data=True, interface=self.interface)


def make_scenario(study: Study) -> TuneScenario:
    """The :class:`TuneScenario` of a checked study (``lqr``: the plant is linearised here)."""
    from ..plant import Plant

    with Plant(study.plant.fmu, interface=study.plant.interface) as plant:
        design = make_design(study, plant)
    s, ref = study.scenario, study.scenario.reference
    settings = RunSettings(stop_time=s.stop_time, step=s.step, parameters=dict(study.plant.parameters),
                           initial_state=dict(s.initial_state), bound=s.bound, wall_clock_limit=s.wall_clock_limit,
                           tolerance=s.tolerance)
    signals = _Signals(reference=design.reference, measured=ref.output, actuated=design.actuate, final=ref.value,
                       step=ref.step_size, at=ref.at if ref.kind == "step" else 0.0)
    return TuneScenario(plant=str(study.plant.fmu), design=design, settings=settings,
                        variables=study.variable_names, log=tuple(v.log for v in study.variables), signals=signals,
                        interface=study.plant.interface)


def make_problem(study: Study, runner: Runner | None = None,
                 scenario: TuneScenario | None = None) -> ControllerProblem:
    """The study's :class:`~pyco.optim.ControllerProblem` (bounds in log10 for log-scaled variables).

    Parameters
    ----------
    study:
        A checked study.
    runner:
        Where the runs happen.
    scenario:
        The study's closed loop, if already made.
    """
    scenario = scenario or make_scenario(study)
    lo = [math.log10(v.lower) if v.log else v.lower for v in study.variables]
    hi = [math.log10(v.upper) if v.log else v.upper for v in study.variables]
    return ControllerProblem(scenario, study.variable_names, lo, hi, study.objectives, runner=runner)


def decode_rows(scenario: TuneScenario, X: np.ndarray) -> list[dict[str, float]]:
    """Decision vectors as design values (``10**x`` where log-scaled)."""
    return [scenario.decode(dict(zip(scenario.variables, map(float, x)))) for x in np.atleast_2d(X)]
