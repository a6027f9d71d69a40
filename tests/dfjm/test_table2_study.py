"""The Table 2 study at smoke budget, run as a user runs it; its outputs must agree with each other."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from conftest import ROOT


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("table2")
    proc = subprocess.run([sys.executable, str(ROOT / "studies" / "table2.py"), "--budget", "smoke", "--out", str(out),
                           "--workers", "2"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out


def test_outputs_exist(study):
    for name in ["front_arsmc-fbl.csv", "front_fbl.csv", "table2.md", "table2.csv", "hypervolume.json",
                 "fig7_pareto.png", "fig8_control.png", "fig9_theta.png", "fig10_alpha.png", "fig11_theta_dot.png",
                 "fig12_alpha_dot.png"]:
        assert (study / name).stat().st_size > 0, name


@pytest.mark.parametrize("controller", ["arsmc-fbl", "fbl"])
def test_fronts_are_non_dominated(study, controller):
    F = pd.read_csv(study / f"front_{controller}.csv")[["f1", "f2"]].to_numpy()
    assert len(F) >= 1
    for i, p in enumerate(F):
        others = np.delete(F, i, axis=0)
        assert not (np.all(others <= p, axis=1) & np.any(others < p, axis=1)).any()


def test_table_rows_match_the_fronts(study):
    table = pd.read_csv(study / "table2.csv", index_col=0)
    front = pd.read_csv(study / "front_arsmc-fbl.csv")
    for point, pick in (("A", front["f1"].idxmin()), ("B", front["f2"].idxmin())):
        row = front.loc[pick]
        col = table[f"{point} (ours)"]
        for var in ["k1", "k2", "k3", "k4", "lam", "K0", "phi0", "gamma1", "gamma2"]:
            assert float(col[var]) == pytest.approx(row[var], rel=1e-9)
        # the table's objectives come from a fresh re-simulation: the same value as in the front
        assert float(col["f1"]) == pytest.approx(row["f1"], rel=1e-9)
        assert float(col["f2"]) == pytest.approx(row["f2"], rel=1e-9)
    fbl = pd.read_csv(study / "front_fbl.csv")
    d = table["D (ours)"]
    assert any(np.isclose(float(d["k1"]), fbl["k1"], rtol=1e-9))
    # the paper's values are beside ours
    assert float(table.at["f1", "B (paper)"]) == 0.005863


def test_hypervolume_summary(study):
    s = json.loads((study / "hypervolume.json").read_text())
    assert s["reference_point"] == [0.02, 20000.0]
    assert set(s["hypervolume"]) == {"arsmc-fbl", "fbl"}
    assert s["evaluations"]["arsmc-fbl"] == 36


def _run(out, *extra):
    proc = subprocess.run([sys.executable, str(ROOT / "studies" / "table2.py"), "--budget", "smoke", "--out", str(out),
                           *extra], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads((out / "hypervolume.json").read_text())


def test_an_interrupted_study_resumes_to_the_same_result(study, tmp_path):
    """Stopped after 2 of 3 generations, then resumed: the same fronts as the uninterrupted run."""
    first = _run(tmp_path, "--workers", "1", "--generations", "2")
    assert first["evaluations"]["arsmc-fbl"] == 24
    resumed = _run(tmp_path, "--workers", "1", "--resume")
    assert resumed["evaluations"]["arsmc-fbl"] == 36  # only the third generation was run
    for c in ("arsmc-fbl", "fbl"):
        pd.testing.assert_frame_equal(pd.read_csv(study / f"front_{c}.csv"), pd.read_csv(tmp_path / f"front_{c}.csv"))
