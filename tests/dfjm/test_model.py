"""The controller's model is not the plant: each checked against the loop typed in again (scipy)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from pyco import Master, Plant, RunSettings
from pyco.blocks.base import Block
from pyco.dfjm import ARSMCController, FBLController
from pyco.dfjm.lie import PLANT_PARAMETERS
from pyco.dfjm.model import NOMINAL, PlantModel, parse_model
from dfjm.controller_reference import zoh_arsmc, zoh_fbl
from reference import DFJM_PARAMS

STATES = ["theta", "alpha", "theta_dot", "alpha_dot"]
GAINS = dict(k1=81.0, k2=108.0, k3=54.0, k4=12.0)  # (s + 3)^4
POINT_B = dict(k1=315.7167, k2=558.7352, k3=34.8271, k4=13.0941, lam=9.4526, K0=4678.4326, phi0=49.6325,
               gamma1=275.2667, gamma2=42.5641)


class Probe(Block):
    """Copies the plant's parameter roles to signals, so a run records what the FMU computed."""

    inputs = PLANT_PARAMETERS
    outputs = tuple("seen_" + n for n in PLANT_PARAMETERS)
    recorded = outputs  # read by no block: declared for recording (strict wiring)

    def _outputs(self, t, x, u):
        return tuple(u)


def test_nominal_model_is_the_fmus_bit_for_bit(dfjm_fmu):
    """Why nominal numbers do not change: the model's N1..N3 are the FMU's own, not just close."""
    with Plant(dfjm_fmu) as plant:
        row = Master(plant, [Probe()]).run(RunSettings(stop_time=0.002)).data.iloc[0]
    for name in PLANT_PARAMETERS:
        assert NOMINAL.value(name) == row["seen_" + name], name
    for name in ("m", "h", "J_l", "K_s"):
        assert NOMINAL.value(name) == DFJM_PARAMS[name]


def test_unknown_model_parameter_is_refused():
    with pytest.raises(ValueError, match="unknown model parameter"):
        parse_model({"mass": 0.4})
    with pytest.raises(ValueError) as err:
        FBLController(1, 1, 1, 1, measured=("B_eq",))
    assert str(err.value) == f"cannot measure B_eq: a controller measures some of {', '.join(PLANT_PARAMETERS)}"


@pytest.mark.parametrize("plant_m, model_m", [(0.5, 0.403), (0.403, 0.3)], ids=["plant-heavier", "model-lighter"])
def test_fbl_with_a_wrong_model_matches_the_scipy_loop(dfjm_fmu, plant_m, model_m):
    step, n = 1e-3, 1500
    with Plant(dfjm_fmu) as plant:
        res = Master(plant, [FBLController(**GAINS, model=NOMINAL.with_values({"m": model_m}))]).run(
            RunSettings(stop_time=n * step, step=step, parameters={"m": plant_m}))
        matched = Master(plant, [FBLController(**GAINS, model=NOMINAL.with_values({"m": plant_m}))]).run(
            RunSettings(stop_time=n * step, step=step, parameters={"m": plant_m}))
    assert res.ok, res.message
    xs, us = zoh_fbl(GAINS, {**DFJM_PARAMS, "m": plant_m}, {**DFJM_PARAMS, "m": model_m}, step, n)
    assert np.abs(res.data[STATES].to_numpy() - xs).max() < 1e-9
    assert np.abs(res.data["u"].to_numpy() - us).max() < 1e-9
    # the mismatch is visible: the exact-model loop is a different trajectory
    assert np.abs(matched.data["theta"].to_numpy() - xs[:, 0]).max() > 1e-5


def test_arsmc_with_a_wrong_model_matches_the_scipy_loop(dfjm_fmu):
    step, n = 1e-3, 1000
    plant_p, model_p = {**DFJM_PARAMS, "m": 0.48, "h": 0.066}, {**DFJM_PARAMS, "K_s": 1.1, "B_eq": 0.005}
    model = PlantModel(K_s=1.1, B_eq=0.005)
    with Plant(dfjm_fmu) as plant:
        res = Master(plant, [ARSMCController(**POINT_B, model=model, expose_states=True)]).run(
            RunSettings(stop_time=n * step, step=step, parameters={"m": 0.48, "h": 0.066}))
    assert res.ok, res.message
    xs, cmd, phis = zoh_arsmc(POINT_B, plant_p, model_p, step, n)
    assert np.abs(res.data[STATES].to_numpy() - xs).max() < 1e-9
    assert np.abs(res.data["v_cmd"].to_numpy() - cmd).max() < 1e-6 * np.abs(cmd).max()
    assert np.abs(res.data["phi"].to_numpy() - phis).max() < 1e-9 * phis.max()


def test_measured_parameters_are_read_from_the_plant(dfjm_fmu):
    """measured=("m", "h") is the paper's assumption: the same loop as a model told the plant's m, h."""
    settings = RunSettings(stop_time=1.0, parameters={"m": 0.45, "h": 0.055})
    with Plant(dfjm_fmu) as plant:
        told = Master(plant, [ARSMCController(**POINT_B, model=PlantModel(m=0.45, h=0.055))]).run(settings)
        measured = Master(plant, [ARSMCController(**POINT_B, measured=("m", "h"))]).run(settings)
        nominal = Master(plant, [ARSMCController(**POINT_B)]).run(settings)
    assert (told.data["u"].to_numpy() == measured.data["u"].to_numpy()).all()
    assert np.abs(nominal.data["u"].to_numpy() - measured.data["u"].to_numpy()).max() > 1e-4


def test_the_plant_sees_m_and_h_only_through_their_product(dfjm_fmu):
    """Why Table 4's estimators take m*h: two (m, h) with one product give one trajectory."""
    a, b = {"m": 0.403, "h": 0.06}, {"m": 0.4836, "h": 0.05}
    assert a["m"] * a["h"] == pytest.approx(b["m"] * b["h"], rel=1e-15)
    with Plant(dfjm_fmu) as plant:
        runs = [Master(plant, [ARSMCController(**POINT_B, measured=("m", "h"))]).run(
            RunSettings(stop_time=3.0, parameters=p)) for p in (a, b, {"m": 0.45, "h": 0.06})]
    x = [r.data[STATES].to_numpy() for r in runs]
    assert np.abs(x[0] - x[1]).max() < 1e-12
    assert np.abs(x[0] - x[2]).max() > 1e-6  # a different product does show


def _evaluate(*args):
    cmd = [sys.executable, "-m", "pyco", "evaluate", "--controller", "arsmc-fbl", "--stop-time", "2", "--json",
           *[f"--set={k}={v}" for k, v in POINT_B.items()], *args]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    return proc.returncode, proc.stdout, proc.stderr


def test_evaluate_set_changes_the_plant_and_model_what_the_controller_believes():
    rc, plant_only, _ = _evaluate("--set", "m=0.5")
    assert rc == 0
    _, both, _ = _evaluate("--set", "m=0.5", "--model", "m=0.5")
    _, measured, _ = _evaluate("--set", "m=0.5", "--measured", "m")
    _, model_only, _ = _evaluate("--model", "m=0.5")
    f1 = {k: json.loads(v)["f1"] for k, v in (("plant", plant_only), ("both", both), ("measured", measured),
                                                ("model", model_only))}
    assert f1["both"] == f1["measured"]  # telling the model = measuring it
    assert len({f1["plant"], f1["both"], f1["model"]}) == 3
    # against the loop typed in again (2 s, the same 1 ms sampling)
    xs, _, _ = zoh_arsmc(POINT_B, {**DFJM_PARAMS, "m": 0.5}, DFJM_PARAMS, 1e-3, 2000)
    ref = np.trapezoid(np.abs(xs[:, 0]), dx=1e-3) + np.trapezoid(np.abs(xs[:, 1]), dx=1e-3)
    assert f1["plant"] == pytest.approx(ref, rel=1e-7)


def test_evaluate_refuses_an_unknown_model_parameter():
    rc, _, err = _evaluate("--model", "mass=0.5")
    assert rc == 2 and "not a model parameter" in err and "Traceback" not in err
