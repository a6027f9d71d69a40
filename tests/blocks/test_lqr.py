"""The LQR block: its gain against scipy's Riccati solution on the hand-typed Jacobian, and in the loop."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.linalg import solve_continuous_are

from pyco import Master, Plant, RunSettings, Step
from pyco.blocks import LQR
from pyco.linearize import linearize

M, L, B_, G = 0.5, 0.3, 0.02, 9.81
J = M * L * L
ROOT = Path(__file__).resolve().parents[2]


def test_gain_is_the_riccati_solution_on_the_inverted_pendulum(pendulum_fmu):
    model = linearize(pendulum_fmu, parameters={"phi0": math.pi})
    q, r = {"phi": 30.0, "omega": 0.5}, 2.0
    blk = LQR(model, ["phi", "omega"], ["phi", "omega"], "tau", "tau", q, r, references={"phi": "phi_ref"})
    A = np.array([[0.0, 1.0], [G / L, -B_ / J]])
    B = np.array([[0.0], [1.0 / J]])
    P = solve_continuous_are(A, B, np.diag([30.0, 0.5]), np.array([[r]]))
    K = (B.T @ P / r).ravel()
    assert blk.gains == pytest.approx(K.tolist(), rel=1e-6)
    assert blk.offset == 0.0 and blk.setpoints == pytest.approx([math.pi, 0.0])
    assert np.all(np.linalg.eigvals(A - B @ K[None, :]).real < 0)


def test_measuring_x_tip_instead_of_phi_maps_back_to_the_state(pendulum_fmu):
    model = linearize(pendulum_fmu, parameters={"phi0": 2.5})
    by_state = LQR(model, ["phi", "omega"], ["phi", "omega"], "tau", "tau", {"phi": 1.0, "omega": 1.0}, 1.0)
    by_tip = LQR(model, ["x_tip", "omega"], ["x_tip", "omega"], "tau", "tau", {"phi": 1.0, "omega": 1.0}, 1.0)
    # dx_tip = l cos(phi) dphi, so the gain on x_tip is the gain on phi divided by l cos(phi)
    assert by_tip.gains[0] == pytest.approx(by_state.gains[0] / (L * math.cos(2.5)), rel=1e-6)
    with pytest.raises(ValueError, match="must determine it"):
        LQR(model, ["phi"], ["phi"], "tau", "tau", {"phi": 1.0, "omega": 1.0}, 1.0)


def test_lqr_holds_the_inverted_pendulum(pendulum_fmu):
    model = linearize(pendulum_fmu, parameters={"phi0": math.pi})
    blk = LQR(model, ["phi", "omega"], ["phi", "omega"], "tau", "tau", {"phi": 10.0, "omega": 1.0}, 1.0,
              references={"phi": "phi_ref"}, lower=-0.6, upper=0.6)
    settings = RunSettings(stop_time=3.0, step=0.01, parameters={"phi0": math.pi + 0.3})
    with Master(Plant(pendulum_fmu), [Step("phi_ref", 0.0, math.pi), blk]) as master:
        res = master.run(settings)
    assert res.ok and abs(res.data["phi"].iloc[-1] - math.pi) < 1e-3
    with Master(Plant(pendulum_fmu), []) as master:
        fall = master.run(settings)
    assert abs(fall.data["phi"].iloc[-1] - math.pi) > 1.0  # open loop it falls


def test_the_lqr_example_study_runs_at_smoke_budget(tmp_path):
    from pyco.cli import main

    out = tmp_path / "lqr"
    assert main(["tune", str(ROOT / "studies" / "tune_pendulum_lqr.toml"), "--budget", "smoke", "--out", str(out)]) == 0
    front = pd.read_csv(out / "front.csv")
    assert list(front.columns) == ["q_phi", "q_omega", "r_tau", "itae", "effort"] and len(front)
    # the weights are reported as weights (searched in log10) within their bounds
    assert front["q_phi"].between(0.01, 1000.0).all() and front["r_tau"].between(0.01, 100.0).all()
    picked = pd.read_csv(out / "picked.csv")
    assert picked.iloc[-1]["status"].startswith("diverged")  # the open loop falls
    report = (out / "report.md").read_text()
    assert "an equilibrium; open-loop poles" in report and "(not stable)" in report
    # the reported gains are the Riccati solution for the knee's weights, on the hand-typed Jacobian
    import re

    knee = picked[picked["point"] == "knee"].iloc[0]
    A = np.array([[0.0, 1.0], [G / L, -B_ / J]])
    B = np.array([[0.0], [1.0 / J]])
    P = solve_continuous_are(A, B, np.diag([knee["q_phi"], knee["q_omega"]]), np.array([[knee["r_tau"]]]))
    K = (B.T @ P / knee["r_tau"]).ravel()
    reported = [float(v) for v in re.search(r"- knee: K = \[(.*?)\]", report).group(1).split(",")]
    assert reported == pytest.approx(K.tolist(), rel=1e-5)


def _model(D=0.0):
    """A hand-made linearisation: a damped mass (states x, v; input F; outputs y = x and z = v + D F)
    at the operating point x = 1, v = 0 held by F = 2 (a spring force of 2 balanced)."""
    from types import SimpleNamespace

    return SimpleNamespace(states=("x", "v"), inputs=("F",), outputs=("y", "z"),
                           A=np.array([[0.0, 1.0], [-2.0, -0.5]]), B=np.array([[0.0], [1.0]]),
                           C=np.eye(2), D=np.array([[0.0], [D]]), x0=np.array([1.0, 0.0]), y0=np.array([5.0, 7.0]),
                           u0=np.array([2.0]))


def test_states_measured_directly_take_their_operating_point_and_the_input_its_offset():
    q, r = {"x": 3.0, "v": 1.0}, 0.5
    blk = LQR(_model(), ["x_meas", "v_meas"], ["x", "v"], "F", "F", q, r)
    A, B = _model().A, _model().B
    P = solve_continuous_are(A, B, np.diag([3.0, 1.0]), np.array([[r]]))
    assert blk.gains == pytest.approx((B.T @ P / r).ravel().tolist(), rel=1e-9)
    assert blk.setpoints == [1.0, 0.0] and blk.offset == 2.0  # x0 of the states (not y0), u0 of the input
    by_outputs = LQR(_model(), ["y_meas", "z_meas"], ["y", "z"], "F", "F", q, r)
    assert by_outputs.setpoints == [5.0, 7.0]  # measured outputs take y0


def test_an_output_that_feels_the_input_directly_is_refused():
    q = {"x": 1.0, "v": 1.0}
    with pytest.raises(ValueError, match=r"^LQR: the measured output 'z' depends directly on the input \(D != 0\)$"):
        LQR(_model(D=0.5), ["y", "z"], ["y", "z"], "F", "F", q, 1.0)
    LQR(_model(D=1e-13), ["y", "z"], ["y", "z"], "F", "F", q, 1.0)  # round-off in a finite-difference D is not
