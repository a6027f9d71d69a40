"""A study's results appear all at once, or not at all.

A study writes its fronts, tables and figures over some minutes; re-run in the same directory and
stopped half way (Ctrl-C, a failed run, a full disk), it used to leave new fronts beside the old
run's table, which nothing marked as stale. Here every result goes to ``OUT/.pyco-incomplete/``
first, and :func:`publish` moves the lot into ``OUT`` at the end: the results there are always one
finished run's. A stopped run leaves the earlier results as they were (its checkpoints, which are
not results, sit beside them for ``--resume``).

Result files of an earlier run that this one does not write again (the front of a reading, the
folder of a seed no longer asked for) would stay beside the new results, looking current:
:func:`publish` removes them, and only files named as the study names its own results (the
study's glob patterns: never a checkpoint, another study's file or the user's own).

    >>> import tempfile
    >>> out = Path(tempfile.mkdtemp())
    >>> stage = stage_directory(out)
    >>> _ = (stage / "table.csv").write_text("a\\n1\\n")
    >>> [p.name for p in publish(stage, out, own=("table.csv",))]
    ['table.csv']
"""

from __future__ import annotations

import os
import shutil
import signal
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator, Sequence

from ..outputs import OutputPathError

__all__ = ["STAGE", "check_stage", "stage_directory", "published_files", "publish"]

STAGE = ".pyco-incomplete"  # hidden, and named for pyco: never mistaken for results, nor a user's folder
_MARK = ".pyco-stage"  # inside a stage: only a folder carrying it is ever removed as one


def check_stage(out: Path) -> None:
    """Raise :class:`~pyco.outputs.OutputPathError` if ``out/.pyco-incomplete`` exists and is not a
    stage of pyco's (a file, or a folder without its mark): call it before the study runs, so the
    refusal comes before the work, not after.

    Parameters
    ----------
    out:
        The study's output directory.
    """
    stage = Path(out) / STAGE
    if stage.is_symlink() or (stage.exists() and not (stage.is_dir() and (stage / _MARK).is_file())):
        raise OutputPathError(f"{stage} exists and is not a pyco staging folder: move it away (pyco writes a "
                              "study's results there before publishing them)")


def stage_directory(out: Path) -> Path:
    """An empty ``out/.pyco-incomplete/`` for a run's results (an earlier stopped run's is removed:
    it was never published, so it is nobody's result).

    Parameters
    ----------
    out:
        The study's output directory (held by :func:`pyco.optim.session.study_directory`).
    """
    check_stage(out)
    stage = Path(out) / STAGE
    if stage.exists():
        shutil.rmtree(stage)
    stage.mkdir(parents=True)
    (stage / _MARK).write_text("a pyco study's results before they are published\n")
    return stage


def published_files(stage: Path) -> list[str]:
    """Every result file under ``stage``, as paths relative to it (sorted; the manifest's ``files``).

    Parameters
    ----------
    stage:
        The run's staging directory.
    """
    return sorted(p.relative_to(stage).as_posix() for p in Path(stage).rglob("*")
                  if p.is_file() and p.name != _MARK)


def _through_link(out: Path, path: Path) -> bool:
    """Whether ``path`` or a folder between ``out`` and it is a symbolic link."""
    p = path
    while p != out:
        if p.is_symlink():
            return True
        p = p.parent
    return False


@contextmanager
def _signals_held() -> Iterator[None]:
    # Ctrl-C or SIGTERM between the removals and the moves would leave half old, half new results:
    # a signal that comes meanwhile is held and handled once the moves are done (Python runs
    # handlers in the main thread, whichever thread the signal reached, so the handler is swapped)
    caught: list[int] = []
    try:
        before = {s: signal.signal(s, lambda n, _frame: caught.append(n)) for s in (signal.SIGINT, signal.SIGTERM)}
    except ValueError:  # not the main thread: its handlers are not ours to swap
        yield
        return
    try:
        yield
    finally:
        for s, handler in before.items():
            signal.signal(s, signal.SIG_DFL if handler is None else handler)  # None: set outside Python
        for n in caught[:1]:
            signal.raise_signal(n)  # now, to the handler the study had


def publish(stage: Path, out: Path, own: Sequence[str]) -> list[Path]:
    """Move the run's results from ``stage`` into ``out`` and remove ``stage``; returns the published
    paths. First removes the files in ``out`` that match ``own`` and that this run does not write
    (an earlier run's leftovers); nothing else in ``out`` is touched, and nothing through a
    symbolic link. A result the user made a symbolic link is written through it, as before.

    Parameters
    ----------
    stage:
        The run's staging directory (from :func:`stage_directory`).
    out:
        The output directory the results go to.
    own:
        Glob patterns (relative to ``out``, e.g. ``"seed_*/front_fbl.csv"``) that only this study's
        result files match.
    """
    stage, out = Path(stage), Path(out)
    new = published_files(stage)
    with _signals_held():
        leftovers = {p for pattern in own for p in out.glob(pattern)
                     if p.is_file() and p.relative_to(out).as_posix() not in new}
        for path in sorted(leftovers):
            if _through_link(out, path):
                continue
            path.unlink()
            if path.parent != out:
                try:
                    path.parent.rmdir()  # an emptied seed folder; one still holding files stays
                except OSError:
                    pass
        # the manifest last, so that it never lists files that are not there yet
        for rel in sorted(new, key=lambda r: r == "manifest.json"):
            source, target = stage / rel, out / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            if target.is_symlink():
                shutil.copyfile(source, target)  # through the link, as a plain write would go
                source.unlink()
            else:
                os.replace(source, target)
        shutil.rmtree(stage)
    return [out / rel for rel in new]
