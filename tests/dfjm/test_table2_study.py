"""The Table 2 study at smoke budget, run as a user runs it; its outputs must agree with each other
and with references computed here independently of the study."""

from __future__ import annotations

import json
import pickle
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

from conftest import ROOT, interruptible
from pyco.dfjm.fronts import bounds_of, coverage, normalised_hypervolume

sys.path.insert(0, str(ROOT / "studies"))


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("table2")
    proc = subprocess.run([sys.executable, str(ROOT / "studies" / "table2.py"), "--budget", "smoke", "--out", str(out),
                           "--workers", "2"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    (out / "stdout.txt").write_text(proc.stdout)
    return out


def test_outputs_exist(study):
    for name in ["front_arsmc-fbl.csv", "front_fbl.csv", "table2.md", "table2.csv", "hypervolume.json",
                 "statistics.json", "statistics.md", "manifest.json", "fig7_pareto.png", "fig8_control.png",
                 "fig9_theta.png", "fig10_alpha.png", "fig11_theta_dot.png", "fig12_alpha_dot.png"]:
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
        assert float(col["f2 integral"]) + float(col["f2 peak"]) == pytest.approx(row["f2"], rel=1e-9)
    fbl = pd.read_csv(study / "front_fbl.csv")
    d = table["D (ours)"]
    assert any(np.isclose(float(d["k1"]), fbl["k1"], rtol=1e-9))


def test_relative_differences_are_against_the_papers_table(study):
    """The 'vs paper' rows divide by the paper's column (typed in here from the paper, not imported)."""
    published = {"A": (0.002804, 3802.9924), "B": (0.005863, 408.2462), "C": (0.003378, 776.6331),
                 "D": (0.004816, 4913.5704)}
    table = pd.read_csv(study / "table2.csv", index_col=0)
    for n, (f1, f2) in published.items():
        col = table[f"{n} (ours)"]
        assert float(col["f1 vs paper"]) == pytest.approx(float(col["f1"]) / f1 - 1, rel=1e-9)
        assert float(col["f2 vs paper"]) == pytest.approx(float(col["f2"]) / f2 - 1, rel=1e-9)


def test_re_simulated_paper_point_b_matches_the_continuous_reference(study):
    """Replaces a check of the paper's constant against itself: the re-simulated B is B's loop."""
    from dfjm.controller_reference import continuous_arsmc

    table = pd.read_csv(study / "table2.csv", index_col=0)
    design = {k: float(table.at[k, "B (paper)"]) for k in ["k1", "k2", "k3", "k4", "lam", "K0", "phi0", "gamma1",
                                                          "gamma2"]}
    f1, f2, _ = continuous_arsmc(design)
    assert float(table.at["f1", "B (paper, re-simulated)"]) == pytest.approx(f1, rel=0.01)
    assert float(table.at["f2", "B (paper, re-simulated)"]) == pytest.approx(f2, rel=0.01)


def test_a_diverged_design_shows_no_objectives(study):
    table = pd.read_csv(study / "table2.csv", index_col=0)
    col = table["D (paper, re-simulated)"]  # the paper's D: its gains fail Routh-Hurwitz
    assert col["status"] == "diverged" and pd.isna(col["f1"]) and pd.isna(col["f2"])
    assert "Did not finish" in (study / "table2.md").read_text()


def test_statistics_recomputed_from_the_fronts(study):
    s = json.loads((study / "hypervolume.json").read_text())
    fa = pd.read_csv(study / "front_arsmc-fbl.csv")[["f1", "f2"]].to_numpy()
    ff = pd.read_csv(study / "front_fbl.csv")[["f1", "f2"]].to_numpy()
    ideal, nadir = bounds_of(fa, ff)
    assert s["hypervolume_normalised"]["arsmc-fbl (vs fbl)"] == pytest.approx(normalised_hypervolume(fa, ideal, nadir))
    assert s["hypervolume_normalised"]["fbl (vs arsmc-fbl)"] == pytest.approx(normalised_hypervolume(ff, ideal, nadir))
    assert s["coverage"]["C(arsmc-fbl, fbl)"] == coverage(fa, ff)
    assert s["coverage"]["C(fbl, arsmc-fbl)"] == coverage(ff, fa)
    assert s["evaluations"]["arsmc-fbl"] == 36
    m = json.loads((study / "manifest.json").read_text())
    assert m["settings"]["seeds"] == [1] and m["settings"]["budget"] == "smoke" and len(m["commit"] or "x" * 40) == 40


def test_the_speed_line_is_the_searches_own_steps_against_floors_measured_in_the_run(study):
    """The study reports its wall time against the FMU's floor: the steps must be what the searches
    simulated (every run of the archive, to its stop), the floors that count times each measured
    cost / workers, recomputed here; and both costs come from this run's own measurement."""
    s = json.loads((study / "hypervolume.json").read_text())["speed"]
    assert s["runs"] == 72 and s["workers"] == 2  # 36 evaluations per controller at smoke budget
    assert 0 < s["steps"] <= 72 * 15000 and s["steps"] > 36 * 15000  # most runs finish their 15 s
    assert s["floor_seconds"] == pytest.approx(s["steps"] * s["fmu_c_loop_us"] * 1e-6 / 2, rel=1e-3)
    assert s["closed_floor_seconds"] == pytest.approx(s["steps"] * s["fmu_c_loop_closed_us"] * 1e-6 / 2, rel=1e-3)
    assert s["ratio_to_floor"] == pytest.approx(s["tuning_seconds"] / s["floor_seconds"], rel=2e-2)
    assert 0.01 < s["fmu_c_loop_us"] < 100 and 0.01 < s["fmu_c_loop_closed_us"] < 100
    assert "FMU-bound floor" in (study / "stdout.txt").read_text()


def test_table2_says_what_it_was_made_under(study):
    """--readings gradient or --g 9.81 changed every number of the unmarked columns, and the table
    never said so (third probe)."""
    md = (study / "table2.md").read_text()
    assert ("Made under the errata reading of the phi law (the unmarked columns), Table 1's g = -9.81 "
            "(the hanging link), plant DFJM.fmu.") in md


def test_statistics_md_says_n_and_shows_no_spread_for_one_seed(study):
    """One seed printed "1.091 +/- 0": a spread of nothing. n is the number of seeds with a value."""
    md = (study / "statistics.md").read_text()
    assert "| measure | n | seed 1 |" in md and "+/- 0" not in md and "mean +/- sd |" not in md
    stats = json.loads((study / "statistics.json").read_text())
    value = stats["per_seed"]["1"]["C(arsmc-fbl, fbl)"]
    assert f"| C(arsmc-fbl, fbl) | 1 | {value:.4g} |" in md


def test_table2_md_rows_have_units_and_four_digits(study):
    md = (study / "table2.md").read_text()
    table = pd.read_csv(study / "table2.csv", index_col=0)
    for row in ("f1 [rad·s]", "f2 [rad/s³ + rad/s⁴] (on βu)", "f2_volts [V·s + V] (on u)",
                "f2 integral ∫|βu| dt [rad/s³]", "f2 peak max|βu| [rad/s⁴]", "settling_time_theta [s]",
                "overshoot_alpha [rad]"):
        assert f"| {row} |" in md, row
    line = next(ln for ln in md.splitlines() if ln.startswith("| f1 [rad·s] |"))
    assert line.split(" | ")[1] == f"{float(table.at['f1', 'A (ours)']):.4g}"
    assert "2 % of π/180 rad" in md
    assert "row" in table.index.name and "f1" in table.index  # the csv keeps its names and every digit


def test_figure_titles_say_what_was_run():
    from table2 import BUDGETS, figure_note

    note = figure_note("smoke", BUDGETS["smoke"], [1], ["errata"], None)
    assert note == ("budget smoke: population 12 x 3 generations, seed 1, errata reading, g = -9.81 (Table 1, the "
                    "hanging link)")
    note = figure_note("default", BUDGETS["default"], [3, 4], ["errata", "gradient"], 9.81)
    assert "seed 3 (of seeds 3, 4)" in note and "also tuned: gradient" in note
    assert "g = +9.81 in plant and model" in note


def test_pareto_labels_avoid_the_data_points():
    """'B published' sat on FBL front squares: _place_labels avoided only other labels."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from table2 import _place_labels

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.set_xscale("log")
    ax.set_yscale("log")
    rng = np.random.default_rng(0)
    # a dense cloud right of and above the mark, where the first offset would put its label
    cloud = np.column_stack([0.0058 * (1 + rng.uniform(0.0, 0.4, 300)), 408 * (1 + rng.uniform(0.0, 0.5, 300))])
    ax.plot(cloud[:, 0], cloud[:, 1], "s", ms=3)
    ax.plot(0.0058, 408, "D")
    ax.set_xlim(0.003, 0.02)
    ax.set_ylim(200, 1000)
    _place_labels(ax, fig, [(0.0058, 408, "B published", "tab:red", False)], cloud.tolist())
    fig.canvas.draw()
    box = ax.texts[0].get_window_extent()
    px = ax.transData.transform(cloud)
    inside = (px[:, 0] > box.x0) & (px[:, 0] < box.x1) & (px[:, 1] > box.y0) & (px[:, 1] < box.y1)
    assert not inside.any()
    plt.close(fig)


def test_the_end_of_the_study_prints_table2(study):
    out = (study / "stdout.txt").read_text()
    table = pd.read_csv(study / "table2.csv", index_col=0)
    assert "Table 2" in out
    line = next(ln for ln in out.splitlines() if ln.startswith("B (ours) "))
    assert f"{float(table.at['f1', 'B (ours)']):.6g}" in line


def test_readme_claim_controlled_designs_do_not_all_settle_faster_than_u0(study):
    """The old README said every controlled design settles faster than u = 0; the paper's A never settles."""
    table = pd.read_csv(study / "table2.csv", index_col=0)
    u0 = float(table.at["settling_time_theta", "u = 0"])
    assert 1.0 < u0 < 1.3  # the hanging link settles by itself in about 1.2 s
    assert float(table.at["settling_time_theta", "A (paper, re-simulated)"]) == 15.0


def _run(out, *extra):
    proc = subprocess.run([sys.executable, str(ROOT / "studies" / "table2.py"), "--budget", "smoke", "--out", str(out),
                           *extra], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads((out / "hypervolume.json").read_text())


def _fronts_equal(a, b):
    for c in ("arsmc-fbl", "fbl"):
        assert (a / f"front_{c}.csv").read_bytes() == (b / f"front_{c}.csv").read_bytes()


def test_an_interrupted_study_resumes_to_the_same_result(study, tmp_path):
    """Ctrl-C once a checkpoint exists, then the same command with --resume: the same fronts, byte for
    byte. (Checkpoints are written at most every 5 s and at a search's end, so at smoke budget the
    signal lands in the FBL search after ARSMC-FBL's checkpoint; interruptions inside a search are
    tests/optim/test_checkpoint.py's and --stop-after's.)"""
    cmd = [sys.executable, str(ROOT / "studies" / "table2.py"), "--budget", "smoke", "--out", str(tmp_path),
           "--workers", "1"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=interruptible)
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


def test_the_searches_in_turn_find_the_same_fronts(study, tmp_path):
    """The study runs a seed's searches at once (threads sharing the workers); one after the other
    (--in-turn, as before) each must find exactly the same, since each keeps its own random state."""
    _run(tmp_path, "--in-turn")
    _fronts_equal(study, tmp_path)
    assert (study / "table2.csv").read_bytes() == (tmp_path / "table2.csv").read_bytes()


@pytest.mark.parametrize("way", [[], ["--in-turn"]], ids=["together", "in-turn"])
def test_stop_after_stops_every_search_after_its_own_generation(tmp_path, way):
    """--stop-after N: each search (not only the first to get there) stops after generation N."""
    proc = subprocess.run([sys.executable, str(ROOT / "studies" / "table2.py"), "--budget", "smoke", "--out",
                           str(tmp_path), "--population", "4", "--generations", "3", "--stop-after", "2", *way],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("stopped after generation 2 of 3 (arsmc-fbl), generation 2 of 3 (fbl) as asked"), last
    for label in ("arsmc-fbl", "fbl"):  # each checkpoint holds its search's generation 2
        assert pickle.loads((tmp_path / f"checkpoint_{label}.pkl").read_bytes())["state"]["generations_done"] == 2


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


def test_a_stop_the_checkpoint_has_reached_runs_nothing_and_tables_g_is_the_default(small_checkpoint):
    """--stop-after 1 on a checkpoint at generation 1 ran generation 2 and said it stopped 'as asked'
    after it (now: stops at once, the checkpoint untouched; a review: refusing it blocked a search
    still behind); --g -9.81 (Table 1's own) was refused as another study's setting (third probe)."""
    before = {c: (small_checkpoint / f"checkpoint_{c}.pkl").read_bytes() for c in ("arsmc-fbl", "fbl")}
    proc = subprocess.run([sys.executable, str(ROOT / "studies" / "table2.py"), "--budget", "smoke", "--out",
                           str(small_checkpoint), *SMALL, "--stop-after", "1", "--resume"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("stopped after generation 1 of 2 (arsmc-fbl), generation 1 of 2 (fbl) as asked"), last
    assert before == {c: (small_checkpoint / f"checkpoint_{c}.pkl").read_bytes() for c in ("arsmc-fbl", "fbl")}
    proc = subprocess.run([sys.executable, str(ROOT / "studies" / "table2.py"), "--budget", "smoke", "--out",
                           str(small_checkpoint), *SMALL, "--g", "-9.81", "--stop-after", "1"],
                          capture_output=True, text=True, timeout=600)  # a fresh start of the same study
    assert proc.returncode == 0, proc.stderr[-2000:]


def test_a_refused_resume_names_the_innermost_difference(small_checkpoint):
    """Another g was shown as the whole scenario cut off at 60 characters, before g (third probe)."""
    line = _refused(small_checkpoint, *SMALL, "--g", "9.81", "--resume")
    assert "scenario.parameters.g absent there, 9.81 here" in line and "scenario.model.g absent there, 9.81 here" in line


def test_resume_of_another_budget_is_refused(small_checkpoint):
    line = _refused(small_checkpoint, "--workers", "1", "--budget", "default", "--resume")
    assert 'budget "smoke" there, "default" here' in line and "population 4 there, 100 here" in line


def test_a_finished_study_resumed_with_more_generations_ends_as_a_fresh_run_of_them(tmp_path):
    """--resume --generations 3 on a study that ran 2: each search runs one more generation, and the
    fronts, table and statistics are a fresh 3-generation study's, byte for byte; fewer generations
    than a checkpoint has done is refused in one line."""
    small = ["--workers", "1", "--population", "4"]
    _run(tmp_path / "longer", *small, "--generations", "2")
    proc = subprocess.run([sys.executable, str(ROOT / "studies" / "table2.py"), "--budget", "smoke", "--out",
                           str(tmp_path / "longer"), *small, "--generations", "3", "--resume"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "arsmc-fbl: resumed at generation 2 of 3" in proc.stdout and "fbl: resumed at generation 2 of 3" in proc.stdout
    _run(tmp_path / "fresh", *small, "--generations", "3")
    _fronts_equal(tmp_path / "longer", tmp_path / "fresh")
    for name in ("table2.csv", "statistics.json"):
        assert (tmp_path / "longer" / name).read_bytes() == (tmp_path / "fresh" / name).read_bytes()
    line = _refused(tmp_path / "longer", *small, "--generations", "2", "--resume")
    assert line.startswith("table2: error: checkpoint ") and "has 3 generations done, more than the 2 asked for" in line


def test_resume_without_a_checkpoint_is_a_fresh_study_and_says_so(tmp_path):
    """--resume where nothing was checkpointed starts afresh, so its wall time is a whole study's and
    the speed line compares it with the floor (it said 'a resumed study' before)."""
    proc = subprocess.run([sys.executable, str(ROOT / "studies" / "table2.py"), "--budget", "smoke", "--out",
                           str(tmp_path), *SMALL, "--resume"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "arsmc-fbl: no checkpoint to resume in" in proc.stdout
    speed = json.loads((tmp_path / "hypervolume.json").read_text())["speed"]
    assert "ratio_to_floor" in speed and "FMU-bound floor" in speed["line"], speed


@pytest.mark.slow
def test_results_are_one_finished_runs_never_a_mix(tmp_path):
    """A re-run stopped half way leaves the earlier results byte for byte (it wrote new fronts
    beside the old table before); a finished re-run with fewer readings and seeds removes the
    earlier run's fronts it does not replace, and only those (checkpoints stay for --resume)."""
    out = tmp_path / "out"
    _run(out, *SMALL, "--readings", "errata,gradient", "--seeds", "1,2")
    manifest = json.loads((out / "manifest.json").read_text())
    listed = manifest["files"]
    assert "front_arsmc-fbl-gradient.csv" in listed and "seed_2/front_fbl.csv" in listed
    on_disk = sorted(p.relative_to(out).as_posix() for p in out.rglob("*")
                     if p.is_file() and not p.name.startswith((".", "checkpoint_")))
    assert listed == on_disk
    before = {f: (out / f).read_bytes() for f in listed}
    (out / "notes.txt").write_text("mine")  # the user's own files: never touched, even named like a front
    (out / "front_arsmc-fbl-mybackup.csv").write_text("mine")

    stopped = subprocess.run([sys.executable, str(ROOT / "studies" / "table2.py"), "--budget", "smoke", "--out",
                              str(out), *SMALL, "--stop-after", "1"], capture_output=True, text=True, timeout=600)
    assert stopped.returncode == 0 and "stopped after generation 1 of 2" in stopped.stderr, stopped.stderr[-2000:]
    assert {f: (out / f).read_bytes() for f in listed} == before

    _run(out, *SMALL)
    now = json.loads((out / "manifest.json").read_text())["files"]
    assert "front_arsmc-fbl-gradient.csv" not in now and not (out / "front_arsmc-fbl-gradient.csv").exists()
    assert not (out / "seed_2").exists()  # its fronts removed, its checkpoints by the fresh start
    assert (out / "notes.txt").read_text() == "mine" and (out / "checkpoint_fbl.pkl").exists()
    assert (out / "front_arsmc-fbl-mybackup.csv").read_text() == "mine"
    assert not (out / ".pyco-incomplete").exists()
    import table2  # every file it published is named in its own list of results (what re-runs replace)

    assert set(now) == {p.relative_to(out).as_posix() for pattern in table2.RESULT_FILES for p in out.glob(pattern)}
    table = pd.read_csv(out / "table2.csv", index_col=0)
    assert not any("gradient" in c for c in table.columns)


def test_a_study_whose_every_run_fails_ends_with_its_table_and_says_so(tmp_path):
    """g = 1e5 (gravity no design holds): every run diverges. The study ended in a traceback from
    the statistics of two empty fronts; it now writes its table of statuses, strict JSON (null, not
    NaN) and one line naming the searches without a front."""
    proc = subprocess.run([sys.executable, str(ROOT / "studies" / "table2.py"), "--budget", "smoke", "--out",
                           str(tmp_path), "--workers", "1", "--population", "4", "--generations", "1", "--g", "1e5"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "no front for arsmc-fbl, fbl: every run of those searches failed" in proc.stdout

    def refuse(name):
        raise AssertionError(f"not strict JSON: {name}")

    for name in ("statistics.json", "hypervolume.json"):
        json.loads((tmp_path / name).read_text(), parse_constant=refuse)
    table = pd.read_csv(tmp_path / "table2.csv", index_col=0)
    assert set(table.loc["status"].dropna()) <= {"diverged", "-"} and "u = 0" in table.columns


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


@pytest.mark.slow
def test_gradient_reading_and_seeds_at_smoke_budget(study, tmp_path):
    """--readings errata,gradient --seeds 1,2: the gradient reading gets its own front and columns,
    the second seed its own folder, and the statistics cover both seeds."""
    s = _run(tmp_path, "--workers", "2", "--generations", "2", "--readings", "errata,gradient", "--seeds", "1,2")
    assert set(s["evaluations"]) == {"arsmc-fbl", "arsmc-fbl-gradient", "fbl"}
    assert (tmp_path / "front_arsmc-fbl-gradient.csv").exists() and (tmp_path / "seed_2" / "front_fbl.csv").exists()
    table = pd.read_csv(tmp_path / "table2.csv", index_col=0)
    assert "B (ours, gradient)" in table.columns and "B (paper, re-simulated, gradient)" in table.columns
    stats = json.loads((tmp_path / "statistics.json").read_text())
    assert stats["seeds"] == [1, 2] and set(stats["per_seed"]) == {"1", "2"}
    vals = [stats["per_seed"][k]["C(arsmc-fbl, fbl)"] for k in ("1", "2")]
    assert stats["mean"]["C(arsmc-fbl, fbl)"] == pytest.approx(np.mean(vals))
    md = (tmp_path / "statistics.md").read_text()
    assert "| measure | n | mean +/- sd | seed 1 | seed 2 |" in md and "| C(arsmc-fbl, fbl) | 2 | " in md


def test_bad_readings_are_refused_in_one_line(tmp_path):
    proc = subprocess.run([sys.executable, str(ROOT / "studies" / "table2.py"), "--budget", "smoke", "--out",
                           str(tmp_path), "--readings", "errata,nope"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "unknown --readings 'nope'" in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.parametrize("args, words", [
    (["--g", "nan"], "--g must be finite, got nan"),  # was: every run failed, then a ZeroDivisionError
    (["--seeds", "-1"], "seeds must be 0 or more, got -1"),  # was: numpy's ValueError traceback
    (["--plant", str(ROOT / "fmus" / "Pendulum.fmu")], "not a DFJM plant this study can run (block ARSMCController "
                                                       "reads 'theta'"),  # was: a WiringError traceback
    (["--plant", str(ROOT / "README.md")], "README.md is not an FMU: it is not a zip archive"),
    (["--scheduler", "notanaddress"], "--scheduler 'notanaddress' is not a scheduler address"),
    # each of these ran with one of the two options silently unused
    (["--seeds", "1,2", "--seed", "2"], "give --seed or --seeds, not both"),
    (["--scheduler", "tcp://127.0.0.1:1", "--workers", "1"], "--workers and --scheduler exclude each other"),
    (["--generations", "2", "--stop-after", "2"], "--stop-after 2: the searches end after generation 2 anyway"),
])
def test_bad_options_are_one_line_before_anything_runs(tmp_path, args, words):
    line = _refused(tmp_path / "out", *args)
    assert line.startswith("table2.py: error: ") and words in line, line  # argparse's own prefix
    assert not (tmp_path / "out").exists()
