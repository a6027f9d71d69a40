"""The Table 4 and Table 3 studies at smoke budget, run as a user runs them; outputs must agree."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from conftest import ROOT


@pytest.fixture(scope="module")
def table4(tmp_path_factory):
    out = tmp_path_factory.mktemp("table4")
    proc = subprocess.run([sys.executable, str(ROOT / "studies" / "table4.py"), "--budget", "smoke", "--out", str(out)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out


def test_samples_are_the_searches_bests(table4):
    s = pd.read_csv(table4 / "samples.csv")
    assert len(s) == 6 and s["m"].between(0.38285, 0.42315).all() and s["h"].between(0.057, 0.063).all()
    assert np.isfinite(s["f3"]).all() and (s["f3"] < 1e9).all()  # every sample found a design that finishes
    for name in ["fig4_k.png", "fig5_lam_K0_phi0.png", "fig6_gamma.png", "table4.md", "estimators.pkl"]:
        assert (table4 / name).stat().st_size > 0


def test_a_sample_best_re_simulates_to_its_f3(table4):
    from pyco.dfjm import DESIGN_VARIABLES
    from pyco.runners import run_many
    from pyco.dfjm.scenario import Scenario

    row = pd.read_csv(table4 / "samples.csv").iloc[0]
    sc = Scenario(parameters={"m": float(row["m"]), "h": float(row["h"])}, measured=("m", "h"))
    res = run_many([sc.spec({v: float(row[v]) for v in DESIGN_VARIABLES})], progress=False)[0]
    assert res.summary.f3 == pytest.approx(row["f3"], rel=1e-9)


def test_table4_has_every_method_and_measure(table4):
    t = pd.read_csv(table4 / "table4.csv")
    assert set(t["method"]) == {"ANFIS-PSO", "ANNF", "W.F."}
    assert t.groupby("method").size().eq(3).all()  # ours (training), the paper's, cross-validated


def test_table3_runs_on_the_estimators(table4, tmp_path):
    proc = subprocess.run([sys.executable, str(ROOT / "studies" / "table3.py"), "--budget", "smoke",
                           "--estimators", str(table4 / "estimators.pkl"), "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    t = pd.read_csv(tmp_path / "table3.csv")
    assert list(t["method"]) == ["ANFIS-PSO", "ANNF", "W.F.", "ARSMC-FBL (point B)",
                                 "ARSMC-FBL (constant, sample at nominal m, h)", "u = 0"]
    assert t.loc[3, "f3 (without push, paper)"] == 1050.9
    for name in ["fig13_theta.png", "fig14_alpha.png", "fig15_control.png", "fig16_phi.png", "fig17_K.png"]:
        assert (tmp_path / name).stat().st_size > 0
    # the push at 8 s shows: the constant-coefficient controller settles after it
    assert t.loc[3, "settling_time_theta (with push)"] > 8.0 > t.loc[3, "settling_time_theta (without push)"]


def test_table3_without_estimators_says_what_to_run(tmp_path):
    proc = subprocess.run([sys.executable, str(ROOT / "studies" / "table3.py"), "--estimators",
                           str(tmp_path / "none.pkl"), "--out", str(tmp_path)], capture_output=True, text=True)
    assert proc.returncode == 2 and "make study-table4" in proc.stderr
