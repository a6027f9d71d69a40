"""The Table 2 study at smoke budget, run as a user runs it; its outputs must agree with each other."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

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


def _fronts_equal(a, b):
    for c in ("arsmc-fbl", "fbl"):
        assert (a / f"front_{c}.csv").read_bytes() == (b / f"front_{c}.csv").read_bytes()


def test_an_interrupted_study_resumes_to_the_same_result(study, tmp_path):
    """Ctrl-C after the first generation, then the same command with --resume: the same fronts, byte for byte."""
    cmd = [sys.executable, str(ROOT / "studies" / "table2.py"), "--budget", "smoke", "--out", str(tmp_path),
           "--workers", "1"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    end = time.monotonic() + 300
    while not (tmp_path / "checkpoint_arsmc-fbl.pkl").exists() and proc.poll() is None and time.monotonic() < end:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-2000:]
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]
    assert last.startswith("interrupted at generation ") and last.endswith("--resume"), last
    assert not list(tmp_path.glob(".*.tmp"))  # no temporary checkpoint left behind
    resumed = subprocess.run(cmd + ["--resume"], capture_output=True, text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert "arsmc-fbl: resumed at generation " in resumed.stdout
    assert json.loads((tmp_path / "hypervolume.json").read_text())["evaluations"]["arsmc-fbl"] == 36
    _fronts_equal(study, tmp_path)


@pytest.fixture(scope="module")
def small_checkpoint(tmp_path_factory):
    """A study stopped after its first generation of four runs: a checkpoint to resume, or refuse."""
    out = tmp_path_factory.mktemp("table2-small")
    proc = subprocess.run([sys.executable, str(ROOT / "studies" / "table2.py"), "--budget", "smoke", "--out", str(out),
                           *SMALL, "--stop-after", "1"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "stopped after generation 1 of 2" in proc.stderr
    return out


SMALL = ["--workers", "1", "--population", "4", "--generations", "2"]


def _refused(out, *args):
    proc = subprocess.run([sys.executable, str(ROOT / "studies" / "table2.py"), "--budget", "smoke", "--out", str(out),
                           *args], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr
    return proc.stderr.strip().splitlines()[-1]


def test_resume_with_another_seed_is_refused_naming_it(small_checkpoint):
    line = _refused(small_checkpoint, *SMALL, "--seed", "2", "--resume")
    assert line.startswith("table2: error: checkpoint ") and "seed 1 there, 2 here" in line, line


def test_resume_of_another_budget_is_refused(small_checkpoint):
    line = _refused(small_checkpoint, "--workers", "1", "--budget", "default", "--resume")
    assert 'budget "smoke" there, "default" here' in line and "population 4 there, 100 here" in line


def test_a_second_study_in_the_same_directory_is_refused(small_checkpoint):
    from pyco.optim.checkpoint import DirectoryLock

    with DirectoryLock(small_checkpoint):
        line = _refused(small_checkpoint, *SMALL, "--resume")
    assert "another study (pid " in line or "another Table 2 study (pid " in line
    assert "is writing to" in line


def test_a_corrupt_checkpoint_is_one_line(tmp_path):
    (tmp_path / "checkpoint_arsmc-fbl.pkl").write_bytes(b"\x80\x04garbage")
    line = _refused(tmp_path, *SMALL, "--resume")
    assert "cannot be read" in line and "checkpoint_arsmc-fbl.pkl" in line


def test_a_negative_number_of_generations_is_refused(tmp_path):
    assert "--generations: must be at least 1, got -1" in _refused(tmp_path, "--generations", "-1")


def test_an_unwritable_output_directory_is_refused(tmp_path):
    (tmp_path / "file").write_text("")
    assert "is a file" in _refused(tmp_path / "file", *SMALL)
