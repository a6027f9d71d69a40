"""The controller kinds of a study besides pid: state feedback and a user block, against independent loops."""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd
import pytest

from pyco.tune.report import write_report
from pyco.tune.run import tune
from pyco.tune.study import StudyError, load_study

from .independent import fmpy_run

ROOT = Path(__file__).resolve().parents[2]
FMU = ROOT / "fmus" / "Pendulum.fmu"


def independent_run(params: dict, law, r_value: float, stop: float, h: float) -> dict:
    """fmpy's FMU2Slave driven by ``law(r, phi, omega) -> tau`` (tests/tune/independent.py)."""
    return fmpy_run(params, law, r_value, stop, h, fmu=FMU)


COMMON = f"""\
[plant]
fmu = "{FMU}"
parameters = {{ phi0 = 0.0 }}
[scenario]
stop_time = 2.0
step = 0.01
reference = {{ output = "phi", kind = "step", value = 0.4 }}
[objectives]
minimise = ["iae", "effort"]
[optimiser]
smoke = {{ population = 6, generations = 2 }}
"""


def run_study(tmp_path, text: str):
    study_file = tmp_path / "study.toml"
    study_file.write_text(text)
    study = load_study(study_file)
    outcome = tune(study, study.optimiser.budget("smoke"), tmp_path / "out", progress=False)
    write_report(outcome, tmp_path / "out")
    return outcome, pd.read_csv(tmp_path / "out" / "front.csv")


def test_state_feedback_front_agrees_with_an_independent_loop(tmp_path):
    text = COMMON + """
[controller]
kind = "state-feedback"
measure = ["phi", "omega"]
actuate = "tau"
limits = [-1.5, 1.5]
offset = 0.2
[variables]
k_phi = [0.0, 10.0]
k_omega = [0.0, 1.0]
"""
    outcome, front = run_study(tmp_path, text)
    assert list(front.columns) == ["k_phi", "k_omega", "iae", "effort"] and len(front)
    for row in front.itertuples():
        def law(r, phi, omega, row=row):
            return min(max(0.2 - row.k_phi * (phi - r) - row.k_omega * omega, -1.5), 1.5)

        ref = independent_run({"phi0": 0.0}, law, 0.4, 2.0, 0.01)
        assert row.iae == pytest.approx(ref["iae"], rel=1e-9) and row.effort == pytest.approx(ref["effort"], rel=1e-9)


USER_BLOCK = '''
from pyco.blocks import Block


class Proportional(Block):
    """tau = gain * (r - phi) + bias, with the study's names passed in by the constructor."""

    def __init__(self, gain, reference, measure, actuate, bias=0.0):
        self.inputs = (reference, measure)
        self.outputs = (actuate,)
        self.gain, self.bias = float(gain), float(bias)

    def _outputs(self, t, x, u):
        return (self.gain * (u[0] - u[1]) + self.bias,)
'''


def test_a_user_block_by_import_path(tmp_path):
    (tmp_path / "my_controllers.py").write_text(USER_BLOCK)
    text = COMMON + """
[controller]
kind = "my_controllers:Proportional"
measure = "phi"
actuate = "tau"
args = { bias = 0.05 }
[variables]
gain = [0.5, 8.0]
"""
    outcome, front = run_study(tmp_path, text)
    assert list(front.columns) == ["gain", "iae", "effort"] and len(front)
    for row in front.itertuples():
        ref = independent_run({"phi0": 0.0}, lambda r, phi, omega, g=row.gain: g * (r - phi) + 0.05, 0.4, 2.0, 0.01)
        assert row.iae == pytest.approx(ref["iae"], rel=1e-9) and row.effort == pytest.approx(ref["effort"], rel=1e-9)


def test_a_user_block_that_does_not_actuate_is_refused(tmp_path):
    (tmp_path / "my_controllers.py").write_text(USER_BLOCK)
    text = COMMON + """
[controller]
kind = "my_controllers:Proportional"
measure = "phi"
actuate = "tau"
args = { bias = 0.05, unknown_arg = 1.0 }
[variables]
gain = [0.5, 8.0]
"""
    (tmp_path / "study.toml").write_text(text)
    with pytest.raises(StudyError, match="cannot be built.*unknown_arg"):
        load_study(tmp_path / "study.toml")


def test_state_feedback_names_its_gains(tmp_path):
    text = COMMON + """
[controller]
kind = "state-feedback"
measure = ["phi", "omega"]
actuate = "tau"
[variables]
k_phi = [0.0, 10.0]
"""
    (tmp_path / "study.toml").write_text(text)
    with pytest.raises(StudyError, match="needs k_omega"):
        load_study(tmp_path / "study.toml")


@pytest.mark.parametrize("algorithm", ["de", "pso", "nsga2"])
def test_one_objective(tmp_path, algorithm):
    text = COMMON.replace('minimise = ["iae", "effort"]', 'minimise = ["itae"]') + f"""
algorithm = "{algorithm}"
[controller]
kind = "pid"
actuate = "tau"
limits = [-2.0, 2.0]
kd = 0.2
[variables]
kp = [0.0, 20.0]
ki = [0.0, 2.0]
"""
    outcome, front = run_study(tmp_path, text)
    assert list(front.columns) == ["kp", "ki", "itae"] and len(front) == 1  # one objective: the best design
    ev = outcome.evaluations
    assert front["itae"].iloc[0] == ev.loc[ev["status"] == "ok", "itae"].min()
    assert set(outcome.picks) == {"least_itae"} and math.isfinite(front["itae"].iloc[0])


def test_the_dfjm_fbl_example_runs_through_the_generic_tuner(tmp_path):
    """The paper's FBL controller as a user block by import path (studies/tune_dfjm_fbl.toml)."""
    study = load_study(ROOT / "studies" / "tune_dfjm_fbl.toml")
    outcome = tune(study, study.optimiser.budget("smoke"), tmp_path, progress=False)
    write_report(outcome, tmp_path)
    front = pd.read_csv(tmp_path / "front.csv")
    assert list(front.columns) == ["k1", "k2", "k3", "k4", "iae", "effort"] and len(front)
    ev = pd.read_csv(tmp_path / "evaluations.csv")
    ok = ev[ev["status"] == "ok"]
    # a regulation from theta0 = -1 deg: overshoot and settling are measured against that deviation
    assert (ok["overshoot"] >= 0).all() and ok["settling_time"].notna().all()
    # iae of the constant reference 0 is the integral of |theta|: f1's first half (pyco.dfjm.metrics)
    from pyco.dfjm.metrics import iae as dfjm_iae

    best = outcome.runs["least_iae"]
    assert best.summary.iae == pytest.approx(dfjm_iae(best.data, "theta"), rel=1e-12)
