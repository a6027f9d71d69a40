"""Models written from components, arrays and functions: FMUs checked against scipy and rumoca.

Every reference is independent of the exporter: scipy integrating equations typed here by hand
from the physics, and rumoca's own simulator on the same Modelica source.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
rumoca = pytest.importorskip("rumoca")
from pathlib import Path  # noqa: E402

from scipy.integrate import solve_ivp  # noqa: E402

MODELS = Path(__file__).parent / "models"


def _simulate(path, stop, interval, fmi_type="CoSimulation", inputs=None, outputs=None):
    signal = None
    if inputs:
        names = list(inputs)
        signal = np.array([(0.0, *inputs.values()), (stop, *inputs.values())],
                          dtype=[("time", float), *((n, float) for n in names)])
    return fmpy.simulate_fmu(str(path), stop_time=stop, output_interval=interval, fmi_type=fmi_type,
                             input=signal, output=outputs, validate=True)


def _rumoca(file, model, stop, interval):
    m = rumoca.Session().load(str(MODELS / file), model=model)
    return m.simulate((0.0, stop), dt=interval, config=rumoca.SimConfig(rtol=1e-10, atol=1e-12))


# -- the mechanism: two masses, springs, dampers, a wall and a force source, by flanges ------------

def _two_mass_rhs(F):
    c1, d1, c2, d2, s_rel0, m1, m2 = 40.0, 0.8, 25.0, 0.3, 0.05, 1.0, 0.5

    def rhs(t, y):
        x1, v1, x2, v2 = y
        f2 = c2 * (x2 - x1 - s_rel0) + d2 * (v2 - v1)  # force in the second spring/damper pair
        return [v1, (-(c1 * x1 + d1 * v1) + f2) / m1, v2, (-f2 + F) / m2]

    return rhs


@pytest.mark.parametrize("fmi_type", ["CoSimulation", "ModelExchange"])
def test_mechanism_from_components_matches_scipy(built, fmi_type):
    fmu = built("Mechanics.mo", "Mechanics.TwoMass")
    res = _simulate(fmu, 2.0, 0.01, fmi_type, inputs={"F": 1.5}, outputs=["x1", "x2", "f_wall", "b1.v"])
    ref = solve_ivp(_two_mass_rhs(1.5), (0, 2), [0.1, 0.0, 0.2, -0.1], t_eval=res["time"], rtol=1e-12, atol=1e-14)
    x1, v1, x2, _ = ref.y
    scale = np.max(np.abs(x2))
    assert np.max(np.abs(res["x1"] - x1)) < 1e-6 * np.max(np.abs(x1))
    assert np.max(np.abs(res["x2"] - x2)) < 1e-6 * scale
    assert np.max(np.abs(res["b1.v"] - v1)) < 1e-6 * np.max(np.abs(v1))
    f_wall = -(40.0 * x1 + 0.8 * v1)
    assert np.max(np.abs(res["f_wall"] - f_wall)) < 1e-6 * np.max(np.abs(f_wall))


@pytest.mark.parametrize("model, reference, inputs, prefix", [
    ("TwoMass", "TwoMassReference", {"F": 1.5}, "sys."),
    ("LeverMass", "LeverMass", None, ""),
])
def test_mechanism_matches_rumoca_simulation(built, model, reference, inputs, prefix):
    fmu = built("Mechanics.mo", f"Mechanics.{model}")
    res = _simulate(fmu, 2.0, 0.05, inputs=inputs, outputs=["x1", "x2"])
    ref = _rumoca("Mechanics.mo", f"Mechanics.{reference}", 2.0, 0.05)
    for name in ("x1", "x2"):
        theirs = np.interp(res["time"], ref.time, ref[f"{prefix}{name}"])
        assert np.max(np.abs(res[name] - theirs)) < 1e-6 * np.max(np.abs(theirs)), name


# -- heat conduction with array states --------------------------------------------------------------

def _heat_rhs(P, n=5, C=10.0, G=2.0, Ga=0.5, Ta=293.15):
    def rhs(t, T):
        Q = [P] + [G * (T[i - 1] - T[i]) for i in range(1, n)] + [Ga * (T[n - 1] - Ta)]
        return [(Q[i] - Q[i + 1]) / C for i in range(n)]

    return rhs


@pytest.mark.parametrize("fmi_type", ["CoSimulation", "ModelExchange"])
def test_heat_conduction_with_array_states_matches_scipy(built, fmi_type):
    fmu = built("Heat.mo", "Heat")
    names = [f"T[{i}]" for i in range(1, 6)]
    res = _simulate(fmu, 20.0, 0.5, fmi_type, inputs={"P": 4.0}, outputs=[*names, "T_end"])
    ref = solve_ivp(_heat_rhs(4.0), (0, 20), [300, 305, 310, 315, 320], t_eval=res["time"], rtol=1e-12, atol=1e-12)
    for k, name in enumerate(names):
        assert np.max(np.abs(res[name] - ref.y[k]) / ref.y[k]) < 1e-6, name
        # relative to the temperature change too, not only to ~300 K
        assert np.max(np.abs(res[name] - ref.y[k])) < 1e-6 * np.ptp(ref.y[k]), name
    assert np.max(np.abs(res["T_end"] - ref.y[4]) / ref.y[4]) < 1e-6


def test_heat_conduction_matches_rumoca_simulation(built):
    fmu = built("Heat.mo", "Heat")
    res = _simulate(fmu, 20.0, 1.0, inputs={"P": 4.0}, outputs=["T[1]", "T_end"])
    ref = _rumoca("Heat.mo", "HeatReference", 20.0, 1.0)
    for mine, theirs in (("T[1]", "sys.T[1]"), ("T_end", "sys.T_end")):
        other = np.interp(res["time"], ref.time, ref[theirs])
        assert np.max(np.abs(res[mine] - other) / other) < 1e-6, mine


# -- one small model per construct, against rumoca (and by hand where the solution is known) --------

CONSTRUCTS = {
    # model: (variables compared, stop time)
    "Functions": (["x", "p"], 2.0),
    "SmoothIf": (["x", "y"], 2.0),
    "ArrayParams": (["x[1]", "x[2]", "x[3]", "e", "xs[3]"], 2.0),
    "LinearLoop": (["x", "z", "w"], 2.0),
    "Extended": (["x", "u"], 3.0),
}


@pytest.mark.parametrize("model", sorted(CONSTRUCTS))
def test_construct_matches_rumoca_simulation(built, model):
    names, stop = CONSTRUCTS[model]
    fmu = built("Constructs.mo", f"Constructs.{model}")
    res = _simulate(fmu, stop, 0.1, outputs=names)
    ref = _rumoca("Constructs.mo", f"Constructs.{model}", stop, 0.1)
    for name in names:
        theirs = np.interp(res["time"], ref.time, ref[name])
        scale = max(np.max(np.abs(theirs)), 1e-3)
        assert np.max(np.abs(res[name] - theirs)) < 1e-6 * scale, name


def test_function_with_algorithm_matches_hand_solution(built):
    """der(x) = -3*min(x, 0.5) from x = 2: a ramp to 0.5 (t = 1), then exp decay."""
    res = _simulate(built("Constructs.mo", "Constructs.Functions"), 2.0, 0.25, outputs=["x", "p"])
    t = res["time"]
    exact = np.where(t <= 1, 2 - 1.5 * t, 0.5 * np.exp(-3 * (t - 1)))
    assert np.max(np.abs(res["x"] - exact)) < 1e-7
    assert np.max(np.abs(res["p"] - (0.5 * exact**2 - exact + 2))) < 1e-7  # the for-loop function


def test_linear_loop_matches_hand_solution(built):
    """z + w = 1, z - 3w = x  =>  z = (3 + x)/4, so der(x) = -k(3 + x)/4."""
    res = _simulate(built("Constructs.mo", "Constructs.LinearLoop"), 2.0, 0.25, outputs=["x", "z", "w"])
    t = res["time"]
    x = -3 + 4 * np.exp(-0.5 * t)
    assert np.max(np.abs(res["x"] - x)) < 1e-8
    assert np.max(np.abs(res["z"] - (3 + x) / 4)) < 1e-8
    assert np.max(np.abs(res["w"] - (1 - x) / 4)) < 1e-8


def test_array_parameter_matches_matrix_exponential(built):
    from scipy.linalg import expm

    A = np.array([[-1, 0.5, 0], [0, -2, 1], [0.2, 0, -0.5]])
    res = _simulate(built("Constructs.mo", "Constructs.ArrayParams"), 1.0, 0.5, outputs=["x[1]", "x[2]", "x[3]", "xs[2]"])
    x1 = expm(A * 1.0) @ np.array([1.0, 2.0, 3.0])
    got = np.array([res["x[1]"][-1], res["x[2]"][-1], res["x[3]"][-1]])
    assert np.max(np.abs(got - x1)) < 1e-8
    assert res["xs[2]"][-1] == pytest.approx(2 * x1[1], rel=1e-9)


def test_local_types_keep_output_and_input(built):
    """The case pymoca got silently wrong: `output Current i` lost `output`, `input Voltage v` its input."""
    fmu = built("Constructs.mo", "Constructs.RL")
    md = fmpy.read_model_description(str(fmu))
    causality = {v.name: v.causality for v in md.modelVariables}
    assert causality["i"] == "output" and causality["p"] == "output" and causality["v"] == "input"
    res = _simulate(fmu, 1.0, 0.1, inputs={"v": 3.0}, outputs=["i", "p"])
    exact = 3.0 / 2 * (1 - np.exp(-2 * res["time"] / 0.5))
    assert np.max(np.abs(res["i"] - exact)) < 1e-8
    assert np.max(np.abs(res["p"] - 3.0 * exact)) < 1e-7


def test_front_end_is_pymoca_for_the_plants_and_rumoca_beyond(tmp_path):
    """One flat model stays on pymoca (byte-identical FMUs); one pymoca refuses falls to rumoca."""
    from pyco.export import export_fmu

    plants = Path(__file__).parents[2] / "modelica"
    md = fmpy.read_model_description(str(export_fmu(plants / "Pendulum.mo", tmp_path / "P.fmu").path))
    assert "pymoca" in md.generationTool
    flat_loop = tmp_path / "Loop.mo"
    flat_loop.write_text("model Loop\n  Real x(start = 1, fixed = true);\n  Real z;\n  Real w;\nequation\n"
                         "  z + w = 1;\n  z - 3*w = x;\n  der(x) = -2*z;\nend Loop;\n")
    fmu = export_fmu(flat_loop, tmp_path / "Loop.fmu").path
    assert "rumoca" in fmpy.read_model_description(str(fmu)).generationTool
    res = fmpy.simulate_fmu(str(fmu), stop_time=1.0, output_interval=0.5, output=["x"])
    assert res["x"][-1] == pytest.approx(-3 + 4 * math.exp(-0.5), rel=1e-9)


def test_state_start_values_are_settable_or_follow_their_parameters(built):
    """b2.s(start = 0.2) is a literal start: settable. T[i](start = T0) follows the parameter T0."""
    fmu = built("Mechanics.mo", "Mechanics.TwoMass")
    md = {v.name: v for v in fmpy.read_model_description(str(fmu)).modelVariables}
    assert (md["b2.s"].initial, float(md["b2.s"].start)) == ("exact", 0.2)
    res = fmpy.simulate_fmu(str(fmu), stop_time=1.0, output_interval=0.05, start_values={"b2.s": 0.3, "b2.v": 0.0},
                            output=["x2"])
    ref = solve_ivp(_two_mass_rhs(0.0), (0, 1), [0.1, 0.0, 0.3, 0.0], t_eval=res["time"], rtol=1e-12, atol=1e-14)
    assert np.max(np.abs(res["x2"] - ref.y[2])) < 1e-6 * np.max(np.abs(ref.y[2]))

    heat = built("Heat.mo", "Heat")
    md = {v.name: v for v in fmpy.read_model_description(str(heat)).modelVariables}
    assert md["T[1]"].initial == "calculated" and md["T[1]"].start is None
    res = fmpy.simulate_fmu(str(heat), stop_time=0.0, output_interval=1.0, start_values={"T0[1]": 350.0},
                            output=["T[1]"])
    assert res["T[1]"][0] == 350.0


@pytest.mark.parametrize("fmi_type", ["CoSimulation", "ModelExchange"])
def test_lever_gives_a_linear_loop_in_the_accelerations_solved_exactly(built, fmi_type):
    """Two masses behind an ideal lever (ratio 2): one degree of freedom, mass m1 + r^2 m2.

    The second mass's position and velocity are demoted from states (the lever fixes them), and
    the accelerations and lever forces form a linear algebraic loop solved at each evaluation.
    """
    fmu = built("Mechanics.mo", "Mechanics.LeverMass")
    res = _simulate(fmu, 2.0, 0.02, fmi_type, outputs=["x1", "x2"])
    M, c, dr2 = 1 + 4 * 0.5, 40.0, 4 * 0.4
    ref = solve_ivp(lambda t, y: [y[1], (-c * y[0] - dr2 * y[1]) / M], (0, 2), [0.1, 0.0], t_eval=res["time"],
                    rtol=1e-12, atol=1e-14)
    assert np.max(np.abs(res["x1"] - ref.y[0])) < 1e-6 * np.max(np.abs(ref.y[0]))
    assert np.max(np.abs(res["x2"] - 2 * ref.y[0])) < 1e-6 * np.max(np.abs(2 * ref.y[0]))
    md = {v.name: v for v in fmpy.read_model_description(str(fmu)).modelVariables}
    assert "der(b2.v)" not in md and "der(b1.v)" in md  # b2 is no longer a state


def test_a_flat_model_beyond_pymoca_is_built_by_the_rumoca_route(tmp_path):
    """atan2() and sum() of an array literal in a flat file: pymoca raised its own 'Unknown function'
    (or a KeyError) and the export was refused; rumoca reads it, so its route builds it."""
    import math

    from pyco import Master, Plant, RunSettings
    from pyco.export import export_fmu

    path = tmp_path / "B.mo"
    path.write_text("model B\n  Real x(start = 1, fixed = true);\n  output Real y;\n  output Real z;\nequation\n"
                    "  der(x) = -x;\n  y = atan2(x, 1);\n  z = sum({x, 1});\nend B;\n")
    fmu = export_fmu(path, tmp_path / "B.fmu").path
    with Plant(fmu) as plant:
        res = Master(plant, []).run(RunSettings(stop_time=1.0, step=0.1))
    assert res.ok, res.message
    t = res.data["time"].to_numpy()
    np.testing.assert_allclose(res.data["y"], np.arctan2(np.exp(-t), 1.0), rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(res.data["z"], np.exp(-t) + 1.0, rtol=1e-7)
    assert math.isclose(res.data["y"].iloc[0], math.pi / 4)
