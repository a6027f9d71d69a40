"""The command line, run as a user runs it (``python -m pyco``), on both plant FMUs."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from reference import DFJM_PARAMS, DFJM_X0, PENDULUM_PARAMS, dfjm_rhs, integrate, pendulum_rhs


def pyco(*args):
    return subprocess.run([sys.executable, "-m", "pyco", *map(str, args)], capture_output=True, text=True)


def test_info_lists_variables_and_roles(dfjm_fmu):
    out = pyco("info", dfjm_fmu)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    row = next(line for line in lines if line.startswith("m "))
    assert "parameter" in row and "tunable" in row and "kg" in row and "0.403" in row
    assert any(line.startswith("u ") and "input" in line and " V " in line for line in lines)
    assert "[initial_state] theta=theta0" in out.stdout


def test_simulate_dfjm_open_loop_matches_scipy(dfjm_fmu, tmp_path):
    csv, png = tmp_path / "out.csv", tmp_path / "out.png"
    out = pyco("simulate", dfjm_fmu, "--stop-time", 2, "--step", 0.001, "--input", "u=0.3", "--set", "m=0.42",
               "--output-file", csv, "--plot", png)
    assert out.returncode == 0, out.stderr
    df = pd.read_csv(csv)
    assert list(df.columns) == ["time", "theta", "alpha", "theta_dot", "alpha_dot", "tip"]
    ref = integrate(lambda t, x: dfjm_rhs(x, 0.3, 0.0, dict(DFJM_PARAMS, m=0.42)), DFJM_X0, df["time"].to_numpy())
    assert np.abs(df[["theta", "alpha", "theta_dot", "alpha_dot"]].to_numpy() - ref).max() < 1e-8
    assert png.stat().st_size > 10_000


def test_simulate_second_plant_unchanged_cli(pendulum_fmu, tmp_path):
    csv = tmp_path / "p.csv"
    out = pyco("simulate", pendulum_fmu, "--stop-time", 3, "--step", 0.01, "--input", "tau=0.05",
               "--output-file", csv)
    assert out.returncode == 0, out.stderr
    df = pd.read_csv(csv)
    assert list(df.columns) == ["time", "phi", "omega", "x_tip"]
    ref = integrate(lambda t, x: pendulum_rhs(x, 0.05, PENDULUM_PARAMS), np.array([0.5, 0.0]), df["time"].to_numpy())
    assert np.abs(df[["phi", "omega"]].to_numpy() - ref).max() < 1e-8


@pytest.mark.parametrize("args, words", [
    (["--input", "v=1"], "no input named 'v'. Its inputs: u, d"),
    (["--set", "mass=1"], "no variable named 'mass'"),
    (["--set", "m"], "NAME=VALUE"),
    (["--step", "0"], "must be positive"),
    (["--stop-time", "1.0005", "--step", "0.001"], "not a whole number of steps"),
])
def test_simulate_bad_arguments_exit_2_with_a_clear_message(dfjm_fmu, tmp_path, args, words):
    out = pyco("simulate", dfjm_fmu, *args, "--output-file", tmp_path / "x.csv")
    assert out.returncode == 2
    assert words in out.stderr and "Traceback" not in out.stderr


def test_missing_fmu(tmp_path):
    out = pyco("info", tmp_path / "none.fmu")
    assert out.returncode == 2 and "no such file" in out.stderr


def test_failing_run_still_writes_its_data(dfjm_fmu, tmp_path):
    csv = tmp_path / "x.csv"
    out = pyco("simulate", dfjm_fmu, "--stop-time", 1, "--step", 0.001, "--set", "J_eq=1e-300", "--input", "u=1",
               "--output-file", csv)
    assert out.returncode == 1 and "non-finite" in out.stderr
    assert csv.exists()


def test_evaluate_prints_the_metrics_as_json():
    import json

    args = ["evaluate", "--controller", "arsmc-fbl", "--json"]
    for k, v in dict(k1=315.7167, k2=558.7352, k3=34.8271, k4=13.0941, lam=9.4526, K0=4678.4326, phi0=49.6325,
                     gamma1=275.2667, gamma2=42.5641).items():
        args += ["--set", f"{k}={v}"]
    out = pyco(*args)
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    assert set(d) >= {"f1", "f2", "f2_volts", "f3", "settling_time_theta", "settling_time_alpha", "overshoot_theta",
                      "overshoot_alpha", "status"}
    assert d["status"] == "ok" and d["f3"] == pytest.approx(d["f1"] + d["f2"])
    # a plant parameter set the same way changes the result
    heavier = json.loads(pyco(*args, "--set", "m=0.42315").stdout)
    assert heavier["f1"] != d["f1"]


def test_evaluate_uncontrolled_baseline_and_bad_names():
    import json

    d = json.loads(pyco("evaluate", "--controller", "none", "--json").stdout)
    assert d["f2"] == 0 and 1.0 < d["settling_time_theta"] < 1.4  # the hanging link settles by itself
    out = pyco("evaluate", "--controller", "fbl", "--set", "k1=1", "--json")
    assert out.returncode == 2 and "missing" in out.stderr
