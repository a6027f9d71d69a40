"""A study's session on the command line: its output directory, its arguments, how to resume it.

:func:`study_directory` checks the output directory before anything runs (a directory, writable),
locks it against a second study and, unless resuming, removes the checkpoints an earlier study
left there, so a fresh run can never pick one up.
"""

from __future__ import annotations

import argparse
import os
import shlex
import signal
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator, Sequence

from ..outputs import OutputPathError
from .checkpoint import CheckpointError, DirectoryLock, DirectoryLocked

__all__ = ["study_directory", "positive", "resume_command", "interrupt_on_sigterm", "StopStudy", "run_session"]


class StopStudy(Exception):
    """``--stop-after N`` reached: the checkpoint is written, the study ends as if interrupted."""


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def interrupt_on_sigterm() -> None:
    """Treat SIGTERM like Ctrl-C: the study stops its workers and says where it stopped."""
    signal.signal(signal.SIGTERM, _interrupt)


def _whole(text: str, least: int, too_small: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < least:
        raise argparse.ArgumentTypeError(f"{too_small}, got {value}")
    return value


def positive(text: str) -> int:
    """An argparse type: a whole number >= 1."""
    return _whole(text, 1, "must be at least 1")


def seed(text: str) -> int:
    """An argparse type: a random seed, a whole number >= 0 (numpy's generators take no other)."""
    return _whole(text, 0, "a seed is 0 or more")


def exit_quietly_on_interrupt(main: Callable[[], int], label: str) -> int:
    """Run a study's ``main`` that has no checkpoint; Ctrl-C or SIGTERM ends it in one line, exit 130
    (nothing to resume: run it again).

    Parameters
    ----------
    main:
        The study's entry point.
    label:
        The prefix of the line (``"robustness"``).
    """
    interrupt_on_sigterm()
    try:
        return main()
    except KeyboardInterrupt:
        print(f"\n{label}: interrupted (nothing is saved to resume; run it again)", file=sys.stderr)
        return 130


def writable_directory(path: Path) -> None:
    """Refuse (:class:`~pyco.outputs.OutputPathError`, one line) an output directory that is a file or cannot be written."""
    if path.exists() and not path.is_dir():
        raise OutputPathError(f"output directory {path} is a file")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputPathError(f"cannot create output directory {path}: {exc.strerror}") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise OutputPathError(f"output directory {path} is not writable")


def _patterns(checkpoints: str | Sequence[str]) -> list[str]:
    return [checkpoints] if isinstance(checkpoints, str) else list(checkpoints)


@contextmanager
def study_directory(out: Path, what: str, resume: bool, checkpoints: str | Sequence[str]) -> Iterator[Path]:
    """Hold ``out`` for one study: checked, locked, stale checkpoints removed unless ``resume``.

    Raises :class:`~pyco.outputs.OutputPathError` for a directory that cannot be written and
    :class:`~pyco.optim.checkpoint.DirectoryLocked` when another study holds it.

    Parameters
    ----------
    out:
        The output directory.
    what:
        The study's name in messages (``"Table 2 study"``).
    resume:
        Keep the checkpoints (the study checks they belong to it before continuing one).
    checkpoints:
        Glob pattern(s) of the study's own checkpoint files in ``out`` (relative, ``**`` for
        subdirectories): only those are removed, never another study's in the same directory.
    """
    out = Path(out)
    writable_directory(out)
    patterns = _patterns(checkpoints)
    with DirectoryLock(out, what):
        if not resume:
            stale = sorted({p for pattern in patterns for p in out.glob(pattern)})
            for path in stale:
                path.unlink()
            if stale:
                print(f"starting afresh: removed {len(stale)} checkpoint(s) of an earlier study in {out} "
                      "(--resume continues one)", file=sys.stderr)
        yield out


def resume_command(script: str, argv: Sequence[str] | None, drop: Sequence[str] = ("--stop-after",)) -> str:
    """The command line that resumes this one: ``script``, the same arguments without ``drop``, ``--resume``."""
    args = list(sys.argv[1:] if argv is None else argv)
    kept: list[str] = []
    skip = False
    for a in args:
        if skip:
            skip = False
        elif a in drop:
            skip = True  # and its value
        elif not any(a.startswith(d + "=") for d in drop):
            kept.append(a)
    if "--resume" not in kept:
        kept.append("--resume")
    return shlex.join(["python", script, *kept])


def run_session(body: Callable[[], int], *, script: str, argv: Sequence[str] | None, label: str, what: str,
                out: Path, resume: bool, checkpoints: str | Sequence[str], where: Callable[[], str]) -> int:
    """Run a study's ``body`` in its :func:`study_directory` and end it in one line and an exit status.

    ``--stop-after`` (:class:`StopStudy`, exit 0) and Ctrl-C or SIGTERM (exit 130) say where the
    study stopped and the command that resumes it; bad input (a checkpoint of other settings, a
    locked or unwritable directory) exits 2, a failed write (a full disk) 1; none is a traceback.

    Parameters
    ----------
    body:
        The study itself; its return value is the exit status.
    script:
        The study's script as the user runs it (``"studies/table2.py"``), for the resume command.
    argv:
        The arguments it was run with (``None``: ``sys.argv[1:]``).
    label:
        The prefix of error lines (``"table2"``).
    what, out, resume, checkpoints:
        As :func:`study_directory` takes them.
    where:
        Where the study is, for the stop and interrupt lines (``"generation 3 of 100 (fbl)"``).
    """
    interrupt_on_sigterm()
    try:
        with study_directory(out, what, resume, checkpoints):
            return body()
    except StopStudy:
        print(f"stopped after {where()} as asked; continue with: {resume_command(script, argv)}", file=sys.stderr)
        return 0
    except KeyboardInterrupt:
        if any(next(Path(out).glob(p), None) for p in _patterns(checkpoints)):
            print(f"\ninterrupted at {where()}; resume with: {resume_command(script, argv)}", file=sys.stderr)
        else:  # before the first checkpoint: a resume would start afresh, so say so
            print(f"\ninterrupted at {where()}, before the first checkpoint: nothing to resume; run it again",
                  file=sys.stderr)
        return 130
    except (CheckpointError, DirectoryLocked, OutputPathError) as exc:  # bad input: nothing ran
        print(f"{label}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a full disk, say: the study failed
        print(f"{label}: error: {exc}", file=sys.stderr)
        return 1
