"""`pyco tune` as a user runs it: the front agrees with an independent loop, bad studies fail first.

The independent loop drives the plant FMU with fmpy's own FMU2Slave and a PID typed from the
issue's formula, and computes the objectives with numpy's trapezoid: none of pyco's master,
blocks or metrics is involved.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from .independent import fmpy_run, pid_law, scipy_run

ROOT = Path(__file__).resolve().parents[2]
ISSUE_STUDY = """\
[plant]
fmu = "fmus/Pendulum.fmu"            # relative to the study file
parameters = { b = 0.1 }             # optional, set before each run
[scenario]
stop_time = 5.0
step = 0.01
reference = { output = "phi", kind = "step", value = 0.5, at = 0.0 }
[controller]
kind = "pid"                         # pid | state-feedback | lqr | "package.module:BlockClass"
measure = "phi"
actuate = "tau"
limits = [-2.0, 2.0]                 # actuator saturation (optional)
[variables]                          # design variables: name = [lower, upper]
kp = [0.0, 50.0]
ki = [0.0, 20.0]
kd = [0.0, 5.0]
[objectives]
minimise = ["iae", "effort"]
[optimiser]
algorithm = "nsga2"                  # any pymoo algorithm you wire in; nsga2 at least
population = 40
generations = 30
seed = 1
"""


def pyco(*args, cwd=None):
    """The command as a user runs it, in a process of its own."""
    return subprocess.run([sys.executable, "-m", "pyco", *map(str, args)], capture_output=True, text=True, cwd=cwd)


def pyco_here(*args) -> int:
    """The same main() in this process (no start-up cost), for the tests that run many commands."""
    from pyco.cli import main

    return main([str(a) for a in args])


def independent_pid_run(fmu: Path, params: dict, kp, ki, kd, r_value, stop, h, lo, hi):
    """The closed loop by hand: fmpy's FMU2Slave, the issue's PID formula, numpy's trapezoid."""
    return fmpy_run(params, pid_law(kp, ki, kd, h, lo, hi), r_value, stop, h, fmu=fmu)


@pytest.fixture(scope="module")
def pendulum_smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("tune") / "pendulum"
    res = pyco("tune", ROOT / "studies" / "tune_pendulum.toml", "--budget", "smoke", "--out", out)
    assert res.returncode == 0, res.stderr
    return out, res


def test_every_front_point_agrees_with_an_independent_loop(pendulum_smoke):
    out, _ = pendulum_smoke
    front = pd.read_csv(out / "front.csv")
    assert list(front.columns) == ["kp", "ki", "kd", "iae", "effort"]
    assert len(front) >= 3
    for row in front.itertuples():
        ref = independent_pid_run(ROOT / "fmus" / "Pendulum.fmu", {"b": 0.1, "phi0": 0.0}, row.kp, row.ki, row.kd,
                                  r_value=0.5, stop=5.0, h=0.01, lo=-2.0, hi=2.0)
        assert row.iae == pytest.approx(ref["iae"], rel=1e-9)
        assert row.effort == pytest.approx(ref["effort"], rel=1e-9)


@pytest.mark.slow
def test_worker_processes_give_the_same_front(pendulum_smoke, tmp_path):
    out, _ = pendulum_smoke
    res = pyco("tune", ROOT / "studies" / "tune_pendulum.toml", "--budget", "smoke", "--out", tmp_path, "--workers", 2)
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "front.csv").read_bytes() == (out / "front.csv").read_bytes()


def test_outputs_of_a_study(pendulum_smoke):
    out, res = pendulum_smoke
    assert f"results in {out}" in res.stdout
    ev = pd.read_csv(out / "evaluations.csv")
    assert len(ev) == 8 * 3 and set(ev["status"]) == {"ok"}  # the smoke budget: 8 designs x 3 generations
    assert list(ev["generation"].unique()) == [0, 1, 2]
    front = pd.read_csv(out / "front.csv")
    # the front is the non-dominated part of the finished evaluations, checked by hand
    F = ev[["iae", "effort"]].to_numpy()
    nd = [i for i in range(len(F)) if not any((F[j] <= F[i]).all() and (F[j] < F[i]).any() for j in range(len(F)))]
    assert sorted(map(tuple, F[nd])) == sorted(map(tuple, front[["iae", "effort"]].to_numpy()))
    picked = pd.read_csv(out / "picked.csv")
    assert list(picked["point"]) == ["least_iae", "least_effort", "knee", "open loop"]
    assert picked.loc[0, "iae"] == front["iae"].min() and picked.loc[1, "effort"] == front["effort"].min()
    # the open loop holds tau = 0 from phi = 0: e = 0.5 throughout
    assert picked.loc[3, "iae"] == pytest.approx(2.5, rel=1e-12) and picked.loc[3, "effort"] == 0
    info = json.loads((out / "study.json").read_text())
    import fmpy

    assert info["plant"]["guid"] == fmpy.read_model_description(str(ROOT / "fmus" / "Pendulum.fmu")).guid
    import hashlib

    assert info["plant"]["sha256"] == hashlib.sha256((ROOT / "fmus" / "Pendulum.fmu").read_bytes()).hexdigest()
    assert info["seed"] == 1 and info["budget"] == {"name": "smoke", "population": 8, "generations": 3}
    assert info["study"]["variables"][0] == {"name": "kp", "lower": 0.0, "upper": 50.0, "log": False}
    report = (out / "report.md").read_text()
    assert "![front](front.png)" in report and "24 runs, 0 failed" in report
    for png in ("front.png", "response.png"):
        assert (out / png).stat().st_size > 20_000


def test_the_issue_study_runs_as_written(tmp_path):
    (tmp_path / "fmus").mkdir()
    shutil.copy(ROOT / "fmus" / "Pendulum.fmu", tmp_path / "fmus")
    shutil.copy(ROOT / "fmus" / "Pendulum.toml", tmp_path / "fmus")
    (tmp_path / "study.toml").write_text(ISSUE_STUDY)
    assert pyco_here("tune", tmp_path / "study.toml", "--budget", "smoke", "--out", tmp_path / "out") == 0
    front = pd.read_csv(tmp_path / "out" / "front.csv")
    assert list(front.columns) == ["kp", "ki", "kd", "iae", "effort"] and len(front) > 0
    # the FMU's own names when no role file is beside it: the same signals, the same front
    (tmp_path / "fmus" / "Pendulum.toml").unlink()
    assert pyco_here("tune", tmp_path / "study.toml", "--budget", "smoke", "--out", tmp_path / "out2") == 0
    pd.testing.assert_frame_equal(front, pd.read_csv(tmp_path / "out2" / "front.csv"))


def _study(tmp_path, text: str) -> Path:
    p = tmp_path / "bad.toml"
    p.write_text(text)
    return p


BAD = [
    ("missing plant", ('fmu = "fmus/Pendulum.fmu"', 'fmu = "fmus/Nothing.fmu"'), "no such file"),
    ("not an FMU", ('fmu = "fmus/Pendulum.fmu"', 'fmu = "fmus/Pendulum.toml"'), "not an FMU"),
    ("bounds reversed", ("kp = [0.0, 50.0]", "kp = [50.0, 0.0]"), "bounds reversed"),
    ("unknown output", ('measure = "phi"', 'measure = "phii"'), "'phii' is not a plant output"),
    ("unknown input", ('actuate = "tau"', 'actuate = "torque"'), "'torque' is not a plant input"),
    ("unknown variable", ("kd = [0.0, 5.0]", "kdd = [0.0, 5.0]"), "'kdd'"),
    ("unknown objective", ('minimise = ["iae", "effort"]', 'minimise = ["iae", "energy"]'), "'energy'"),
    ("unknown parameter", ("parameters = { b = 0.1 }", "parameters = { bb = 0.1 }"), "'bb'"),
    ("zero population", ("population = 40", "population = 0"), "population must be at least 2"),
    ("negative generations", ("generations = 30", "generations = -3"), "generations must be at least 1"),
    ("text population", ("population = 40", 'population = "many"'), "population must be a whole number"),
    ("unknown algorithm", ('algorithm = "nsga2"', 'algorithm = "magic"'), "not wired in"),
    ("off-grid horizon", ("stop_time = 5.0", "stop_time = 5.005"), "not a whole number of steps"),
    ("unknown kind", ('kind = "pid"', 'kind = "fuzzy"'), "not one of pid"),
    ("user block not importable", ('kind = "pid"', 'kind = "no_such_module:Block"'), "cannot import"),
]


BAD.append(("unknown interface", ("parameters = { b = 0.1 }", 'parameters = { b = 0.1 }\ninterface = "fmi"'),
            'interface must be "cs" (Co-Simulation) or "me"'))
BAD.append(("garbage FMU", ('fmu = "fmus/Pendulum.fmu"', 'fmu = "fmus/Garbage.fmu"'), "not a zip archive"))
BAD.append(("set twice", ("parameters = { b = 0.1 }             # optional, set before each run\n[scenario]",
                         "parameters = { b = 0.1, phi0 = 0.0 }\n[scenario]\ninitial_state = { phi = 0.3 }"),
            "phi0 is set twice, as parameter 'phi0' and as initial state 'phi'"))
# found by a hostile probe: each ran, and measured something else than it said
BAD.append(("off-grid step time", ('kind = "step", value = 0.5, at = 0.0', 'kind = "step", value = 0.5, at = 0.005'),
            "at = 0.005 is not a whole number of steps of 0.01"))
BAD.append(("step at the end", ('kind = "step", value = 0.5, at = 0.0', 'kind = "step", value = 0.5, at = 4.99'),
            "leaves less than two steps before stop_time"))
BAD.append(("from on a constant", ('kind = "step", value = 0.5, at = 0.0', 'kind = "constant", value = 0.5, from = 1.0'),
            'from applies to kind = "step" only'))
BAD.append(("huge population", ("population = 40", "population = 100000000000"),
            "population must be at most 1000000, got 100000000000"))  # was a MemoryError traceback in pymoo
BAD.append(("text parameter", ("parameters = { b = 0.1 }", 'parameters = { b = "high" }'), "parameters.b must be a number"))


@pytest.mark.parametrize("name,change,message", BAD, ids=[b[0] for b in BAD])
def test_a_bad_study_fails_before_any_run_with_one_line(tmp_path, capsys, name, change, message):
    from pyco.cli import main  # in this process: the same main() as `python -m pyco`, without the start-up

    (tmp_path / "fmus").mkdir()
    for f in ("Pendulum.fmu", "Pendulum.toml"):
        shutil.copy(ROOT / "fmus" / f, tmp_path / "fmus")
    (tmp_path / "fmus" / "Garbage.fmu").write_text("not a zip archive")
    old, new = change
    assert old in ISSUE_STUDY
    study = _study(tmp_path, ISSUE_STUDY.replace(old, new))
    out = tmp_path / "out"
    assert main(["tune", str(study), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pyco tune: error: "), err
    assert message in lines[0]
    assert not out.exists()  # nothing ran


def test_a_parameter_outside_its_declared_range_fails_before_any_run(tmp_path, capsys):
    """b declared max 1 in a copy of the pendulum: refused while the study loads, before the output
    folder exists, without advice that applies to pyco tune's command line (it has no such option)."""
    import zipfile

    from pyco.cli import main

    (tmp_path / "fmus").mkdir()
    with zipfile.ZipFile(ROOT / "fmus" / "Pendulum.fmu") as src, \
            zipfile.ZipFile(tmp_path / "fmus" / "Pendulum.fmu", "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == "modelDescription.xml":
                data = data.replace(b'<Real unit="N.m.s/rad" start="0.02"/>', b'<Real unit="N.m.s/rad" start="0.02" max="1"/>')
                assert b'max="1"' in data
            dst.writestr(info, data)
    shutil.copy(ROOT / "fmus" / "Pendulum.toml", tmp_path / "fmus")
    study = _study(tmp_path, ISSUE_STUDY.replace("parameters = { b = 0.1 }", "parameters = { b = 5.0 }"))
    out = tmp_path / "out"
    assert main(["tune", str(study), "--out", str(out)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pyco tune: error: [plant] parameters: "), lines
    assert "outside its declared range [, 1]" in lines[0] and "allow" not in lines[0]
    assert not out.exists()


def test_a_nonsense_budget_fails_with_one_line(tmp_path):
    res = pyco("tune", ROOT / "studies" / "tune_pendulum.toml", "--budget", "huge", "--out", tmp_path / "out")
    assert res.returncode == 2 and res.stderr.strip() == "pyco tune: error: budget must be one of smoke, default, got 'huge'"
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("args, words", [
    (["--stop-after", "3"], "--stop-after must be from 1 to 2 (the search ends after generation 3 anyway), got 3"),
    (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "--workers and --scheduler exclude each other"),
])
def test_options_that_would_go_unused_fail_with_one_line(tmp_path, args, words):
    """Both ran before with the option silently unused (a stop after the last generation, the worker
    count beside a cluster that has its own)."""
    res = pyco("tune", ROOT / "studies" / "tune_pendulum.toml", "--budget", "smoke", "--out", tmp_path / "out", *args)
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1 and words in res.stderr, res.stderr
    assert not (tmp_path / "out").exists()


def test_a_missing_study_file_fails_with_one_line(tmp_path):
    res = pyco("tune", tmp_path / "nothing.toml")
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1 and "no such study file" in res.stderr


UNSTABLE = """\
[plant]
fmu = "{fmu}"
parameters = {{ phi0 = 3.441592653589793 }}
[scenario]
stop_time = 2.0
step = 0.01
reference = {{ output = "phi", kind = "step", from = 3.441592653589793, value = 3.141592653589793 }}
bound = 4.5
[controller]
kind = "pid"
measure = "phi"
actuate = "tau"
limits = [-0.6, 0.6]
[variables]
kp = [0.0, 10.0]
kd = [0.0, 1.0]
[objectives]
minimise = ["iae", "peak_u"]
[optimiser]
population = 10
generations = 2
seed = 3
"""


def test_an_open_loop_unstable_plant_counts_its_failed_designs(tmp_path, capsys):
    """The inverted pendulum: weak designs let it fall (|phi| > 4.5 rad), are penalised and counted."""
    study = _study(tmp_path, UNSTABLE.format(fmu=ROOT / "fmus" / "Pendulum.fmu"))
    assert pyco_here("tune", study, "--out", tmp_path / "out") == 0
    stdout = capsys.readouterr().out
    ev = pd.read_csv(tmp_path / "out" / "evaluations.csv")
    failed = ev[ev["status"] != "ok"]
    assert 0 < len(failed) < len(ev)
    assert set(failed["status"]) == {"diverged"} and (failed["iae"] == 1e9).all()
    assert failed["message"].str.contains("left the bound").all()
    front = pd.read_csv(tmp_path / "out" / "front.csv")
    assert len(front) and not set(map(tuple, front[["kp", "kd"]].to_numpy())) & set(
        map(tuple, failed[["kp", "kd"]].to_numpy()))
    report = (tmp_path / "out" / "report.md").read_text()
    assert f"{len(ev)} runs, {len(failed)} failed" in report and f"{len(failed)} diverged" in report
    assert f"{len(failed)} failed" in stdout


def test_resume_continues_a_search_to_the_same_result(pendulum_smoke, tmp_path, capsys):
    full, _ = pendulum_smoke
    study = ROOT / "studies" / "tune_pendulum.toml"
    # the same search stopped after 2 of its 3 generations, then resumed
    part = tmp_path / "part"
    assert pyco_here("tune", study, "--budget", "smoke", "--out", part, "--stop-after", "2") == 0
    assert "stopped after 2 of 3 generations" in capsys.readouterr().out
    assert not (part / "front.csv").exists()
    assert pyco_here("tune", study, "--budget", "smoke", "--out", part, "--resume") == 0
    for name in ("front.csv", "evaluations.csv"):
        pd.testing.assert_frame_equal(pd.read_csv(full / name), pd.read_csv(part / name))
    assert len(pd.read_csv(part / "evaluations.csv")) == 24


def test_a_finished_search_resumed_with_more_generations_ends_as_a_fresh_run_of_them(pendulum_smoke, tmp_path,
                                                                                      capsys):
    """The study's smoke budget raised from 2 to 3 generations after it ran, then --resume: one more
    generation, and the same front and evaluations as the 3-generation search run at once."""
    full, _ = pendulum_smoke
    text = (ROOT / "studies" / "tune_pendulum.toml").read_text().replace(
        '"../fmus/Pendulum.fmu"', f'"{ROOT / "fmus" / "Pendulum.fmu"}"')
    study, out = tmp_path / "tune_pendulum.toml", tmp_path / "out"
    study.write_text(text + "[optimiser.smoke]\npopulation = 8\ngenerations = 2\n")
    assert pyco_here("tune", study, "--budget", "smoke", "--out", out) == 0
    assert len(pd.read_csv(out / "evaluations.csv")) == 16
    study.write_text(text + "[optimiser.smoke]\npopulation = 8\ngenerations = 3\n")
    capsys.readouterr()
    assert pyco_here("tune", study, "--budget", "smoke", "--out", out, "--resume") == 0
    for name in ("front.csv", "evaluations.csv"):
        pd.testing.assert_frame_equal(pd.read_csv(full / name), pd.read_csv(out / name))


@pytest.mark.slow
def test_a_model_exchange_study_agrees_with_scipy(tmp_path):
    """Issue 10's third example (studies/tune_pendulum_me.toml): the plant as Model Exchange, which
    pyco integrates itself; every front point against the ODE solved by scipy."""
    study = ROOT / "studies" / "tune_pendulum_me.toml"
    res = pyco("tune", study, "--budget", "smoke", "--out", tmp_path)
    assert res.returncode == 0, res.stderr
    info = json.loads((tmp_path / "study.json").read_text())
    assert info["study"]["plant"]["interface"] == "me"
    front = pd.read_csv(tmp_path / "front.csv")
    assert list(front.columns) == ["kp", "ki", "kd", "iae", "effort"] and len(front) >= 3
    for row in front.itertuples():
        ref = scipy_run({"b": 0.1, "phi0": 0.0}, pid_law(row.kp, row.ki, row.kd, h=0.01, lo=-2.0, hi=2.0),
                        r_value=0.5, stop=5.0, h=0.01)
        assert row.iae == pytest.approx(ref["iae"], rel=1e-7)
        assert row.effort == pytest.approx(ref["effort"], rel=1e-7)


@pytest.mark.parametrize("stop, step, at", [(1.0, 0.1, 0.8), (5.0, 0.01, 4.98), (0.3, 0.1, 0.1)])
def test_a_step_exactly_two_steps_before_the_end_is_accepted(tmp_path, stop, step, at):
    """'at least two steps': compared without a tolerance, 1 - 0.8 < 2 * 0.1 refused it (review)."""
    from pyco.tune.study import load_study

    (tmp_path / "fmus").mkdir()
    for f in ("Pendulum.fmu", "Pendulum.toml"):
        shutil.copy(ROOT / "fmus" / f, tmp_path / "fmus")
    text = (ISSUE_STUDY.replace("stop_time = 5.0", f"stop_time = {stop}").replace("step = 0.01", f"step = {step}")
            .replace('kind = "step", value = 0.5, at = 0.0', f'kind = "step", value = 0.5, at = {at}'))
    study = load_study(_study(tmp_path, text))
    assert study.scenario.reference.at == at


@pytest.mark.parametrize("change, key", [
    ("roles", "tune_study.plant_sha256"),           # the role file beside the FMU: another output measured
    ("block", "tune_study.controller_module.sha256"),  # the user block's code
    ("parameter", "tune_study.study.plant.parameters.b"),  # a value in the study file
])
def test_a_resume_after_the_roles_the_block_or_the_study_changed_is_refused_naming_it(tmp_path, capsys, change, key):
    """Only the study file and the FMU's bytes were in the identity: a resume after the role file
    or the user block's module changed went on, its front mixing two problems."""
    (tmp_path / "fmus").mkdir()
    for f in ("Pendulum.fmu", "Pendulum.toml"):
        shutil.copy(ROOT / "fmus" / f, tmp_path / "fmus")
    module = f"my_resumed_{change}"  # one per case: in this process a module is imported once
    (tmp_path / f"{module}.py").write_text(
        "from pyco.blocks import Block\n\n"
        "GAIN = 1.0\n\n"
        "class P(Block):\n"
        "    def __init__(self, kp, reference, measure, actuate):\n"
        "        self.inputs, self.outputs, self.kp = (reference, measure), (actuate,), kp\n\n"
        "    def _outputs(self, t, x, u):\n"
        "        return (GAIN * self.kp * (u[0] - u[1]),)\n")
    text = ISSUE_STUDY.replace('kind = "pid"', f'kind = "{module}:P"').replace(
        "limits = [-2.0, 2.0]                 # actuator saturation (optional)\n", "").replace(
        "ki = [0.0, 20.0]\nkd = [0.0, 5.0]\n", "").replace("population = 40\ngenerations = 30",
                                                         "population = 6\ngenerations = 3")
    study = _study(tmp_path, text)
    out = tmp_path / "out"
    assert pyco_here("tune", study, "--out", out, "--stop-after", "1") == 0
    if change == "roles":
        roles = tmp_path / "fmus" / "Pendulum.toml"
        roles.write_text(roles.read_text().replace('phi = "phi"', 'phi = "x_tip"').replace('x_tip = "x_tip"', ""))
    elif change == "block":
        mod = tmp_path / f"{module}.py"
        mod.write_text(mod.read_text().replace("GAIN = 1.0", "GAIN = 0.01"))
    else:
        study.write_text(text.replace("b = 0.1", "b = 0.2"))
    capsys.readouterr()
    assert pyco_here("tune", study, "--out", out, "--resume") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "belongs to other settings (" + key + " " in err[0], err[0]


TANK = """\
model Tank "a tank with inflow q and outflow level: A der(level) = q - level"
  input Real q;
  output Real y;
  parameter Real A = 2;
  Real level(start = 0.0, fixed = true);
equation
  A * der(level) = q - level;
  y = level;
end Tank;
"""

TANK_STUDY = """\
[plant]
fmu = "Tank.fmu"
{plant}
[scenario]
stop_time = 2.0
step = 0.01
reference = {{ output = "y", kind = "step", value = 0.5 }}
{scenario}
[controller]
kind = "pid"
measure = "y"
actuate = "{actuate}"
[variables]
kp = [0.0, 5.0]
ki = [0.0, 1.0]
kd = [0.0, 0.1]
[objectives]
minimise = ["iae", "effort"]
[optimiser]
smoke = {{ population = 4, generations = 1 }}
"""


@pytest.fixture(scope="module")
def tank(tmp_path_factory):
    """An own FMU without a roles file, exported by pyco.export (its state takes a start value)."""
    pytest.importorskip("rumoca")
    from pyco.export import export_fmu

    d = tmp_path_factory.mktemp("tank")
    (d / "Tank.mo").write_text(TANK)
    return export_fmu(d / "Tank.mo", d / "Tank.fmu", model="Tank").path


def _tank_study(tmp_path, tank, plant="", scenario="", actuate="q", fmu=None) -> Path:
    shutil.copy(fmu or tank, tmp_path / "Tank.fmu")
    p = tmp_path / "tank.toml"
    p.write_text(TANK_STUDY.format(plant=plant, scenario=scenario, actuate=actuate))
    return p


def test_an_own_fmus_state_is_set_under_plant_parameters_and_initial_state_says_so(tmp_path, tank, capsys):
    """Without a roles file a state has no initial-state role: [scenario.initial_state] was refused
    with 'roles: none' and [plant] parameters refused the state as 'not a settable parameter',
    although every run (and pyco simulate --set) takes its start value."""
    study = _tank_study(tmp_path, tank, scenario="initial_state = { level = 0.3 }")
    assert pyco_here("tune", study, "--budget", "smoke", "--out", tmp_path / "a") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "'level' takes a start value: set it under [plant] parameters" in err[0], err
    study = _tank_study(tmp_path, tank, plant="parameters = { level = 0.3 }")
    assert pyco_here("tune", study, "--budget", "smoke", "--out", tmp_path / "b") == 0
    picked = pd.read_csv(tmp_path / "b" / "evaluations.csv")
    assert (picked["status"] == "ok").all()
    from pyco.tune.study import load_study
    from pyco.tune.problem import make_scenario

    run = make_scenario(load_study(study)).open_loop_spec()
    from pyco.runners import run_many

    data = run_many([run])[0].data
    assert data["y"].iloc[0] == 0.3  # the start value reached the run (the open loop from level = 0.3)


def test_a_horizon_whose_record_cannot_fit_is_refused_before_any_run(tmp_path, tank, capsys):
    study = _tank_study(tmp_path, tank)
    study.write_text(study.read_text().replace("stop_time = 2.0", "stop_time = 1e9"))
    assert pyco_here("tune", study, "--budget", "smoke", "--out", tmp_path / "out") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "[scenario] stop_time / step = 100000000000 steps: one run's record" in err[0], err
    assert "use a larger step or a shorter stop_time" in err[0] and "decimation" not in err[0]
    assert not (tmp_path / "out").exists()


def test_a_pid_on_an_integer_input_is_refused_before_any_run(tmp_path, reference_fmus, capsys):
    """Every run failed at its first step ('a Real value for an integer variable'), the budget spent
    for a front of nothing, the reason only in evaluations.csv."""
    study = _tank_study(tmp_path, None, actuate="Int32_input", fmu=reference_fmus("Feedthrough"))
    study.write_text(study.read_text().replace('output = "y"', 'output = "Float64_continuous_output"')
                     .replace('measure = "y"', 'measure = "Float64_continuous_output"'))
    assert pyco_here("tune", study, "--budget", "smoke", "--out", tmp_path / "out") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "a pid controller writes real numbers, and 'Int32_input' (Int32_input) is an Integer " \
                             "input" in err[0], err


def test_a_study_folder_moved_between_stop_and_resume_resumes(tmp_path, capsys):
    """The identity held the FMU's absolute path: the same study, its folder moved, was refused."""
    a = tmp_path / "A"
    (a / "fmus").mkdir(parents=True)
    for f in ("Pendulum.fmu", "Pendulum.toml"):
        shutil.copy(ROOT / "fmus" / f, a / "fmus")
    (a / "study.toml").write_text(ISSUE_STUDY.replace("population = 40\ngenerations = 30", "population = 6\ngenerations = 2"))
    assert pyco_here("tune", a / "study.toml", "--out", a / "out", "--stop-after", "1") == 0
    b = tmp_path / "B"
    shutil.move(str(a), str(b))
    capsys.readouterr()
    assert pyco_here("tune", b / "study.toml", "--out", b / "out", "--resume") == 0, capsys.readouterr().err
    assert len(pd.read_csv(b / "out" / "evaluations.csv")) == 12
