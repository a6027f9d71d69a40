"""The controller kinds of a study besides pid: state feedback and a user block, against independent loops."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import pandas as pd
import pytest

from pyco.tune.report import write_report
from pyco.tune.run import tune
from pyco.tune.study import StudyError, load_study

from .independent import fmpy_run

ROOT = Path(__file__).resolve().parents[2]
FMU = ROOT / "fmus" / "Pendulum.fmu"


def independent_run(params: dict, law, r_value: float, stop: float, h: float) -> dict:
    """fmpy's FMU2Slave driven by ``law(r, phi, omega) -> tau`` (tests/tune/independent.py)."""
    return fmpy_run(params, law, r_value, stop, h, fmu=FMU)


COMMON = f"""\
[plant]
fmu = "{FMU}"
parameters = {{ phi0 = 0.0 }}
[scenario]
stop_time = 2.0
step = 0.01
reference = {{ output = "phi", kind = "step", value = 0.4 }}
[objectives]
minimise = ["iae", "effort"]
[optimiser]
smoke = {{ population = 6, generations = 2 }}
"""


def user_block_study(kind: str, args: str = "") -> str:
    """A study of the user block ``kind`` measuring phi, actuating tau, tuning its gain."""
    return COMMON + f"""
[controller]
kind = "{kind}"
measure = "phi"
actuate = "tau"
{args}
[variables]
gain = [0.5, 8.0]
"""


def run_study(tmp_path, text: str):
    study_file = tmp_path / "study.toml"
    study_file.write_text(text)
    study = load_study(study_file)
    outcome = tune(study, study.optimiser.budget("smoke"), tmp_path / "out", progress=False)
    write_report(outcome, tmp_path / "out")
    return outcome, pd.read_csv(tmp_path / "out" / "front.csv")


def test_state_feedback_front_agrees_with_an_independent_loop(tmp_path):
    text = COMMON + """
[controller]
kind = "state-feedback"
measure = ["phi", "omega"]
actuate = "tau"
limits = [-1.5, 1.5]
offset = 0.2
[variables]
k_phi = [0.0, 10.0]
k_omega = [0.0, 1.0]
"""
    outcome, front = run_study(tmp_path, text)
    assert list(front.columns) == ["k_phi", "k_omega", "iae", "effort"] and len(front)
    for row in front.itertuples():
        def law(r, phi, omega, row=row):
            return min(max(0.2 - row.k_phi * (phi - r) - row.k_omega * omega, -1.5), 1.5)

        ref = independent_run({"phi0": 0.0}, law, 0.4, 2.0, 0.01)
        assert row.iae == pytest.approx(ref["iae"], rel=1e-9) and row.effort == pytest.approx(ref["effort"], rel=1e-9)


USER_BLOCK = '''
from pyco.blocks import Block


class Proportional(Block):
    """tau = gain * (r - phi) + bias, with the study's names passed in by the constructor."""

    def __init__(self, gain, reference, measure, actuate, bias=0.0):
        self.inputs = (reference, measure)
        self.outputs = (actuate,)
        self.gain, self.bias = float(gain), float(bias)

    def _outputs(self, t, x, u):
        return (self.gain * (u[0] - u[1]) + self.bias,)
'''


def test_a_user_block_by_import_path(tmp_path):
    (tmp_path / "my_controllers.py").write_text(USER_BLOCK)
    text = user_block_study("my_controllers:Proportional", "args = { bias = 0.05 }")
    outcome, front = run_study(tmp_path, text)
    assert list(front.columns) == ["gain", "iae", "effort"] and len(front)
    for row in front.itertuples():
        ref = independent_run({"phi0": 0.0}, lambda r, phi, omega, g=row.gain: g * (r - phi) + 0.05, 0.4, 2.0, 0.01)
        assert row.iae == pytest.approx(ref["iae"], rel=1e-9) and row.effort == pytest.approx(ref["effort"], rel=1e-9)


def test_a_user_block_that_does_not_actuate_is_refused(tmp_path):
    (tmp_path / "my_controllers.py").write_text(USER_BLOCK)
    text = user_block_study("my_controllers:Proportional", "args = { bias = 0.05, unknown_arg = 1.0 }")
    (tmp_path / "study.toml").write_text(text)
    with pytest.raises(StudyError, match="cannot be built.*unknown_arg"):
        load_study(tmp_path / "study.toml")


def test_state_feedback_names_its_gains(tmp_path):
    text = COMMON + """
[controller]
kind = "state-feedback"
measure = ["phi", "omega"]
actuate = "tau"
[variables]
k_phi = [0.0, 10.0]
"""
    (tmp_path / "study.toml").write_text(text)
    with pytest.raises(StudyError, match="needs k_omega"):
        load_study(tmp_path / "study.toml")


@pytest.mark.parametrize("algorithm", ["de", "pso", "nsga2"])
def test_one_objective(tmp_path, algorithm):
    text = COMMON.replace('minimise = ["iae", "effort"]', 'minimise = ["itae"]') + f"""
algorithm = "{algorithm}"
[controller]
kind = "pid"
actuate = "tau"
limits = [-2.0, 2.0]
kd = 0.2
[variables]
kp = [0.0, 20.0]
ki = [0.0, 2.0]
"""
    outcome, front = run_study(tmp_path, text)
    assert list(front.columns) == ["kp", "ki", "itae"] and len(front) == 1  # one objective: the best design
    ev = outcome.evaluations
    assert front["itae"].iloc[0] == ev.loc[ev["status"] == "ok", "itae"].min()
    assert set(outcome.picks) == {"least_itae"} and math.isfinite(front["itae"].iloc[0])


def test_the_dfjm_fbl_example_runs_through_the_generic_tuner(tmp_path):
    """The paper's FBL controller as a user block by import path (studies/tune_dfjm_fbl.toml)."""
    study = load_study(ROOT / "studies" / "tune_dfjm_fbl.toml")
    outcome = tune(study, study.optimiser.budget("smoke"), tmp_path, progress=False)
    write_report(outcome, tmp_path)
    front = pd.read_csv(tmp_path / "front.csv")
    assert list(front.columns) == ["k1", "k2", "k3", "k4", "iae", "effort"] and len(front)
    ev = pd.read_csv(tmp_path / "evaluations.csv")
    ok = ev[ev["status"] == "ok"]
    # a regulation from theta0 = -1 deg: overshoot and settling are measured against that deviation
    assert (ok["overshoot"] >= 0).all() and ok["settling_time"].notna().all()
    # iae of the constant reference 0 is the integral of |theta|: f1's first half (pyco.dfjm.metrics)
    from pyco.dfjm.metrics import iae as dfjm_iae

    best = outcome.runs["least_iae"]
    assert best.summary.iae == pytest.approx(dfjm_iae(best.data, "theta"), rel=1e-12)


USER_BLOCK_WRONG_KERNEL = USER_BLOCK + '''
import numba
import numpy as np
from pyco.lockstep import Kernel


@numba.njit
def _law(t, h, x, u, p, y, dx):
    y[0] = p[0] * (u[1] - u[0]) + p[1]  # the error's sign turned: not what _outputs computes


class WithKernel(Proportional):
    def lockstep_kernel(self):
        n = np.size(self.gain)
        return Kernel(_law, np.column_stack([np.broadcast_to(self.gain, (n,)), np.broadcast_to(self.bias, (n,))]))
'''


def test_a_user_block_whose_kernel_disagrees_fails_the_study_in_one_line(tmp_path, capsys):
    """In a batch the kernel runs, alone the block's Python: a wrong kernel would make a run's
    objectives depend on its batch-mates (and the report's re-runs disagree with the front)."""
    from pyco.cli import main

    (tmp_path / "my_kernels.py").write_text(USER_BLOCK_WRONG_KERNEL)
    text = user_block_study("my_kernels:WithKernel", "args = { bias = 0.05 }")
    (tmp_path / "study.toml").write_text(text)
    assert main(["tune", str(tmp_path / "study.toml"), "--budget", "smoke", "--out", str(tmp_path / "out")]) == 2
    # the progress bar (drawn, then erased, on a stream that is no terminal) aside
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip() and "gen/s]" not in line]
    assert len(lines) == 1 and lines[0].startswith("pyco tune: error: WithKernel's lockstep kernel disagrees "
                                                   "with the block's Python at t = 0"), lines
    assert "output 'tau'" in lines[0]


def test_the_module_beside_the_study_is_the_one_imported(tmp_path, monkeypatch):
    """A module of the same name in the working directory came first on sys.path: the study
    tuned another controller than the one beside it, without a word."""
    import subprocess
    import sys

    study_dir, cwd = tmp_path / "study", tmp_path / "elsewhere"
    study_dir.mkdir(), cwd.mkdir()
    (study_dir / "my_shadowed.py").write_text(USER_BLOCK)
    (cwd / "my_shadowed.py").write_text(USER_BLOCK.replace("+ self.bias,)", "+ self.bias + 100.0,)"))
    (study_dir / "study.toml").write_text(user_block_study("my_shadowed:Proportional"))
    code = ("import sys; from pyco.tune.study import load_study; from pyco.tune.controllers import make_design; "
            "b = make_design(load_study(sys.argv[1])).blocks({'gain': 2.0})[1]; import my_shadowed; "
            "print(my_shadowed.__file__); "
            "print(b.outputs_at(0.0, [], [0.5, 0.0])[0])")
    res = subprocess.run([sys.executable, "-c", code, str(study_dir / "study.toml")], cwd=cwd, capture_output=True,
                         text=True, env={**__import__("os").environ, "PYTHONPATH": str(ROOT)})
    assert res.returncode == 0, res.stderr
    where, value = res.stdout.split()
    assert Path(where).parent == study_dir and float(value) == 2.0 * 0.5  # gain (r - phi), no bias


def test_a_module_of_that_name_already_imported_from_elsewhere_is_refused(tmp_path):
    first, second = tmp_path / "a", tmp_path / "b"
    for d in (first, second):
        d.mkdir()
        (d / "my_twice.py").write_text(USER_BLOCK + f"# {d.name}\n")  # not the same bytes
        (d / "study.toml").write_text(user_block_study("my_twice:Proportional"))
    load_study(first / "study.toml")
    with pytest.raises(StudyError, match=r"a module my_twice is already imported from .*a/my_twice.py, not the study's "
                                         r".*b/my_twice.py: rename one of them"):
        load_study(second / "study.toml")


@pytest.mark.parametrize("namespace", [False, True])
def test_a_package_beside_the_study_is_the_one_imported_and_its_submodules_are_checked(tmp_path, namespace,
                                                                                       monkeypatch):
    """A package without __init__.py resolved to the working directory's copy; and a second study's
    package whose empty __init__.py matched the first's took the first study's law.py."""
    pkg = f"my_pkg_{'ns' if namespace else 'init'}"
    monkeypatch.syspath_prepend(str(tmp_path / "w"))  # another copy first on the path, as the working directory is
    for d, bias in (("w", "-3.0"), ("a", "0.0"), ("b", "7.0")):
        (tmp_path / d / pkg).mkdir(parents=True)
        if not namespace:
            (tmp_path / d / pkg / "__init__.py").write_text("")
        (tmp_path / d / pkg / "law.py").write_text(USER_BLOCK.replace("bias=0.0", f"bias={bias}"))
        (tmp_path / d / "study.toml").write_text(user_block_study(f"{pkg}.law:Proportional"))
    from pyco.tune.controllers import load_block_class

    cls = load_block_class(f"{pkg}.law:Proportional", str(tmp_path / "a"))
    assert Path(sys.modules[cls.__module__].__file__).parent == tmp_path / "a" / pkg
    with pytest.raises(StudyError, match=rf"a module {pkg}(\.law)? is already imported from .*a/{pkg}.*, not the "
                                         rf"study's .*b/{pkg}"):
        load_study(tmp_path / "b" / "study.toml")
