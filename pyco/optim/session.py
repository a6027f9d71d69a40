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
from typing import Iterator, Sequence

from ..outputs import OutputPathError
from .checkpoint import DirectoryLock

__all__ = ["study_directory", "positive", "resume_command", "interrupt_on_sigterm"]


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def interrupt_on_sigterm() -> None:
    """Treat SIGTERM like Ctrl-C: the study stops its workers and says where it stopped."""
    signal.signal(signal.SIGTERM, _interrupt)


def positive(text: str) -> int:
    """An argparse type: a whole number >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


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


@contextmanager
def study_directory(out: Path, what: str, resume: bool, checkpoints: str) -> Iterator[Path]:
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
        Glob pattern of the study's checkpoint files in ``out``.
    """
    out = Path(out)
    writable_directory(out)
    with DirectoryLock(out, what):
        if not resume:
            stale = sorted(out.glob(checkpoints))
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
