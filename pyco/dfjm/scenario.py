"""One closed-loop scenario of the DFJM studies: plant, controller by name, disturbance, horizon.

A :class:`Scenario` turns a controller's design values into a :class:`~pyco.runners.RunSpec`
whose ``reduce`` computes :func:`~pyco.dfjm.metrics.metrics` where the run happens, which is all an
optimiser needs to see.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

from ..blocks import Block, Schedule, SineBurst
from ..master import RunSettings
from ..runners import RunSpec
from .arsmc import DESIGN_VARIABLES, ARSMCController
from .fbl import FBLController
from .metrics import METRIC_SIGNALS, metrics
from .model import parse_model

__all__ = ["CONTROLLERS", "DEFAULT_PLANT", "Scenario", "make_controller", "controller_variables"]

CONTROLLERS = ("fbl", "arsmc-fbl", "none")
DEFAULT_PLANT = Path(__file__).resolve().parents[2] / "fmus" / "DFJM.fmu"
_FBL_VARS = ("k1", "k2", "k3", "k4")


def controller_variables(name: str) -> tuple[str, ...]:
    """The design variables of a controller, in the paper's order."""
    return {"fbl": _FBL_VARS, "arsmc-fbl": DESIGN_VARIABLES, "none": ()}[name]


def make_controller(name: str, values: Mapping[str, float], reading: str = "errata",
                    model: Mapping[str, float] | None = None, measured: Sequence[str] = (),
                    phi_min: float = 1e-9) -> list[Block]:
    """The blocks of a controller by name (``none``: no block, the plant keeps u = 0).

    ``model`` changes what the controller believes (Table 1's primary parameters by name, nominal
    otherwise), ``measured`` names the constants it reads from the plant instead, ``phi_min`` is
    ARSMC-FBL's floor of the boundary layer.
    """
    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}; choose one of {', '.join(CONTROLLERS)}")
    needed = controller_variables(name)
    missing = [v for v in needed if v not in values]
    extra = [v for v in values if v not in needed]
    if missing or extra:
        raise ValueError(f"controller {name} takes {', '.join(needed) or 'no variables'}; "
                         + (f"missing {missing}" if missing else "") + (f" unknown {extra}" if extra else ""))
    both = [n for n in measured if n in (model or {})]
    if both:  # the controller reads the measured value; the model's would be ignored without a word
        raise ValueError(f"{both[0]} is both measured and in the controller's model: the measured value is what it "
                         f"uses, so model {both[0]}={model[both[0]]} would be ignored: drop one")
    for primary in ("K_s", "J_l"):
        if primary in measured and "N1" not in measured:
            # N1 = -K_s (J_eq + J_l) / (J_eq J_l) would stay the nominal model's while K_s or J_l is
            # the plant's: a belief no plant has (and worse than measuring neither)
            raise ValueError(f"measuring {primary} without N1: the controller's N1 = -K_s (J_eq + J_l) / (J_eq J_l) "
                             f"would stay the model's: measure N1 too ({', '.join((*measured, 'N1'))})")
    belief = parse_model(model)
    if name == "fbl":
        return [FBLController(*(values[k] for k in _FBL_VARS), model=belief, measured=measured)]
    if name == "arsmc-fbl":
        return [ARSMCController.from_vector([values[k] for k in DESIGN_VARIABLES], reading=reading, model=belief,
                                            measured=measured, phi_min=phi_min)]
    return []


@dataclass(frozen=True)
class Scenario:
    """Everything about a run except the controller's design values.

    Parameters
    ----------
    controller:
        ``fbl``, ``arsmc-fbl`` or ``none``.
    plant:
        The plant FMU (roles from its TOML).
    stop_time, step:
        Horizon and communication step (the paper: 15 s; 1 ms here, see the README).
    disturbance:
        ``None`` or ``"eq75"`` (the push on the link at 8 s).
    parameters:
        The plant's true parameters set before the run (e.g. ``{"m": 0.41}``); the controller does
        not see them unless it measures them.
    schedule:
        Piecewise-constant plant parameters during the run, as :class:`~pyco.blocks.Schedule` takes.
    reading:
        The ARSMC reading (see :mod:`pyco.dfjm.arsmc`).
    bound:
        Plant outputs beyond this stop the run as diverged.
    model:
        What the controller believes (Table 1's primary parameters by name; the rest nominal).
    measured:
        Plant constants the controller reads from the plant each step instead of its model
        (``("m", "h")``: the paper's assumption that m and h are measured).
    phi_min:
        ARSMC-FBL's floor of the boundary-layer width.
    """

    controller: str = "arsmc-fbl"
    plant: str = str(DEFAULT_PLANT)
    stop_time: float = 15.0
    step: float = 1e-3
    disturbance: str | None = None
    parameters: Mapping[str, float] = field(default_factory=dict)
    schedule: Mapping[str, Sequence[tuple[float, float]]] | None = None
    reading: str = "errata"
    bound: float = 100.0
    wall_clock_limit: float | None = 120.0
    model: Mapping[str, float] = field(default_factory=dict)
    measured: tuple[str, ...] = ()
    phi_min: float = 1e-9

    def blocks(self, values: Mapping[str, float]) -> list[Block]:
        blocks = make_controller(self.controller, values, self.reading, self.model, self.measured, self.phi_min)
        if self.disturbance == "eq75":
            blocks.append(SineBurst("d"))
        elif self.disturbance is not None:
            raise ValueError(f"unknown disturbance {self.disturbance!r}; the one defined is 'eq75'")
        if self.schedule:
            blocks.append(Schedule(self.schedule))
        return blocks

    def settings(self, record: Sequence[str] | None = None) -> RunSettings:
        return RunSettings(stop_time=self.stop_time, step=self.step, parameters=dict(self.parameters), bound=self.bound,
                           record=record, wall_clock_limit=self.wall_clock_limit)

    def spec(self, values: Mapping[str, float], tag=None, keep_data: bool = False) -> RunSpec:
        """A run specification whose result carries :class:`~pyco.dfjm.metrics.Metrics` as its summary.

        Without ``keep_data`` only the signals the metrics read are recorded (the same values:
        recording does not change a run), which spares the batch a third of its time per step.
        """
        blocks = self.blocks(values)
        record = None
        if not keep_data:
            made = {o for b in blocks for o in b.outputs}
            record = [*METRIC_SIGNALS[:2], *(s for s in METRIC_SIGNALS[2:] if s in made)]
        return RunSpec(self.plant, blocks, self.settings(record), tag=tag, reduce=metrics, keep_data=keep_data)
