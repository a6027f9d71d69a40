"""``pyco evaluate``: the DFJM closed loop with a controller by name, and its metrics.

Plugged into the ``pyco`` command through the ``pyco.commands`` entry point (pyproject.toml), so
the generic CLI never imports the case.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from ..cli import pairs
from .arsmc import READINGS

__all__ = ["register"]


# signals the metrics read (pyco.dfjm.metrics): a plant without them cannot be evaluated
METRIC_SIGNALS = ("theta", "alpha")


def _cmd_evaluate(args) -> int:
    import json

    from ..runners import PlantCache, execute
    from .scenario import DEFAULT_PLANT, Scenario, controller_variables

    values = pairs(args.set, "--set")
    _finite("--set", values)
    if not (math.isfinite(args.phi_min) and args.phi_min > 0):
        raise ValueError(f"--phi-min must be a positive finite number, got {args.phi_min}")
    if args.controller != "arsmc-fbl" and (args.reading is not None or isinstance(args.phi_min, _PhiMin)):
        raise ValueError(f"--reading and --phi-min apply to --controller arsmc-fbl, not {args.controller}")
    if args.disturbance == "eq75" and args.stop_time <= 8.0 + args.step:  # its first nonzero value acts from 8 + step
        raise ValueError(f"--disturbance eq75 pushes at t = 8 s: a run to --stop-time {args.stop_time:g} never sees it")
    design = {k: v for k, v in values.items() if k in controller_variables(args.controller)}
    plant_params = {k: v for k, v in values.items() if k not in design}
    model, measured = _model_arguments(args)
    scenario = Scenario(controller=args.controller, plant=str(args.plant or DEFAULT_PLANT), stop_time=args.stop_time,
                        step=args.step, disturbance=args.disturbance, parameters=plant_params,
                        reading=args.reading or "errata",
                        wall_clock_limit=None, model=model, measured=measured, phi_min=args.phi_min)
    try:
        spec = scenario.spec(design, keep_data=True)
    except ArithmeticError as exc:  # lam=1e200: the controller's coefficients overflow
        raise ValueError(f"controller {args.controller} cannot be built from these values: "
                         f"{type(exc).__name__}: {exc}") from None
    cache = PlantCache()
    try:
        plant = cache.get(spec.plant)
        inputs = [k for k in plant_params if plant.variable(k).causality == "input"]  # by role or FMU name
        if inputs:
            # a start value of an input is overwritten by the block driving it, or held through the run
            # with no block to count its effort (f2 = 0): neither is what --set u=3 says
            raise ValueError(f"--set {inputs[0]}: {inputs[0]} is a plant input, which the controller drives (or, with "
                             "--controller none, nothing): evaluate sets parameters only; for an input held at a "
                             f"value use pyco simulate --input {inputs[0]}=...")
        needed = [s for s in METRIC_SIGNALS if s not in plant.roles.outputs]
        if needed:
            raise ValueError(f"{Path(spec.plant).name} has no output {', '.join(map(repr, needed))}, which the DFJM "
                             f"metrics need (its outputs: {', '.join(plant.roles.outputs) or 'none'}): evaluate runs "
                             "the DFJM plant, or a plant with its roles")
        result = execute(spec, cache)
    finally:
        cache.close()
    m = result.summary  # the spec's reduce computed the metrics
    out = {k: getattr(m, k) for k in ("f1", "f2", "f2_volts", "f3", "settling_time_theta", "settling_time_alpha",
                                      "overshoot_theta", "overshoot_alpha", "status")}
    if not result.ok:
        # the optimisers' penalty (1e9) is a ranking device, not a value: a run that did not
        # finish has no f1, f2 or f3 (as the tables show it), only its status and stop time
        out |= {k: None for k in ("f1", "f2", "f2_volts", "f3")}
    out["stop_time"] = result.stop_time
    if result.message:
        out["message"] = result.message
    # a metric that is not a number (a run that did not finish) is null in strict JSON, never NaN, and '-';
    # times are grid points, printed without the float noise of k * h (2.5100000000000002)
    out = {k: None if isinstance(v, float) and not math.isfinite(v) else v for k, v in out.items()}
    out |= {k: float(f"{out[k]:.12g}") for k in ("settling_time_theta", "settling_time_alpha", "stop_time")
            if isinstance(out.get(k), float)}
    if args.json:
        print(json.dumps(out, allow_nan=False))
    else:
        for k, v in out.items():
            print(f"{k:22s} {'-' if v is None else v}")
    return 0 if result.ok else 1


def _finite(flag: str, given: dict[str, float]) -> dict[str, float]:
    """``given`` unless a value is not finite (a NaN gain ran as a 'diverged' run, exit 1: it is the
    input that is wrong)."""
    bad = [k for k, v in given.items() if not math.isfinite(v)]
    if bad:
        raise ValueError(f"{flag} {bad[0]}={given[bad[0]]}: not a finite number")
    return given


def _model_arguments(args) -> tuple[dict[str, float], tuple[str, ...]]:
    """``--model NAME=VALUE`` (what the controller believes) and ``--measured m,h``, checked here so a
    typo is refused in one line instead of silently leaving the model nominal."""
    from .lie import PLANT_PARAMETERS
    from .model import PRIMARY_PARAMETERS

    model = _finite("--model", pairs(args.model, "--model"))
    unknown = [k for k in model if k not in PRIMARY_PARAMETERS]
    if unknown:
        raise ValueError(f"--model {unknown[0]}: not a model parameter; choose from {', '.join(PRIMARY_PARAMETERS)}")
    measured = tuple(n for n in (args.measured or "").split(",") if n)
    bad = [n for n in measured if n not in PLANT_PARAMETERS]
    if bad:
        raise ValueError(f"--measured {bad[0]}: a controller can measure {', '.join(PLANT_PARAMETERS)}")
    if args.controller == "none" and (model or measured):
        raise ValueError("--model and --measured describe a controller; --controller none has none")
    return model, measured


class _PhiMin(float):
    """--phi-min's value, marked as given on the command line (the default is a plain float)."""


def _phi_min(text: str) -> float:
    return _PhiMin(text)


_phi_min.__name__ = "float"  # argparse names the type in its refusal: "invalid float value"


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``evaluate`` to the ``pyco`` command's subparsers ``sub``."""
    ev = sub.add_parser("evaluate", help="run the DFJM closed loop with a controller and print its metrics")
    ev.add_argument("--plant", help="plant FMU with roles (default: fmus/DFJM.fmu)")
    ev.add_argument("--controller", required=True, choices=["fbl", "arsmc-fbl", "none"])
    ev.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="a design variable (k1..k4 lam K0 phi0 gamma1 gamma2) or a parameter of the plant's truth "
                         "(m, h, ...; the controller does not see it)")
    ev.add_argument("--model", action="append", default=[], metavar="NAME=VALUE",
                    help="what the controller believes (Table 1 names: m, h, g, J_l, K_s, B_eq, ...); default nominal")
    ev.add_argument("--measured", metavar="NAMES",
                    help="comma-separated plant constants the controller reads from the plant instead (e.g. m,h)")
    ev.add_argument("--phi-min", type=_phi_min, default=1e-9, help="ARSMC-FBL's floor of the boundary layer phi")
    ev.add_argument("--stop-time", type=float, default=15.0)
    ev.add_argument("--step", type=float, default=1e-3)
    ev.add_argument("--disturbance", choices=["eq75"], help="add the Eq. 75 push on the link at 8 s")
    ev.add_argument("--reading", choices=list(READINGS),
                    help="which reading of the paper's ARSMC equations (default errata; gradient: the sign of phi' "
                         "Eqs. 55-59 give)")
    ev.add_argument("--json", action="store_true", help="print one JSON object")
    ev.set_defaults(func=_cmd_evaluate)
