"""The robustness study at smoke budget: draws, rates and one run against the plant typed in again."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from conftest import ROOT
from reference import DFJM_PARAMS, dfjm_rhs


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("robustness")
    proc = subprocess.run([sys.executable, str(ROOT / "studies" / "robustness.py"), "--budget", "smoke", "--samples",
                           "4", "--out", str(out), "--table2", str(out / "none.csv")], capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.strip().splitlines()[-1].endswith(f"results in {out}")  # where to look, last
    return out


def test_draws_stay_in_their_ranges_and_are_shared_by_every_design(study):
    runs = pd.read_csv(study / "robustness.csv")
    for k, s in (("m", 0.2), ("h", 0.2), ("K_s", 0.1), ("B_eq", 0.1), ("J_l", 0.1)):
        rel = runs[k] / DFJM_PARAMS[k] - 1
        assert rel.abs().max() <= s + 1e-12, k
    assert np.degrees(runs["theta0"].abs()).between(0.5, 3.0).all()
    per_plant = runs.groupby("plant")[["m", "h", "theta0"]].nunique()
    assert (per_plant == 1).all().all()  # common random numbers
    assert set(runs["design"]) == {"A (paper, re-simulated)", "B (paper, re-simulated)", "C (paper, re-simulated)",
                                  "D (paper, re-simulated)", "u = 0"}


def test_rates_in_the_summary_are_the_runs(study):
    runs = pd.read_csv(study / "robustness.csv")
    summary = pd.read_csv(study / "robustness_summary.csv").set_index("design")
    for design, g in runs.groupby("design"):
        assert summary.at[design, "failure rate"] == pytest.approx((g["status"] != "ok").mean())
    assert (runs.loc[runs["status"] != "ok", "f1"].isna()).all()  # no 1e9 penalties in the measurements


def test_uncontrolled_run_matches_the_plant_typed_in_again(study):
    """u = 0 on a drawn plant against scipy on Eq. 9 with the same draw: f1 to 1e-6."""
    from scipy.integrate import solve_ivp

    r = pd.read_csv(study / "robustness.csv")
    row = r[r["design"] == "u = 0"].iloc[0]
    p = {**DFJM_PARAMS, **{k: float(row[k]) for k in ("m", "h", "K_s", "B_eq", "J_l")}}
    t = np.linspace(0, 15, 15001)
    sol = solve_ivp(lambda _t, x: dfjm_rhs(x, 0.0, 0.0, p), (0, 15), [row["theta0"], 0, 0, 0], method="DOP853",
                    rtol=1e-11, atol=1e-13, t_eval=t)
    f1 = np.trapezoid(np.abs(sol.y[0]), t) + np.trapezoid(np.abs(sol.y[1]), t)
    assert float(row["f1"]) == pytest.approx(f1, rel=1e-5)


def test_designs_tuned_under_another_reading_or_g_are_refused(tmp_path):
    """A Table 2 study tuned under the gradient reading: its A is another controller under the errata
    reading robustness.py simulates (f1 0.0058 there against 0.22), yet it was labelled 'A (ours)'."""
    sys.path.insert(0, str(ROOT / "studies"))
    from table2 import our_designs

    t2 = tmp_path / "t2"
    proc = subprocess.run([sys.executable, str(ROOT / "studies" / "table2.py"), "--budget", "smoke", "--out", str(t2),
                           "--population", "4", "--generations", "1", "--readings", "gradient"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    with pytest.raises(ValueError, match="tuned under reading 'gradient', g = None; this study simulates reading "
                                         "'errata', g = None"):
        our_designs(t2 / "table2.csv")
    assert set(our_designs(t2 / "table2.csv", reading="gradient")) >= {"A (ours)", "D (ours)"}
    with pytest.raises(ValueError, match="g = None; this study simulates reading 'gradient', g = 9.81"):
        our_designs(t2 / "table2.csv", reading="gradient", g=9.81)
    proc = subprocess.run([sys.executable, str(ROOT / "studies" / "robustness.py"), "--budget", "smoke", "--samples",
                           "2", "--out", str(tmp_path / "rob"), "--table2", str(t2 / "table2.csv")],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 2 and "its designs were tuned under reading 'gradient'" in proc.stderr.strip().splitlines()[-1]
