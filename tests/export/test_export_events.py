"""Events in exported FMUs: when/reinit/pre, if-expressions with state events, time events.

Co-Simulation locates events inside fmi2DoStep; Model Exchange gives fmpy's solver event
indicators.  References: the closed-form solution, and rumoca's own simulation of the source.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
rumoca = pytest.importorskip("rumoca")

MODELS = Path(__file__).parent / "models"
G, E = 9.81, 0.8


def _ball(t: float) -> tuple[float, float]:
    """Height and velocity of the ball dropped from 1 m, typed from the physics."""
    t_hit = math.sqrt(2 / G)
    if t < t_hit:
        return 1 - 0.5 * G * t * t, -G * t
    start, up = t_hit, E * G * t_hit
    while t >= start + 2 * up / G:
        start, up = start + 2 * up / G, E * up
    s = t - start
    return up * s - 0.5 * G * s * s, up - G * s


def _bounce_times(n: int) -> list[float]:
    t, up, out = math.sqrt(2 / G), E * G * math.sqrt(2 / G), []
    for _ in range(n):
        out.append(t)
        t, up = t + 2 * up / G, E * up
    return out


def _on_grid(res, interval):
    """Rows on the output grid (Model Exchange adds rows before and after each event)."""
    k = np.round(res["time"] / interval)
    keep = np.abs(res["time"] - k * interval) < 1e-9
    _, first = np.unique(k[keep], return_index=True)
    return res[np.flatnonzero(keep)[first]]


@pytest.mark.parametrize("fmi_type", ["CoSimulation", "ModelExchange"])
def test_bouncing_ball_bounces_at_the_right_time(built, fmi_type):
    fmu = built("Events.mo", "Events.BouncingBall")
    res = fmpy.simulate_fmu(str(fmu), stop_time=3.0, output_interval=0.01, fmi_type=fmi_type, validate=True)
    grid = _on_grid(res, 0.01)
    exact = np.array([_ball(t) for t in grid["time"]])
    assert np.max(np.abs(grid["h"] - exact[:, 0])) < 1e-8
    assert np.max(np.abs(grid["v"] - exact[:, 1])) < 1e-7
    # the velocity changes sign exactly at the bounces (CS: within one 1 ms communication step)
    if fmi_type == "CoSimulation":
        fine = fmpy.simulate_fmu(str(fmu), stop_time=2.0, output_interval=1e-3, output=["v"])
        ups = fine["time"][1:][(fine["v"][1:] > 0) & (fine["v"][:-1] < 0)]
        hits = [t for t in _bounce_times(4) if t < 2.0]
        assert len(ups) == len(hits)
        assert np.all((ups >= np.array(hits)) & (ups - np.array(hits) < 1e-3 + 1e-12))


def test_event_model_has_event_indicators(built):
    md = fmpy.read_model_description(str(built("Events.mo", "Events.BouncingBall")))
    assert md.numberOfEventIndicators == 1
    variables = {v.name: v for v in md.modelVariables}
    assert (variables["h"].unit, float(variables["h"].min)) == ("m", -1e-6)
    assert (float(variables["e"].min), float(variables["e"].max)) == (0.0, 1.0)


def _switched(t: float) -> float:
    """x' = -x until x = 0.5 (t = ln 2), then x' = -2x, plus 1 from t = 1.2 (stays below 0.5)."""
    ts = math.log(2)
    if t < ts:
        return math.exp(-t)
    if t < 1.2:
        return 0.5 * math.exp(-2 * (t - ts))
    x12 = 0.5 * math.exp(-2 * (1.2 - ts))
    return 0.5 + (x12 - 0.5) * math.exp(-2 * (t - 1.2))


@pytest.mark.parametrize("fmi_type", ["CoSimulation", "ModelExchange"])
def test_state_and_time_events_in_if_expressions(built, fmi_type):
    fmu = built("Events.mo", "Events.Switched")
    res = _on_grid(fmpy.simulate_fmu(str(fmu), stop_time=3.0, output_interval=0.05, fmi_type=fmi_type,
                                     validate=True), 0.05)
    exact = np.array([_switched(t) for t in res["time"]])
    assert np.max(np.abs(res["x"] - exact)) < 1e-8
    assert np.all(res["y"] == (res["time"] < math.log(2)))


@pytest.mark.parametrize("model, name", [("Events.BouncingBall", "h"), ("Events.Switched", "x")])
def test_events_match_rumoca_simulation(built, model, name):
    fmu = built("Events.mo", model)
    mine = _on_grid(fmpy.simulate_fmu(str(fmu), stop_time=3.0, output_interval=0.1), 0.1)
    ref = rumoca.Session().load(str(MODELS / "Events.mo"), model=model).simulate(
        (0.0, 3.0), dt=0.1, config=rumoca.SimConfig(rtol=1e-10, atol=1e-12))
    theirs = _on_grid(np.rec.fromarrays([np.asarray(ref.time), np.asarray(ref[name])], names=["time", name]), 0.1)
    assert np.array_equal(np.round(theirs["time"], 9), np.round(mine["time"], 9))
    assert np.max(np.abs(mine[name] - theirs[name])) < 1e-6


def test_chattering_fails_with_a_reason_instead_of_hanging(built, capfd):
    from fmpy.fmi1 import FMICallException

    fmu = built("Events.mo", "Events.Chattering")
    with pytest.raises(FMICallException):
        fmpy.simulate_fmu(str(fmu), stop_time=2.0, output_interval=0.1)
    assert "events accumulate" in capfd.readouterr().out


def _switched_on(t: float, T: float) -> float:
    """x' = -x + (t > T), x(0) = 1, typed from the solution."""
    return math.exp(-t) if t <= T else 1 + (math.exp(-T) - 1) * math.exp(-(t - T))


@pytest.mark.parametrize("model, T", [("Events.TimeSwitch", 1.2), ("Events.TimeSwitchEquation", 0.3)])
@pytest.mark.parametrize("interface", ["cs", "me"])
@pytest.mark.parametrize("step", [0.5, 0.05])
def test_a_relation_on_time_switches_on_both_interfaces(built, model, T, interface, step):
    """Model Exchange's root finder lands on t = T itself, where the indicator is exactly 0: the
    relation took g > 0 = false there and kept it, with no sign change left to find (x(2) came out
    e^-2, exit 0). Through pyco's master, on coarse and fine grids, against the solution."""
    from pyco import Master, Plant, RunSettings

    with Plant(built("Events.mo", model), interface=interface) as plant:
        res = Master(plant, []).run(RunSettings(stop_time=2.0, step=step, record=["x"]))
    assert res.ok, res.message
    exact = np.array([_switched_on(t, T) for t in res.data["time"]])
    assert np.max(np.abs(res.data["x"].to_numpy() - exact)) < 1e-6


def test_fmpys_own_model_exchange_run_switches_too(built):
    res = fmpy.simulate_fmu(str(built("Events.mo", "Events.TimeSwitch")), stop_time=2.0, output_interval=0.5,
                            fmi_type="ModelExchange")
    assert abs(res["x"][-1] - _switched_on(2.0, 1.2)) < 1e-6


@pytest.mark.parametrize("interface", ["cs", "me"])
@pytest.mark.parametrize("model, name, exact", [
    ("Events.Tank", "level", lambda t: np.minimum(t, 1.0)),  # full at t = 1, held there
    ("Events.Ramp", "x", lambda t: np.maximum(t - 1.0, 0.0)),  # w leaves 0 at t = 1 without a sign change
])
def test_an_indicator_that_stays_or_leaves_zero(built, model, name, exact, interface):
    """The Tank's indicator is still 0 a moment after the event (the relation must stay as it is, not
    flip back and forth until 'chatters'); the Ramp's sits at 0 and then leaves it to the other side
    of its relation (reported just on the relation's side, so the root finder sees the change)."""
    from pyco import Master, Plant, RunSettings

    with Plant(built("Events.mo", model), interface=interface) as plant:
        res = Master(plant, []).run(RunSettings(stop_time=3.0, step=0.5, record=[name]))
    assert res.ok, res.message
    assert np.max(np.abs(res.data[name].to_numpy() - exact(res.data["time"].to_numpy()))) < 1e-6


def test_chattering_in_model_exchange_fails_with_a_reason_instead_of_hanging(built):
    from pyco import Master, Plant, RunSettings, Status

    with Plant(built("Events.mo", "Events.Chattering"), interface="me") as plant:
        res = Master(plant, []).run(RunSettings(stop_time=2.0, step=0.1))
    assert res.status is Status.FMU_ERROR and "the model chatters (events accumulate)" in res.message
    assert abs(res.stop_time - 1.0) < 1e-6
