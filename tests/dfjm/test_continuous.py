"""The continuous-time loop against the one typed in again, and the convergence study at smoke budget."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from conftest import ROOT
from dfjm.controller_reference import continuous_arsmc
from pyco.dfjm import ARSMCController, FBLController
from pyco.dfjm.continuous import continuous_run
from pyco.dfjm.model import PlantModel
from reference import DFJM_PARAMS

POINT_C = dict(k1=329.6447, k2=169.6146, k3=34.1281, k4=15.2735, lam=8.3397, K0=5214.3991, phi0=60.4122,
               gamma1=263.6551, gamma2=45.4168)


def _f(d):
    c = np.abs(d["v_cmd"].to_numpy())
    t = d["time"].to_numpy()
    return (np.trapezoid(np.abs(d["theta"]), t) + np.trapezoid(np.abs(d["alpha"]), t), np.trapezoid(c, t) + c.max())


def test_continuous_loop_matches_the_typed_in_reference_with_model_not_plant():
    plant = {**DFJM_PARAMS, "m": 0.45}
    run = continuous_run(ARSMCController(**POINT_C), plant=PlantModel(m=0.45))
    assert run.success
    f1, f2, _ = continuous_arsmc(POINT_C, plant=plant, model=DFJM_PARAMS)
    got = _f(run.data)
    assert got[0] == pytest.approx(f1, rel=1e-5) and got[1] == pytest.approx(f2, rel=1e-5)


def test_continuous_fbl_matches_the_typed_in_loop_with_model_not_plant():
    from scipy.integrate import solve_ivp

    from dfjm.controller_reference import fbl
    from reference import DFJM_X0, dfjm_rhs

    gains = dict(k1=81.0, k2=108.0, k3=54.0, k4=12.0)
    plant = {**DFJM_PARAMS, "h": 0.07}
    run = continuous_run(FBLController(**gains), plant=PlantModel(h=0.07), stop_time=3.0)
    t = run.data["time"].to_numpy()
    sol = solve_ivp(lambda _t, x: dfjm_rhs(x, fbl(x, gains, DFJM_PARAMS), 0.0, plant), (0, 3.0), DFJM_X0,
                    method="DOP853", rtol=1e-11, atol=1e-13, t_eval=t)
    got = run.data[["theta", "alpha", "theta_dot", "alpha_dot"]].to_numpy()
    assert np.abs(got - sol.y.T).max() < 1e-6 * np.abs(sol.y).max()


def test_convergence_study_at_smoke_budget(tmp_path):
    proc = subprocess.run([sys.executable, str(ROOT / "studies" / "convergence.py"), "--budget", "smoke", "--out",
                           str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip().splitlines()[-1].endswith(f"results in {tmp_path}")
    t = pd.read_csv(tmp_path / "convergence.csv")
    b = t[t["point"] == "B (paper)"].astype({"step [ms]": str}).set_index("step [ms]")
    # ERRATA / README: 1 ms is within 0.5 % of continuous time for B, and the error grows with the step
    assert abs(float(b.at["1.0", "f1 vs continuous"])) < 0.005
    assert abs(float(b.at["5.0", "f1 vs continuous"])) > abs(float(b.at["1.0", "f1 vs continuous"]))
    for step, r in b.drop(index="published (Table 2)").iterrows():
        assert float(r["f2 integral"]) + float(r["f2 peak"]) == pytest.approx(float(r["f2"]), rel=1e-5)  # %.6g
    # the paper's values beside ours (Table 2 of the paper, typed in again) and the gap to them
    pub = b.loc["published (Table 2)"]
    assert float(pub["f1"]) == pytest.approx(0.005863) and float(pub["f2"]) == pytest.approx(408.246)
    cont = b.loc["continuous"]
    assert float(pub["f2 vs continuous"]) == pytest.approx(408.246 / float(cont["f2"]) - 1, rel=1e-4)
    md = (tmp_path / "convergence.md").read_text()
    assert "f1 [rad·s]" in md and "f2 peak [rad/s⁴]" in md and "| B (paper) | published (Table 2) |" in md
    assert (tmp_path / "manifest.json").exists()
