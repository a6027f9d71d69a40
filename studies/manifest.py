"""Provenance of a results folder: what was run, from which commit, when, at which budget.

Every study writes ``manifest.json`` beside its results, so a table can be traced to the code and
settings that made it.
"""

from __future__ import annotations

import json
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Mapping

ROOT = Path(__file__).resolve().parents[1]


def _git(*args: str) -> str:
    try:
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""


def check_study_directory(out: Path, study: str) -> None:
    """Refuse (:class:`~pyco.outputs.OutputPathError`) an output directory whose ``manifest.json``
    is another study's: the two would overwrite each other's manifest (the provenance of the
    results beside it) and readers that check it (robustness of a Table 2 study) would be misled.

    Parameters
    ----------
    out:
        The output directory.
    study:
        This study's name as its manifest records it (``"table2"``).
    """
    from pyco.outputs import OutputPathError

    path = Path(out) / "manifest.json"
    try:
        other = json.loads(path.read_text()).get("study")
    except (OSError, ValueError, AttributeError):
        return  # none, or not a study's: nothing of another study's to overwrite
    if other is not None and other != study:
        raise OutputPathError(f"{out} holds a {other} study's results (its manifest.json): give this {study} study "
                              "a directory of its own (--out)")


def write_manifest(out: Path, study: str, started: float, settings: Mapping[str, Any],
                   staged_for: Path | None = None, resumed: bool | None = None) -> Path:
    """Write ``out/manifest.json``: study, settings, commit (and whether the tree was dirty), times.

    ``staged_for``: ``out`` is a staging directory (:mod:`pyco.optim.staging`) whose files go to
    this directory; the manifest then lists them (``files``) and a resumed study's earlier manifest
    is read there. ``resumed``: whether the study continued a checkpoint (None: whether it was
    asked to, ``--resume`` on the command line)."""
    from importlib.metadata import PackageNotFoundError, version

    def ver(name):
        try:
            return version(name)
        except PackageNotFoundError:
            return None

    manifest = {
        "study": study,
        "command": " ".join([Path(sys.argv[0]).name, *sys.argv[1:]]),
        "settings": dict(settings),
        "commit": _git("rev-parse", "HEAD") or None,
        "uncommitted_changes": bool(_git("status", "--porcelain", "--untracked-files=no")),
        "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(started)),
        "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "seconds": round(time.time() - started, 1),
        "python": platform.python_version(),
        "packages": {p: ver(p) for p in ("numpy", "scipy", "pymoo", "fmpy", "pandas")},
    }
    if staged_for is not None:
        from pyco.optim.staging import published_files

        manifest["files"] = sorted({*published_files(Path(out)), "manifest.json"})
    path = Path(out) / "manifest.json"
    earlier_path = Path(staged_for if staged_for is not None else out) / "manifest.json"
    if resumed is None:
        resumed = "--resume" in sys.argv[1:]
    if resumed and earlier_path.exists():
        # a resumed study's results come from its earlier runs too: keep what they recorded
        try:
            earlier = json.loads(earlier_path.read_text())
        except (OSError, ValueError):
            earlier = {"unreadable": str(earlier_path)}
        manifest["resumed_from"] = [{k: v for k, v in earlier.items() if k != "resumed_from"},
                                    *earlier.get("resumed_from", [])]
    path.write_text(json.dumps(manifest, indent=2, default=str) + "\n")
    return path
