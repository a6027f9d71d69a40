"""The Table 4 and Table 3 studies at smoke budget, run as a user runs them; outputs must agree."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from conftest import ROOT
from reference import DFJM_PARAMS, DFJM_X0, dfjm_rhs


@pytest.fixture(scope="module")
def table4(tmp_path_factory):
    out = tmp_path_factory.mktemp("table4")
    proc = subprocess.run([sys.executable, str(ROOT / "studies" / "table4.py"), "--budget", "smoke", "--out", str(out)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out


def test_samples_are_the_searches_bests(table4):
    import pickle

    from pyco.dfjm import DESIGN_VARIABLES

    s = pd.read_csv(table4 / "samples.csv")
    # the smoke grid: 3 values of m by 2 of h over the paper's ranges, m-major
    grid = [(m, h) for m in np.linspace(0.38285, 0.42315, 3) for h in np.linspace(0.057, 0.063, 2)]
    np.testing.assert_allclose(s[["m", "h"]].to_numpy(), grid, rtol=1e-9)
    assert np.isfinite(s["f3"]).all() and (s["f3"] < 1e9).all()  # every sample found a design that finishes
    # each row is its search's best: the lowest f3 it ever saw, and the design that gave it
    with open(table4 / "checkpoint_samples.pkl", "rb") as f:
        searches = pickle.load(f)["state"]  # a checkpoint holds its identity beside the state
    # the searches are the points repeated for the replicates (np.repeat order): a row is its point's best
    replicates = json.loads((table4 / "summary.json").read_text())["replicates"]
    assert len(searches) == replicates * len(s) and all(search.done for search in searches)
    for k, (_, row) in enumerate(s.iterrows()):
        best = min(searches[k * replicates:(k + 1) * replicates], key=lambda search: search.best[1])
        x, f3 = best.best
        assert row["f3"] == pytest.approx(f3, rel=1e-9) and f3 == min(best.history)
        np.testing.assert_allclose(row[list(DESIGN_VARIABLES)].to_numpy(float), x, rtol=1e-9)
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
    assert set(t["method"]) == {"ANFIS-PSO", "ANNF", "W.F.", "ANFIS-PSO (m*h)", "ANNF (m*h)"}
    sizes = t.groupby("method").size()
    assert sizes[["ANFIS-PSO", "ANNF", "W.F."]].eq(3).all()  # ours (training), the paper's, cross-validated
    assert sizes[["ANFIS-PSO (m*h)", "ANNF (m*h)"]].eq(2).all()  # no paper row for these


def test_replicates_measure_the_optimisers_noise(table4):
    """Two GA-PSO replicates per (m, h): samples.csv keeps each point's best; the noise table is the
    replicates' spread, recomputed here."""
    every = pd.read_csv(table4 / "replicates.csv")
    best = pd.read_csv(table4 / "samples.csv")
    assert len(every) == 2 * len(best) and set(every["replicate"]) == {0, 1}
    for _, row in best.iterrows():
        same = every[(every["m"] == row["m"]) & (every["h"] == row["h"])]
        assert row["f3"] == same["f3"].min()
    noise = pd.read_csv(table4 / "replicate_noise.csv").set_index("coefficient")
    g = every.groupby(["m", "h"])["k1"]
    assert noise.at["k1", "replicate sd (within a point)"] == pytest.approx(np.sqrt(np.mean(g.var(ddof=1))), rel=1e-5)


def test_the_closed_loop_score_re_simulates_the_samples_and_holds_the_estimators_out(table4):
    """closed_loop.csv: the row of each point's own best sample must score regret 0 (the scoring runs
    the samples' scenario at the samples' (m, h); a wrong point or scenario shows here), the
    estimators' rows use held-out predictions (they differ from the fitted estimators' own), and
    every method of table4.csv is scored beside the two constant designs."""
    import pickle

    from pyco.dfjm import DESIGN_VARIABLES

    sys.path.insert(0, str(ROOT / "studies"))
    from table4 import cross_validated_predictions, estimators

    scores = pd.read_csv(table4 / "closed_loop.csv").set_index("method")
    best = scores.loc["the point's best GA-PSO sample"]
    assert abs(best["median regret"]) < 1e-6 * best["median f3"] and abs(best["mean regret"]) < 1e-6 * best["mean f3"]
    names = {"ANFIS-PSO", "ANNF", "W.F.", "ANFIS-PSO (m*h)", "ANNF (m*h)"}
    assert {f"{n} (held out)" for n in names} | {"constant: the sample nearest nominal (m, h)",
                                                 "constant: the paper's point B"} <= set(scores.index)
    s = pd.read_csv(table4 / "samples.csv")
    X, Y = s[["m", "h"]].to_numpy(), s[list(DESIGN_VARIABLES)].to_numpy()
    held = cross_validated_predictions(lambda: estimators(0.25, 1)["W.F."], X, Y, 5, 1)
    with open(table4 / "estimators.pkl", "rb") as f:
        saved = pickle.load(f)
    assert not np.allclose(held, saved["estimators"]["W.F."].predict(X))  # held out is not in-sample
    # the W.F. row is those held-out designs, clipped to the bounds, simulated at their points: re-run
    # them here through the plain scenario (the study's scoring code not involved)
    from pyco.dfjm.scenario import Scenario
    from pyco.runners import run_many
    from table2 import BOUNDS

    lo, hi = (np.array(b, float) for b in zip(*(BOUNDS[v] for v in DESIGN_VARIABLES)))
    specs = [Scenario(measured=("m", "h"), parameters={"m": float(m), "h": float(h)}).spec(
        dict(zip(DESIGN_VARIABLES, map(float, x)))) for (m, h), x in zip(X, np.clip(held, lo, hi))]
    f3 = [r.summary.f3 for r in run_many(specs, progress=False)]
    assert scores.at["W.F. (held out)", "median f3"] == pytest.approx(np.median(f3), rel=1e-3)
    assert scores.at["W.F. (held out)", "median regret"] == pytest.approx(np.median(np.array(f3) - s["f3"]), rel=1e-3,
                                                                          abs=1e-6)
    # one set of estimators per GA-PSO replicate, each fitted on that replicate's samples only
    every = pd.read_csv(table4 / "replicates.csv")
    assert len(saved["by_replicate"]) == 2
    for r, fits in enumerate(saved["by_replicate"]):
        own = every[every["replicate"] == r]
        refit = estimators(0.25, 1)["W.F."].fit(own[["m", "h"]].to_numpy(), own[list(DESIGN_VARIABLES)].to_numpy())
        # replicates.csv holds 10 significant digits, so the refit agrees to about that
        np.testing.assert_allclose(fits["W.F."].predict(X), refit.predict(X), rtol=1e-6)


def test_product_estimator_sees_only_m_times_h():
    from pyco.dfjm.estimate import ANNF, OnProduct

    rng = np.random.default_rng(0)
    X = np.column_stack([rng.uniform(0.38, 0.42, 30), rng.uniform(0.057, 0.063, 30)])
    Y = 1000 * (X[:, [0]] * X[:, [1]])
    est = OnProduct(ANNF(hidden=3, seed=1, max_nfev=300)).fit(X, Y)
    a, b = np.array([[0.403, 0.06]]), np.array([[0.4836, 0.05]])  # one product
    assert est.predict(a)[0, 0] == pytest.approx(est.predict(b)[0, 0], rel=1e-12)
    assert est.predict(a)[0, 0] == pytest.approx(1000 * 0.403 * 0.06, rel=1e-2)


@pytest.fixture(scope="module")
def table3(table4, tmp_path_factory):
    out = tmp_path_factory.mktemp("table3")
    proc = subprocess.run([sys.executable, str(ROOT / "studies" / "table3.py"), "--budget", "smoke",
                           "--estimators", str(table4 / "estimators.pkl"), "--out", str(out)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out


def test_a_table3_rerun_with_one_model_leaves_no_other_models_folder(table3, table4, tmp_path):
    """Re-run with --models measured, the earlier run's model_nominal/ stayed beside the new table,
    looking current (third probe): results are published at once, the earlier ones replaced."""
    import shutil

    out = tmp_path / "t3"
    shutil.copytree(table3, out)
    (out / "mine.txt").write_text("mine")
    proc = subprocess.run([sys.executable, str(ROOT / "studies" / "table3.py"), "--budget", "smoke", "--models",
                           "measured", "--estimators", str(table4 / "estimators.pkl"), "--out", str(out)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert not (out / "model_nominal").exists() and (out / "mine.txt").read_text() == "mine"
    assert not (out / ".pyco-incomplete").exists()
    assert json.loads((out / "manifest.json").read_text())["settings"]["models"] == ["measured"]
    assert (out / "table3.csv").read_bytes() == (table3 / "table3.csv").read_bytes()  # the same first model


def test_table3_runs_on_the_estimators(table3):
    t = pd.read_csv(table3 / "table3.csv")
    assert list(t["method"]) == ["ANFIS-PSO", "ANNF", "W.F.", "ANFIS-PSO (m*h)", "ANNF (m*h)", "ARSMC-FBL (point B)",
                                 "ARSMC-FBL (constant, sample at nominal m, h)", "u = 0"]
    for name in ["fig13_theta.png", "fig14_alpha.png", "fig15_control.png", "fig16_phi.png", "fig17_K.png"]:
        assert (table3 / name).stat().st_size > 0
        assert (table3 / "model_nominal" / name).stat().st_size > 0
    # the push at 8 s shows: the constant-coefficient controller settles after it
    b = t.set_index("method").loc["ARSMC-FBL (point B)"]
    assert b["settling_time_theta (with push)"] > 8.0 > b["settling_time_theta (without push)"]
    # a run that did not finish is listed by its status, never with the penalty (1e9) as a value
    for sub in (table3, table3 / "model_nominal"):
        tt = pd.read_csv(sub / "table3.csv")
        for cond in ("with push", "without push"):
            failed = tt[f"status ({cond})"] != "ok"
            assert tt.loc[failed, f"f3 ({cond})"].isna().all() and (tt[f"f3 ({cond})"].dropna() < 1e8).all()
    m = json.loads((table3 / "manifest.json").read_text())
    assert m["settings"]["estimator_names"] == ["ANFIS-PSO", "ANNF", "W.F.", "ANFIS-PSO (m*h)", "ANNF (m*h)"]
    assert m["settings"]["estimators_budget"] == "smoke" and m["settings"]["models"] == ["measured", "nominal"]


def test_table3_shows_each_estimators_f3_over_the_replicate_fits(table3, table4):
    """The noise section: replicate 0's W.F. run re-simulated here from estimators.pkl through the
    study's own loop definition must give the f3 table3.csv lists for it, and the mean and sd the
    table shows are those of the per-replicate f3 values."""
    import pickle

    sys.path.insert(0, str(ROOT / "studies"))
    from table3 import SCHEDULE, cases

    from pyco.blocks import Schedule
    from pyco.dfjm.metrics import metrics
    from pyco.master import Master
    from pyco.plant import Plant
    from pyco.dfjm.scenario import Scenario

    t = pd.read_csv(table3 / "table3.csv").set_index("method")
    est = ["ANFIS-PSO", "ANNF", "W.F.", "ANFIS-PSO (m*h)", "ANNF (m*h)"]
    assert (t.loc[est, "replicate fits"] == 2).all()
    assert (t.drop(index=est)["replicate fits"] == 0).all()  # constant designs have no fits to vary
    with open(table4 / "estimators.pkl", "rb") as f:
        saved = pickle.load(f)
    blocks = cases({"W.F.": saved["by_replicate"][0]["W.F."]}, saved["names"], None, "measured")["W.F."]
    sc = Scenario(controller="none")
    with Plant(sc.plant) as plant:
        res = Master(plant, [*blocks, Schedule(SCHEDULE)]).run(sc.settings())
    assert t.at["W.F.", "f3 replicate 0 (without push)"] == pytest.approx(metrics(res).f3, rel=2e-6)  # %.6g in the csv
    for name in est:
        for cond in ("without push", "with push"):
            f3 = t.loc[name, [f"f3 replicate {r} ({cond})" for r in (0, 1)]].to_numpy(float)
            if np.isfinite(f3).all():
                assert t.at[name, f"f3 over replicates, mean ({cond})"] == pytest.approx(f3.mean(), rel=2e-5)
                assert t.at[name, f"f3 over replicates, sd ({cond})"] == pytest.approx(f3.std(ddof=1), rel=1e-3, abs=1e-3)
    md = (table3 / "table3.md").read_text()
    assert "f3 against the optimiser's noise (2 GA-PSO replicates)" in md
    for name in est:
        assert f"| {name} | " in md.split("optimiser's noise")[1]


def test_table3_uncontrolled_row_is_the_scheduled_plant_typed_in_again(table3):
    """u = 0 under the schedule: f3 = f1 of Eq. 9 integrated piecewise with the same m, h steps."""
    from scipy.integrate import solve_ivp

    sys.path.insert(0, str(ROOT / "studies"))
    from table3 import SCHEDULE

    times = sorted({t for pts in SCHEDULE.values() for t, _ in pts} | {15.0})
    x, ts, xs = DFJM_X0, [], []
    for a, b in zip(times[:-1], times[1:]):
        p = {**DFJM_PARAMS, **{k: [v for t, v in pts if t <= a][-1] for k, pts in SCHEDULE.items()}}
        grid = np.arange(round(a * 1000), round(b * 1000) + 1) / 1000
        sol = solve_ivp(lambda _t, y: dfjm_rhs(y, 0.0, 0.0, p), (a, b), x, method="DOP853", rtol=1e-11, atol=1e-13,
                        t_eval=grid)
        ts.append(sol.t[:-1]), xs.append(sol.y[:, :-1])
        x = sol.y[:, -1]
    t = np.concatenate([*ts, [15.0]])
    y = np.concatenate([*xs, x[:, None]], axis=1)
    f1 = np.trapezoid(np.abs(y[0]), t) + np.trapezoid(np.abs(y[1]), t)
    row = pd.read_csv(table3 / "table3.csv").set_index("method").loc["u = 0"]
    assert float(row["f3 (without push)"]) == pytest.approx(f1, rel=1e-5)


def test_table3_model_condition_matters_when_m_h_change_in_motion(table3):
    """With the steps during the transient and the push, telling the controller m, h changes point B's f3."""
    measured = pd.read_csv(table3 / "table3.csv").set_index("method")
    nominal = pd.read_csv(table3 / "model_nominal" / "table3.csv").set_index("method")
    b = "ARSMC-FBL (point B)"
    for cond in ("without push", "with push"):
        rel = abs(measured.at[b, f"f3 ({cond})"] / nominal.at[b, f"f3 ({cond})"] - 1)
        assert rel > 1e-5, cond  # a step at rest moved it by 2e-8 (ERRATA)
    assert measured.at["u = 0", "f3 (with push)"] == nominal.at["u = 0", "f3 (with push)"]  # no controller, no model


def test_table3_refuses_estimators_of_another_budget(table4, tmp_path):
    import shutil

    shutil.copy(table4 / "estimators.pkl", tmp_path / "estimators.pkl")
    shutil.copy(table4 / "samples.csv", tmp_path / "samples.csv")
    (tmp_path / "summary.json").write_text(json.dumps({"budget": "default"}))
    proc = subprocess.run([sys.executable, str(ROOT / "studies" / "table3.py"), "--budget", "smoke", "--estimators",
                           str(tmp_path / "estimators.pkl"), "--out", str(tmp_path / "t3")], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2 and "built at budget 'default'" in proc.stderr


@pytest.mark.parametrize("missing", ["summary.json", "samples.csv"])
def test_table3_refuses_estimators_without_their_study_beside_them(table4, tmp_path, missing):
    """Without summary.json the budget check was skipped (smoke estimators ran as the default
    budget's); without samples.csv the constant design's nominal row was dropped (third probe)."""
    import shutil

    for name in ("estimators.pkl", "summary.json", "samples.csv"):
        if name != missing:
            shutil.copy(table4 / name, tmp_path / name)
    proc = subprocess.run([sys.executable, str(ROOT / "studies" / "table3.py"), "--budget", "smoke", "--estimators",
                           str(tmp_path / "estimators.pkl"), "--out", str(tmp_path / "t3")], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2 and f"its Table 4 study's {missing} is not beside it" in proc.stderr
    assert not (tmp_path / "t3").exists()


def test_two_studies_in_one_directory_are_refused(table4, tmp_path):
    """Table 3 into Table 4's directory overwrote its manifest (the provenance of its estimators)."""
    proc = subprocess.run([sys.executable, str(ROOT / "studies" / "table3.py"), "--budget", "smoke", "--estimators",
                           str(table4 / "estimators.pkl"), "--out", str(table4)], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2 and "holds a table4 study's results (its manifest.json)" in proc.stderr


def test_table3_without_estimators_says_what_to_run(tmp_path):
    proc = subprocess.run([sys.executable, str(ROOT / "studies" / "table3.py"), "--estimators",
                           str(tmp_path / "none.pkl"), "--out", str(tmp_path)], capture_output=True, text=True)
    assert proc.returncode == 2 and "make study-table4" in proc.stderr
