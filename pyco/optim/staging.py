"""A study's results appear all at once, or not at all.

A study writes its fronts, tables and figures over some minutes; re-run in the same directory and
stopped half way (Ctrl-C, a failed run, a full disk), it used to leave new fronts beside the old
run's table, which nothing marked as stale. Here every result goes to ``OUT/.incomplete/`` first,
and :func:`publish` moves the lot into ``OUT`` at the end: the files there are always one
finished run's. A stopped run leaves the earlier results as they were (its checkpoints, which
are not results, sit beside them for ``--resume``).

Files an earlier run of the same study published and this one does not write again (the front
of a reading or the folder of a seed no longer asked for) would otherwise stay beside the new
results, looking current; the manifest lists what each run published (``files``), so
:func:`publish` removes the earlier run's leftovers, and only its own.

    >>> import tempfile, json
    >>> out = Path(tempfile.mkdtemp())
    >>> stage = stage_directory(out)
    >>> _ = (stage / "table.csv").write_text("a\\n1\\n")
    >>> _ = (stage / "manifest.json").write_text(json.dumps({"study": "demo", "files": ["table.csv"]}))
    >>> [p.name for p in publish(stage, out)]
    ['manifest.json', 'table.csv']
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

__all__ = ["STAGE", "stage_directory", "published_files", "publish"]

STAGE = ".incomplete"  # hidden: never mistaken for results


def stage_directory(out: Path) -> Path:
    """An empty ``out/.incomplete/`` for a run's results (an earlier stopped run's is removed: it was
    never published, so it is nobody's result).

    Parameters
    ----------
    out:
        The study's output directory (held by :func:`pyco.optim.session.study_directory`).
    """
    stage = Path(out) / STAGE
    if stage.exists():
        shutil.rmtree(stage)
    stage.mkdir(parents=True)
    return stage


def published_files(stage: Path) -> list[str]:
    """Every file under ``stage``, as paths relative to it (sorted; the manifest's ``files``).

    Parameters
    ----------
    stage:
        The run's staging directory.
    """
    return sorted(p.relative_to(stage).as_posix() for p in Path(stage).rglob("*") if p.is_file())


def _listed(manifest: Path) -> tuple[str | None, list[str]]:
    try:
        m = json.loads(manifest.read_text())
        return m.get("study"), [str(f) for f in m.get("files", [])]
    except (OSError, ValueError, AttributeError):
        return None, []


def publish(stage: Path, out: Path) -> list[Path]:
    """Move the run's results from ``stage`` into ``out`` and remove ``stage``; returns the published
    paths. The earlier run's files that this run does not replace are removed first when the
    manifest in ``out`` is the same study's (``study``) and lists them (``files``); nothing else in
    ``out`` is touched (checkpoints, another study's files, the user's own).

    Parameters
    ----------
    stage:
        The run's staging directory; its ``manifest.json`` (if any) names the study.
    out:
        The output directory the results go to.
    """
    stage, out = Path(stage), Path(out)
    new = published_files(stage)
    study, _ = _listed(stage / "manifest.json")
    old_study, old_files = _listed(out / "manifest.json")
    if study is not None and old_study == study:
        for rel in set(old_files) - set(new):
            target = out / rel
            if target.is_file() and out.resolve() in target.resolve().parents:  # never outside out
                target.unlink()
                if target.parent != out and not any(target.parent.iterdir()):
                    target.parent.rmdir()  # an emptied seed folder
    # the manifest last, so that it never lists files that are not there yet
    for rel in sorted(new, key=lambda r: r == "manifest.json"):
        target = out / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        os.replace(stage / rel, target)
    shutil.rmtree(stage)
    return [out / rel for rel in new]
