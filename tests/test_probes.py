"""Hostile-user probes (docs/probes.md): each ends in one line and exit 2 (bad input) or 1 (a failed
run), never a traceback, and never destroys an input.

Most call ``pyco.cli.main`` in this process (what the ``pyco`` script runs); the ones that need a
real pipe or a file-size limit run ``python -m pyco``.
"""

from __future__ import annotations

import json
import os
import resource
import signal
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest

from pyco.cli import main
from pyco.fmi import FMUFormatError, check_archive

DESIGN_A = dict(k1=57.5019, k2=843.9626, k3=217.6351, k4=18.7381, lam=1.5563, K0=3789.6495, phi0=1.118144,
                gamma1=146.0856, gamma2=31.9456)  # the paper's point A


def run(capsys, *args) -> tuple[int, str, str]:
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def one_line(err: str, *needles: str) -> str:
    lines = [line for line in err.strip().splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


def design_fbl() -> list[str]:
    return [a for k, v in dict(k1=315.7, k2=558.7, k3=34.8, k4=13.1).items() for a in ("--set", f"{k}={v}")]


def design(**over) -> list[str]:
    return [a for k, v in {**DESIGN_A, **over}.items() for a in ("--set", f"{k}={v}")]


@pytest.fixture
def private_tmp(tmp_path, monkeypatch):
    """A temp directory of its own, to see what a command leaves behind in it."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    return tmp


def rebuilt_fmu(src: Path, dst: Path, replace: dict[str, bytes | None] = {}, extra: dict[str, bytes] = {}) -> Path:
    """A copy of ``src`` with some entries replaced (``None``: dropped) and some added."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            data = replace.get(info.filename, zin.read(info))
            if data is not None:
                zout.writestr(info.filename, data)
        for name, data in extra.items():
            zout.writestr(name, data)
    return dst


# -- times and sizes ---------------------------------------------------------------------------------


def test_infinite_stop_time(capsys, pendulum_fmu, tmp_path):
    code, _, err = run(capsys, "simulate", pendulum_fmu, "--stop-time", "inf", "--output-file", tmp_path / "o.csv")
    assert code == 2
    one_line(err, "must be finite")


def test_a_trillion_steps(capsys, pendulum_fmu, tmp_path):
    code, _, err = run(capsys, "simulate", pendulum_fmu, "--stop-time", "1e9", "--step", "1e-3",
                       "--output-file", tmp_path / "o.csv")
    assert code == 2
    one_line(err, "1000000000001 communication points", "decimation")


# -- binaries that are not what they claim --------------------------------------------------------------


def test_a_garbage_binary(capsys, pendulum_fmu, tmp_path):
    fmu = rebuilt_fmu(pendulum_fmu, tmp_path / "Pendulum.fmu", {"binaries/linux64/Pendulum.so": b"\x7fELF garbage"})
    cwd = os.getcwd()
    code, _, err = run(capsys, "simulate", fmu, "--output-file", tmp_path / "o.csv")
    assert code == 2
    one_line(err, "cannot be loaded")
    assert os.getcwd() == cwd  # fmpy chdirs into the (now removed) binaries directory and stays on failure


def test_a_binary_without_the_fmi_functions(capsys, pendulum_fmu, tmp_path):
    c = tmp_path / "empty.c"
    c.write_text("int pyco_nothing_here = 1;\n")
    so = tmp_path / "empty.so"
    subprocess.run(["gcc", "-shared", "-fPIC", "-o", str(so), str(c)], check=True)
    fmu = rebuilt_fmu(pendulum_fmu, tmp_path / "Pendulum.fmu", {"binaries/linux64/Pendulum.so": so.read_bytes()})
    code, _, err = run(capsys, "simulate", fmu, "--output-file", tmp_path / "o.csv")
    assert code == 2
    one_line(err, "cannot be loaded", "undefined symbol")


# -- archives --------------------------------------------------------------------------------------------


def test_an_entry_outside_the_archive_is_refused(capsys, pendulum_fmu, tmp_path, private_tmp):
    fmu = rebuilt_fmu(pendulum_fmu, tmp_path / "Pendulum.fmu", extra={"binaries/../../evil.txt": b"x"})
    code, _, err = run(capsys, "info", fmu)
    assert code == 2
    one_line(err, "points outside the archive")
    assert not (tmp_path / "evil.txt").exists() and not list(private_tmp.iterdir())


def test_an_fmu_declaring_more_than_the_limit_is_refused(capsys, pendulum_fmu, monkeypatch, private_tmp):
    monkeypatch.setenv("PYCO_MAX_EXTRACT_BYTES", "100000")  # Pendulum.fmu extracts to 119718 bytes
    code, _, err = run(capsys, "info", pendulum_fmu)
    assert code == 2
    one_line(err, "over the limit", "PYCO_MAX_EXTRACT_BYTES")
    assert not list(private_tmp.iterdir())


def test_the_default_limit_is_one_gibibyte():
    info = zipfile.ZipInfo("resources/big.bin")
    info.file_size = 2 * 2**30  # what a 2 MB archive of zeros declares
    with pytest.raises(FMUFormatError, match="2048.0 MiB, over the limit of 1024 MiB"):
        check_archive(Path("x.fmu"), [info])
    info.file_size = 2**30
    check_archive(Path("x.fmu"), [info])


def test_simulate_removes_its_extracted_directory(capsys, pendulum_fmu, tmp_path, private_tmp):
    assert run(capsys, "simulate", pendulum_fmu, "--stop-time", 0.1, "--output-file", tmp_path / "o.csv")[0] == 0
    code, _, err = run(capsys, "simulate", pendulum_fmu, "--set", "nope=1", "--output-file", tmp_path / "o.csv")
    assert code == 2
    assert not list(private_tmp.iterdir())  # neither after a run nor after a refused one


# -- output paths ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("target, needle", [("fmu", "is an input of the run"), ("toml", "is an input of the run"),
                                            ("dir", "is a directory"), ("under-a-file", "cannot create its directory")])
def test_outputs_that_must_not_be_written(capsys, pendulum_fmu, tmp_path, target, needle):
    fmu = tmp_path / "Pendulum.fmu"
    fmu.write_bytes(pendulum_fmu.read_bytes())
    (tmp_path / "Pendulum.toml").write_bytes(pendulum_fmu.with_suffix(".toml").read_bytes())
    (tmp_path / "a-file").write_text("")
    out = {"fmu": fmu, "toml": tmp_path / "Pendulum.toml", "dir": tmp_path,
           "under-a-file": tmp_path / "a-file" / "o.csv"}[target]
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()}
    code, _, err = run(capsys, "simulate", fmu, "--output-file", out)
    assert code == 2
    one_line(err, needle)
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()} == before


def test_plot_and_output_file_must_differ(capsys, pendulum_fmu, tmp_path):
    code, _, err = run(capsys, "simulate", pendulum_fmu, "--output-file", tmp_path / "o.png", "--plot", tmp_path / "o.png")
    assert code == 2
    one_line(err, "--plot and --output-file are the same file")
    assert not (tmp_path / "o.png").exists()


def _limit_file_size():
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (300_000, 300_000))  # the FMU extracts; the CSV does not fit


def test_a_full_disk_fails_the_run_in_one_line_and_keeps_the_old_file(pendulum_fmu, tmp_path):
    out = tmp_path / "o.csv"
    out.write_text("old results\n")
    # 10001 rows of four columns at 17 digits: well over the 300 kB the limit allows
    proc = subprocess.run([sys.executable, "-m", "pyco", "simulate", str(pendulum_fmu), "--stop-time", "10", "--step",
                           "0.001", "--output-file", str(out)], capture_output=True, text=True,
                          preexec_fn=_limit_file_size)
    assert proc.returncode == 1
    one_line(proc.stderr, f"cannot write {out}", "File too large")
    assert out.read_text() == "old results\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o.csv"]  # no temporary left


def test_a_closed_pipe_is_not_a_traceback(pendulum_fmu):
    proc = subprocess.Popen([sys.executable, "-m", "pyco", "info", str(pendulum_fmu)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    proc.stdout.close()  # `pyco info X.fmu | head -0`
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 1
    assert err == ""


# -- pyco evaluate -----------------------------------------------------------------------------------------


def test_evaluate_a_plant_without_the_dfjm_signals(capsys, pendulum_fmu):
    code, _, err = run(capsys, "evaluate", "--plant", pendulum_fmu, "--controller", "none", "--stop-time", 0.1)
    assert code == 2
    one_line(err, "has no output 'theta', 'alpha'")


def test_evaluate_with_coefficients_that_overflow(capsys):
    code, _, err = run(capsys, "evaluate", "--controller", "arsmc-fbl", *design(lam=1e200), "--stop-time", 0.1)
    assert code == 2
    one_line(err, "OverflowError")


def _strict(text: str) -> dict:
    def refuse(name):
        raise ValueError(f"not JSON: {name}")

    return json.loads(text, parse_constant=refuse)


def test_evaluate_a_controller_that_raises_is_a_failed_run(capsys):
    # the controller's model (not the plant: --set) believes K_s = 0 and divides by it
    code, out, err = run(capsys, "evaluate", "--controller", "arsmc-fbl", *design(), "--model", "K_s=0",
                         "--stop-time", 0.1, "--json")
    assert code == 1 and "Traceback" not in err
    m = _strict(out)
    assert m["status"] == "error" and "ZeroDivisionError" in m["message"]
    assert m["settling_time_theta"] is None


def test_evaluate_json_of_a_diverged_run_is_strict(capsys):
    code, out, _ = run(capsys, "evaluate", "--controller", "fbl", "--set", "k1=-1000", "--set", "k2=1", "--set", "k3=1",
                       "--set", "k4=1", "--stop-time", 2, "--json")
    assert code == 1
    m = _strict(out)
    assert m["status"] == "diverged" and m["overshoot_theta"] is None
    # was 1e9 (the optimisers' penalty) beside the nulls, as if it were the run's value
    assert m["f1"] is None and m["f2"] is None and m["f3"] is None and m["f2_volts"] is None
    assert 0 < m["stop_time"] < 2


# -- start values the FMU does not take ----------------------------------------------------------


@pytest.mark.parametrize("model, version, name, what", [
    ("Feedthrough", 2, "Boolean_output=true", "Boolean_output is an output (discrete, initial calculated)"),
    ("Feedthrough", 3, "Boolean_output=true", "Boolean_output is an output (discrete, initial calculated)"),
    ("BouncingBall", 2, "der(h)=1", "der(h) is a local (continuous, initial calculated)"),
    ("BouncingBall", 2, "v_min=5", "v_min is a"),
    ("BouncingBall", 2, "time=3", "time is an independent (continuous)"),
])
def test_a_start_value_the_fmu_does_not_take_is_refused(capsys, reference_fmus, tmp_path, model, version, name,
                                                        what):
    """fmi2SetReal on an output may return OK and change nothing (Feedthrough's did: the run went on
    with the model's own value, exit 0): refused before the run, as fmpy refuses it."""
    code, _, err = run(capsys, "simulate", reference_fmus(model, version), "--set", name, "--stop-time", "0.1",
                       "--step", "0.1", "--output-file", tmp_path / "o.csv")
    assert code == 2, err
    one_line(err, what, "the FMU takes no start value for it")
    assert not (tmp_path / "o.csv").exists()


def test_a_calculated_parameter_is_refused_through_the_api_too(pendulum_fmu):
    from pyco import Master, Plant, RunSettings
    from pyco.master import SettingsError

    with Plant(pendulum_fmu) as p:
        for name in ("J", "phi"):  # a calculatedParameter; a state whose start the model calculates from phi0
            with pytest.raises(SettingsError, match=f"^{name} is a"):
                Master(p, []).run(RunSettings(stop_time=0.1, step=0.01, parameters={name: 0.2}))
        assert Master(p, []).run(RunSettings(stop_time=0.1, step=0.01, parameters={"phi0": 0.2})).ok


@pytest.mark.parametrize("tolerance", ["-1", "0", "nan", "inf"])
@pytest.mark.parametrize("interface", ["cs", "me"])
def test_a_tolerance_that_is_not_positive_and_finite_is_refused(capsys, reference_fmus, tmp_path, tolerance,
                                                                interface):
    """CVode raised a traceback on a negative one (Model Exchange) and reported 0 or nan as a failed
    run; co-simulation passed any of them to the FMU."""
    code, _, err = run(capsys, "simulate", reference_fmus("BouncingBall"), "--interface", interface,
                       "--tolerance", tolerance, "--output-file", tmp_path / "o.csv")
    assert code == 2, err
    one_line(err, "the tolerance must be positive and finite")


@pytest.mark.parametrize("interface", ["cs", "me"])
def test_crosscheck_reports_a_failing_fmpy_run_instead_of_a_traceback(capsys, pendulum_fmu, interface):
    """m = 0 makes the pendulum's derivative non-finite: pyco's run fails, and fmpy's raised
    (FMICallException, CVode's RuntimeError) out of crosscheck as a traceback."""
    code, out, err = run(capsys, "crosscheck", pendulum_fmu, "--set", "m=0", "--interface", interface,
                         "--stop-time", "1", "--step", "0.01")
    assert code == 1 and "Traceback" not in err
    assert "problem: pyco's run stopped:" in out and "problem: fmpy's run failed: " in out
    assert out.strip().splitlines()[-1] == "DISAGREE"


def test_crosscheck_refuses_a_text_input_before_running_anything(capsys, reference_fmus):
    code, out, err = run(capsys, "crosscheck", reference_fmus("Feedthrough"), "--input", "String_input=abc",
                         "--stop-time", "0.1", "--step", "0.01")
    assert code == 2 and out == ""
    one_line(err, "crosscheck cannot hand the str input String_input to fmpy.simulate_fmu")


@pytest.mark.parametrize("interface", ["cs", "me"])
def test_a_default_tolerance_that_is_no_tolerance_counts_as_none(capsys, reference_fmus, tmp_path, interface):
    """BouncingBall declaring tolerance="0" in its default experiment: the user gave none, so there
    is nothing to refuse; pyco runs as if none were declared. (fmpy's own Model Exchange run hands the
    0 to CVode, which refuses it: crosscheck says so, exit 1.)"""
    src = reference_fmus("BouncingBall")
    with zipfile.ZipFile(src) as z:
        md = z.read("modelDescription.xml")
    assert b'<DefaultExperiment startTime="0" stopTime="3" stepSize="1e-2"/>' in md
    fmu = rebuilt_fmu(src, tmp_path / "BouncingBall.fmu", replace={"modelDescription.xml": md.replace(
        b'stepSize="1e-2"/>', b'stepSize="1e-2" tolerance="0"/>')})
    code, out, err = run(capsys, "crosscheck", fmu, "--interface", interface, "--stop-time", "1", "--step", "0.01")
    if interface == "cs":
        assert code == 0 and out.strip().splitlines()[-1] == "agree", out + err
    else:
        assert code == 1 and "pyco ok, 101 rows" in out and "problem: fmpy's run failed: RuntimeError: CVode" in out
    code, _, err = run(capsys, "simulate", fmu, "--interface", interface, "--stop-time", "1", "--step", "0.01",
                       "--output-file", tmp_path / "o.csv")
    assert code == 0, err


@pytest.mark.parametrize("args, words", [
    # u is driven by the controller (its --set was overwritten) or, with none, held with f2 = 0
    (["--controller", "none", "--set", "u=3"], "--set u: u is a plant input"),
    (["--controller", "fbl", *design_fbl(), "--set", "u=3"], "--set u: u is a plant input"),
    # the controller reads the measured m: the model's m was ignored without a word
    (["--controller", "fbl", *design_fbl(), "--measured", "m", "--model", "m=0.5"],
     "m is both measured and in the controller's model"),
    # found by the third probe: each ran, and measured something else than it said
    (["--controller", "fbl", *design_fbl(), "--set", "K_s=1.0", "--measured", "K_s"],
     "measuring K_s without N1: the controller's N1 = -K_s (J_eq + J_l) / (J_eq J_l) would stay the model's"),
    (["--controller", "fbl", *design_fbl(), "--reading", "gradient"], "--reading and --phi-min apply to --controller arsmc-fbl"),
    (["--controller", "none", "--phi-min", "1e-3"], "--reading and --phi-min apply to --controller arsmc-fbl"),
    (["--controller", "none", "--disturbance", "eq75"], "--disturbance eq75 pushes at t = 8 s: a run to --stop-time 1"),
    (["--controller", "none", "--model", "m=nan"], "--model m=nan: not a finite number"),
])
def test_evaluate_refuses_settings_it_would_ignore(capsys, args, words):
    code, out, err = run(capsys, "evaluate", *args, "--stop-time", "1")
    assert code == 2 and out == ""
    one_line(err, words)


@pytest.mark.parametrize("script, args, words", [
    ("convergence.py", ["--out", "/dev/null"], "output directory /dev/null is a file"),
    ("robustness.py", ["--budget", "smoke", "--out", "/dev/null"], "output directory /dev/null is a file"),
    ("robustness.py", ["--budget", "smoke", "--workers", "0"], "--workers must be at least 1"),
    # options that were accepted and silently unused
    ("table4.py", ["--budget", "smoke", "--scheduler", "tcp://127.0.0.1:1", "--workers", "2"],
     "--workers and --scheduler exclude each other"),
    ("table4.py", ["--budget", "smoke", "--stop-after", "99"], "--stop-after 99: the searches end after iteration"),
    ("table3.py", ["--budget", "smoke", "--estimators", "README.md"], "README.md is not a Table 4 study's estimators.pkl"),
])
def test_studies_refuse_bad_paths_and_counts_in_one_line(tmp_path, script, args, words):
    """Each was a traceback (FileExistsError, ValueError, UnpicklingError)."""
    from conftest import ROOT

    proc = subprocess.run([sys.executable, str(ROOT / "studies" / script), *args], capture_output=True, text=True,
                          cwd=ROOT, timeout=300)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr and words in proc.stderr.strip().splitlines()[-1]


def test_open_loop_runs_have_no_bound_unless_asked(capsys, reference_fmus, tmp_path):
    """Dahlquist with k = -2 grows as e^(2t), past 1e6 at t = 7: a healthy open-loop run that pyco
    simulate stopped as 'diverged' (exit 1) and crosscheck called DISAGREE against fmpy's correct
    run, by a bound of 1e6 no option could lift (a pressure of 20 bar in Pa did the same)."""
    fmu = reference_fmus("Dahlquist")
    common = ["--set", "k=-2", "--stop-time", 10, "--step", 0.1]
    code, out, err = run(capsys, "simulate", fmu, *common, "--output-file", tmp_path / "x.csv")
    assert code == 0, err
    import pandas as pd

    x = pd.read_csv(tmp_path / "x.csv")["x"].to_numpy()
    # the Reference FMU's fixed-step forward Euler at the 0.1 s step: x_k = (1 + 2 * 0.1)^k
    np.testing.assert_allclose(x, 1.2 ** np.arange(101), rtol=1e-12)
    code, out, err = run(capsys, "crosscheck", fmu, *common)
    assert code == 0 and out.strip().endswith("agree"), out + err
    code, out, err = run(capsys, "simulate", fmu, *common, "--bound", "1e6", "--output-file", tmp_path / "y.csv")
    assert code == 1 and "diverged" in out + err


@pytest.mark.parametrize("flag, pair", [("--set", "e="), ("--input", "u=")])
def test_an_option_given_twice_for_one_name_is_refused(capsys, reference_fmus, tmp_path, flag, pair):
    """--set e=0.6 --set e=0.9 ran with e = 0.9 (the last won, exit 0); now one line, exit 2."""
    fmu = reference_fmus("BouncingBall") if flag == "--set" else reference_fmus("Feedthrough")
    name = "e" if flag == "--set" else "Float64_continuous_input"
    code, out, err = run(capsys, "simulate", fmu, flag, f"{name}=0.6", flag, f"{name}=0.9", "--stop-time", 0.1,
                         "--output-file", tmp_path / "x.csv")
    assert code == 2 and out == ""
    one_line(err, f"{flag} {name} is given twice (0.6 and 0.9): give it once")
    assert not (tmp_path / "x.csv").exists()


def test_crosscheck_hands_a_uint64_beyond_int64_to_fmpy_and_keeps_its_warnings_as_notes(capsys, reference_fmus):
    """UInt64_input = 2**63 was an OverflowError traceback (the input array was int64); fmpy's
    'Warning: missing input' lines went to the terminal between the report's."""
    fmu = reference_fmus("Feedthrough", fmi_version=3)
    code, out, err = run(capsys, "crosscheck", fmu, "--stop-time", 0.1, "--step", 0.05,
                         "--input", f"UInt64_input={2 ** 63}")
    assert code == 0 and out.strip().endswith("agree"), out + err
    assert "Warning" not in out + err and "Traceback" not in err
    assert "inputs not given (Float32_continuous_input," in out and "held at their start values by both" in out


def test_a_float32_value_beyond_its_range_is_refused(capsys, reference_fmus, tmp_path):
    """1e39 into a Float32 input became inf in the C call (exit 1, 'diverged'), where an Int8 of 200
    was refused: the same one line, exit 2, now; the largest float32 still passes."""
    fmu = reference_fmus("Feedthrough", fmi_version=3)
    code, out, err = run(capsys, "simulate", fmu, "--stop-time", 0.01, "--step", 0.01,
                         "--input", "Float32_continuous_input=1e39", "--output-file", tmp_path / "x.csv")
    assert code == 2
    one_line(err, "Float32_continuous_input (Float32): 1e+39 is outside the type's range")
    # numpy prints float32's max as 3.4028235e38, a float64 a little above it that the C call rounds
    # down to max: accepted (review)
    code, out, err = run(capsys, "simulate", fmu, "--stop-time", 0.01, "--step", 0.01,
                         "--input", "Float32_continuous_input=3.4028235e38", "--output-file", tmp_path / "z.csv")
    assert code == 0, err
    big = float(np.finfo(np.float32).max)
    code, out, err = run(capsys, "simulate", fmu, "--stop-time", 0.01, "--step", 0.01,
                         "--input", f"Float32_continuous_input={big!r}", "--output-file", tmp_path / "y.csv")
    assert code == 0, err
    import pandas as pd

    assert pd.read_csv(tmp_path / "y.csv")["Float32_continuous_output"].iloc[-1] == big


def test_a_plot_format_matplotlib_cannot_write_is_refused_before_the_run(capsys, reference_fmus, tmp_path):
    """--plot o.xyz was refused after the run, its CSV already written."""
    code, out, err = run(capsys, "simulate", reference_fmus("BouncingBall"), "--output-file", tmp_path / "o.csv",
                         "--plot", tmp_path / "o.xyz")
    assert code == 2 and out == ""
    one_line(err, "--plot", "matplotlib cannot write .xyz; use one of", ".png")
    assert not (tmp_path / "o.csv").exists()


def test_linearize_says_a_failing_fmu_is_a_failed_run_and_gives_no_advice_it_has_no_option_for(
        capsys, reference_fmus):
    """Stair ends the simulation at t = 9: --at-time 20 exited 2 (bad input) for a failed run; an
    out-of-range --set advised --allow-out-of-range, which linearize does not have."""
    code, out, err = run(capsys, "linearize", reference_fmus("Stair"), "--at-time", 20)
    assert code == 1
    one_line(err, "the FMU ended the simulation at t = 9")
    code, out, err = run(capsys, "linearize", reference_fmus("BouncingBall"), "--set", "e=0.4")
    assert code == 2
    assert "allow" not in one_line(err, "e (Real): 0.4 is outside its declared range [0.5, 1]")


def test_a_run_the_fmu_ends_says_so_once(capsys, reference_fmus, tmp_path):
    code, out, err = run(capsys, "simulate", reference_fmus("Stair"), "--stop-time", 20, "--output-file",
                         tmp_path / "s.csv")
    assert code == 0 and out.startswith("terminated:")
    assert one_line(err, "the FMU ended the simulation at t = 9").count("ended the simulation") == 1


def test_the_default_step_divides_the_run(capsys, dfjm_fmu, tmp_path):
    """fmpy's rule doubles the DFJM's 1 ms to 16 ms, which does not divide its 15 s: `pyco simulate
    fmus/DFJM.fmu` and `crosscheck` exited 2 without --step (found by a new user). The step is
    doubled only while it still divides the run: 8 ms, 1875 steps."""
    import pandas as pd

    code, out, err = run(capsys, "simulate", dfjm_fmu, "--output-file", tmp_path / "d.csv")
    assert code == 0, err
    t = pd.read_csv(tmp_path / "d.csv")["time"].to_numpy()
    assert len(t) == 1876 and t[-1] == pytest.approx(15.0)
    np.testing.assert_allclose(np.diff(t), 0.008, rtol=1e-9)
    code, out, err = run(capsys, "crosscheck", dfjm_fmu)
    assert code == 0 and out.strip().endswith("agree"), out + err


@pytest.mark.parametrize("tolerance", [1e-4, 1e-6])
def test_a_held_input_is_no_input_event_in_model_exchange(pendulum_fmu, tolerance):
    """Every value written at a communication point was an input event with a CVode restart, the
    same value too: a held input restarted the integrator at order 1 every step, 4.5e-5 off fmpy's
    own ME run (which does not restart) at the default tolerance, where the two now agree to the
    last digits. fmpy's simulate_fmu is the independent reference."""
    from pyco import Plant, RunSettings
    from pyco.crosscheck import crosscheck

    with Plant(pendulum_fmu, interface="me") as plant:
        report = crosscheck(plant, {"tau": 0.05}, RunSettings(stop_time=2.0, step=0.01, tolerance=tolerance),
                            rtol=1e-9, atol=1e-12)
    assert not report.problems
    worst = max(d.max_rel for d in report.differences)
    assert worst < 1e-9, [(d.name, d.max_rel) for d in report.differences]


@pytest.mark.parametrize("option, value", [("--rtol", "-1"), ("--atol", "nan"), ("--rtol", "inf")])
def test_crosscheck_refuses_a_tolerance_no_difference_can_meet(capsys, pendulum_fmu, option, value):
    """--rtol -1 ran both simulations and called every output DISAGREE (exit 1): bad input, exit 2."""
    code, out, err = run(capsys, "crosscheck", pendulum_fmu, option, value)
    assert code == 2 and not out
    one_line(err, f"pyco crosscheck: error: {option} must be a finite number >= 0")


def test_in_model_exchange_the_last_write_at_a_communication_point_wins(pendulum_fmu):
    """A value written and then written back within one communication interval: the second write
    equalled the value last applied and was dropped, so the FMU ran on the first (tau = 1 instead
    of 0). The reference: the same instance with only the final write."""
    from pyco import Plant

    def phi_after(writes):
        with Plant(pendulum_fmu, interface="me") as p:
            inst, tau, phi = p.instance, p.variable("tau").value_reference, p.variable("phi").value_reference
            inst.reset()
            inst.setup_experiment(0.0, None, 1.0)
            inst.enter_initialization_mode()
            inst.set_real([tau], [0.0])
            inst.exit_initialization_mode()
            for v in writes:
                inst.set_real([tau], [v])
            inst.do_step(0.0, 0.5)
            return inst.get_real([tau])[0], inst.get_real([phi])[0]

    assert phi_after([1.0, 0.0]) == phi_after([0.0]) == phi_after([])
    assert phi_after([0.0, 1.0]) == phi_after([1.0]) and phi_after([1.0])[0] == 1.0
