"""pyco.optim.session in process: a study's exit statuses and its one-line messages, exactly.

The CLI tests run the studies in subprocesses (where no mutant is active); these hold the same
rules on the functions themselves.
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import sys

import pytest

from pyco.optim.checkpoint import CheckpointError, DirectoryLock
from pyco.optim.session import (StopStudy, interrupt_on_sigterm, positive, resume_command, run_session,
                                writable_directory)
from pyco.outputs import OutputPathError


@pytest.fixture
def sigterm():
    """Restore the test process's SIGTERM handler (run_session installs its own)."""
    before = signal.getsignal(signal.SIGTERM)
    yield
    signal.signal(signal.SIGTERM, before)


@pytest.mark.parametrize("text, message", [("x", "'x' is not a whole number"), ("2.5", "'2.5' is not a whole number"),
                                           ("0", "must be at least 1, got 0"), ("-3", "must be at least 1, got -3")])
def test_positive_refuses_with_its_reason(text, message):
    with pytest.raises(argparse.ArgumentTypeError) as err:
        positive(text)
    assert str(err.value) == message


def test_positive_takes_one_and_up():
    assert positive("1") == 1 and positive("2") == 2


def test_resume_command_reads_sys_argv_by_default(monkeypatch):
    monkeypatch.setattr(sys, "argv", ["studies/t.py", "--budget", "smoke", "--stop-after=4"])
    assert resume_command("studies/t.py", None) == "python studies/t.py --budget smoke --resume"


def test_resume_command_keeps_one_resume_and_drops_only_the_named_options():
    assert resume_command("s.py", ["--resume", "--stop-afterward", "x"]) == "python s.py --resume --stop-afterward x"
    assert resume_command("s.py", ["--seed", "3", "--gens", "5"], drop=("--seed",)) == "python s.py --gens 5 --resume"


def test_writable_directory_creates_missing_parents(tmp_path):
    writable_directory(tmp_path / "a" / "b" / "c")
    assert (tmp_path / "a" / "b" / "c").is_dir()


def test_writable_directory_refuses_a_file_and_an_impossible_path(tmp_path):
    (tmp_path / "f").write_text("")
    with pytest.raises(OutputPathError) as err:
        writable_directory(tmp_path / "f")
    assert str(err.value) == f"output directory {tmp_path / 'f'} is a file"
    with pytest.raises(OutputPathError) as err:
        writable_directory(tmp_path / "f" / "sub")
    assert str(err.value) == f"cannot create output directory {tmp_path / 'f' / 'sub'}: Not a directory"


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write to any directory")
def test_writable_directory_refuses_a_read_only_directory(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        with pytest.raises(OutputPathError) as err:
            writable_directory(ro)
        assert str(err.value) == f"output directory {ro} is not writable"
    finally:
        ro.chmod(0o700)


def test_sigterm_becomes_an_interrupt(sigterm):
    interrupt_on_sigterm()
    handler = signal.getsignal(signal.SIGTERM)
    with pytest.raises(KeyboardInterrupt):
        handler(signal.SIGTERM, None)


def _session(tmp_path, body, capsys, **kw):
    status = run_session(body, script="studies/t.py", argv=["--budget", "smoke", "--stop-after", "3"], label="t",
                         what="T study", out=tmp_path / "out", resume=kw.get("resume", False),
                         checkpoints="checkpoint_*.pkl", where=lambda: "generation 3 of 9 (fbl)")
    return status, capsys.readouterr().err


def _raise(exc):
    def body():
        raise exc
    return body


def test_a_session_returns_its_bodys_status_in_a_locked_directory(tmp_path, capsys, sigterm):
    seen = []

    def body():
        seen.append(signal.getsignal(signal.SIGTERM))
        with pytest.raises(Exception, match="another T study"):
            with DirectoryLock(tmp_path / "out"):
                pass
        return 7

    status, err = _session(tmp_path, body, capsys)
    assert status == 7 and err == ""
    with pytest.raises(KeyboardInterrupt):  # SIGTERM is an interrupt while the study runs
        seen[0](signal.SIGTERM, None)
    with DirectoryLock(tmp_path / "out"):  # released when it ends
        pass


@pytest.mark.parametrize("exc, status, line", [
    (StopStudy(), 0, "stopped after generation 3 of 9 (fbl) as asked; continue with: "
                     "python studies/t.py --budget smoke --resume\n"),
    (KeyboardInterrupt(), 130, "\ninterrupted at generation 3 of 9 (fbl), before the first checkpoint: nothing to "
                               "resume; run it again\n"),
    (CheckpointError("checkpoint c.pkl cannot be read"), 2, "t: error: checkpoint c.pkl cannot be read\n"),
    (OutputPathError("output directory x is a file"), 2, "t: error: output directory x is a file\n"),
    (OSError(28, "No space left on device"), 1, "t: error: [Errno 28] No space left on device\n"),
])
def test_a_session_ends_in_one_line_and_its_status(tmp_path, capsys, sigterm, exc, status, line):
    assert _session(tmp_path, _raise(exc), capsys) == (status, line)


def test_an_interrupt_after_a_checkpoint_says_how_to_resume(tmp_path, capsys, sigterm):
    """Before the first checkpoint the line said 'resume with ... --resume', and that resume started
    afresh (third probe); once one is written it says how to continue."""
    def body():
        (tmp_path / "out" / "checkpoint_a.pkl").write_bytes(b"x")
        raise KeyboardInterrupt

    assert _session(tmp_path, body, capsys) == (130, "\ninterrupted at generation 3 of 9 (fbl); resume with: "
                                                     "python studies/t.py --budget smoke --resume\n")


def test_a_locked_directory_is_bad_input(tmp_path, capsys, sigterm):
    with DirectoryLock(tmp_path / "out", "Table 2 study"):
        status, err = _session(tmp_path, lambda: 0, capsys)
    assert status == 2
    assert err.startswith(f"t: error: another Table 2 study (pid {os.getpid()}) is writing to {tmp_path / 'out'}")


def test_a_fresh_session_removes_earlier_checkpoints_and_says_so(tmp_path, capsys, sigterm):
    (tmp_path / "out").mkdir()
    for name in ("checkpoint_a.pkl", "checkpoint_b.pkl", "other.pkl"):
        (tmp_path / "out" / name).write_text("old")
    status, err = _session(tmp_path, lambda: 0, capsys)
    assert status == 0
    assert sorted(p.name for p in (tmp_path / "out").iterdir() if not p.name.startswith(".")) == ["other.pkl"]
    assert err == (f"starting afresh: removed 2 checkpoint(s) of an earlier study in {tmp_path / 'out'} "
                   "(--resume continues one)\n")
    (tmp_path / "out" / "checkpoint_a.pkl").write_text("old")
    assert _session(tmp_path, lambda: 0, capsys, resume=True) == (0, "")
    assert (tmp_path / "out" / "checkpoint_a.pkl").exists()


def test_a_study_without_checkpoints_ends_an_interrupt_in_one_line(capsys, sigterm):
    """robustness, table3 and convergence ended Ctrl-C in a traceback (third probe)."""
    from pyco.optim.session import exit_quietly_on_interrupt

    def body():
        raise KeyboardInterrupt

    assert exit_quietly_on_interrupt(body, "robustness") == 130
    assert capsys.readouterr().err == "\nrobustness: interrupted (nothing is saved to resume; run it again)\n"
    assert exit_quietly_on_interrupt(lambda: 3, "robustness") == 3


def test_a_seed_is_a_whole_number_of_zero_or_more():
    import argparse

    from pyco.optim.session import seed

    assert seed("0") == 0 and seed("7") == 7
    for bad, words in (("-1", "a seed is 0 or more, got -1"), ("1.5", "'1.5' is not a whole number")):
        with pytest.raises(argparse.ArgumentTypeError, match=re.escape(words)):
            seed(bad)
