"""Every command line of pyco refuses bad options in one line with exit 2 and takes no abbreviations
(real processes: the parsers as users meet them)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

COMMANDS = {
    "pyco info": [sys.executable, "-m", "pyco", "info", "fmus/DFJM.fmu"],
    "pyco evaluate": [sys.executable, "-m", "pyco", "evaluate", "--controller", "none"],
    "pyco.export": [sys.executable, "-m", "pyco.export", "modelica/Pendulum.mo"],
    "table2": [sys.executable, "studies/table2.py"],
    "table3": [sys.executable, "studies/table3.py"],
    "table4": [sys.executable, "studies/table4.py"],
    "robustness": [sys.executable, "studies/robustness.py"],
    "convergence": [sys.executable, "studies/convergence.py"],
    "bench": [sys.executable, "studies/bench.py"],
}


def _run(argv: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(argv, capture_output=True, text=True, cwd=ROOT, timeout=120)


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_unknown_option_is_one_line_exit_2(name):
    done = _run(COMMANDS[name] + ["--no-such-option"])
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert "--no-such-option" in lines[0] and "--help" in lines[0]
    assert "Traceback" not in done.stderr


@pytest.mark.parametrize("argv, prefix", [
    (["studies/table2.py", "--gen", "3"], "--gen"),          # would have run --generations 3
    (["studies/table2.py", "--work", "1"], "--work"),        # would have run --workers 1
    (["-m", "pyco", "evaluate", "--controller", "none", "--stop", "0.1"], "--stop"),  # --stop-time
])
def test_abbreviated_options_are_refused(argv, prefix):
    done = _run([sys.executable, *argv])
    assert done.returncode == 2, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert f"unrecognized arguments: {prefix}" in done.stderr


def test_missing_value_is_one_line():
    done = _run([sys.executable, "-m", "pyco", "evaluate", "--controller"])
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        "pyco evaluate: error: argument --controller: expected one argument (see pyco evaluate --help)"]
