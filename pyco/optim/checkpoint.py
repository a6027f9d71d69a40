"""Checkpoints that know what they belong to, one study per directory, and pymoo run generation by generation.

A checkpoint is a pickle of ``{"format", "identity", "state"}``. The *identity* is a flat mapping
of everything that decides the result (study, controller, budget, population, seed, bounds, the
plant's GUID and content hash, pyco's version, ...): :func:`load_checkpoint` continues only a
checkpoint whose identity equals the one asked for and otherwise raises
:class:`CheckpointMismatch` naming every field that differs, so ``--resume`` can never continue
another study's search under this one's label. Writes go to a uniquely named temporary file in
the same directory, renamed over the old checkpoint (atomic), so an interrupted study resumes from
its last complete step and gives the same result as an uninterrupted one.

:class:`DirectoryLock` keeps a second study out of a directory another one is writing.

:func:`run_checkpointed` drives a pymoo algorithm with all of this; other searches (the DFJM's
sample searches, a tuning command) use :func:`identity`, :func:`save_checkpoint` and
:func:`load_checkpoint` directly.
"""

from __future__ import annotations

import errno
import fcntl
import hashlib
import json
import os
import pickle
import tempfile
import time
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any, Callable, Mapping

from pymoo.core.algorithm import Algorithm
from pymoo.core.problem import Problem

CHECKPOINT_EVERY = 5.0  # s: the most work an interruption inside a generation loses

__all__ = ["run_checkpointed", "run_identity", "identity", "plant_identity", "save_checkpoint", "load_checkpoint",
           "CheckpointError", "CheckpointMismatch", "DirectoryLock", "DirectoryLocked"]

FORMAT = 2  # version 1 was the bare pickled state, without identity


class CheckpointError(ValueError):
    """A checkpoint that cannot be read (corrupt, truncated, not a pyco checkpoint)."""


class CheckpointMismatch(CheckpointError):
    """A checkpoint written for other settings than the ones asked to resume with."""


class DirectoryLocked(RuntimeError):
    """Another process holds the directory's lock (a second study in the same output directory)."""


def _pyco_version() -> str:
    try:
        return version("pyco")
    except PackageNotFoundError:  # run from a source tree that was never installed
        return "unknown"


def _plain(value: Any) -> Any:
    """``value`` as JSON would give it back (tuples as lists, numpy scalars as numbers), so equal means equal."""
    return json.loads(json.dumps(value, default=lambda v: v.item() if hasattr(v, "item") else str(v)))


def file_digest(path: str | Path) -> str:
    """SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def plant_identity(path: str | Path) -> dict[str, str]:
    """The plant's part of an identity: its FMU's GUID and the hash of its FMU and role file.

    ``path`` is the plant's ``.fmu`` (with an optional ``.toml`` of the same stem beside it) or its
    ``.toml``; a changed FMU or changed roles change the identity.
    """
    import fmpy

    path = Path(path)
    if path.suffix == ".toml":
        from ..plant import PlantRoles

        toml, (_, named) = path, PlantRoles.from_toml(path)
        fmu = named or path.with_suffix(".fmu")
    else:
        fmu, toml = path, path.with_suffix(".toml")
    h = hashlib.sha256(file_digest(fmu).encode())
    if toml.exists():
        h.update(file_digest(toml).encode())
    return {"plant": fmu.name, "plant_guid": fmpy.read_model_description(str(fmu), validate=False).guid,
            "plant_sha256": h.hexdigest()}


def identity(**fields: Any) -> dict[str, Any]:
    """What a checkpoint belongs to: ``fields`` (JSON-like values) plus pyco's version.

    Every field that decides the result belongs here; two identities are equal only if every
    field is.
    """
    return _plain({**fields, "pyco_version": _pyco_version()})


def _differences(theirs: Any, ours: Any, path: str = "") -> list[tuple[str, Any, Any]]:
    """Where two identities differ, down to the innermost keys (a scenario's g, not the whole scenario
    cut off at 60 characters before the part that differs): (dotted key, theirs, ours)."""
    if isinstance(theirs, dict) and isinstance(ours, dict):
        out = []
        for k in sorted(set(theirs) | set(ours), key=str):
            a, b = theirs.get(k, _ABSENT), ours.get(k, _ABSENT)
            if a != b:
                out += _differences(a, b, f"{path}.{k}" if path else str(k))
        return out
    return [(path, theirs, ours)]


class _Absent:
    """A key one identity has and the other has not (shown as 'absent', never equal to None)."""

    def __repr__(self) -> str:
        return "absent"


_ABSENT = _Absent()


def _describe(value: Any) -> str:
    if value is _ABSENT:
        return "absent"
    text = json.dumps(value)
    return text if len(text) <= 60 else text[:57] + "..."


def save_checkpoint(path: str | Path, ident: Mapping[str, Any], state: Any) -> None:
    """Write ``state`` with its identity to ``path`` atomically (a unique temporary file renamed over it)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            pickle.dump({"format": FORMAT, "identity": _plain(dict(ident)), "state": state}, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:  # an interrupt mid-write leaves no stray temporary file
        Path(tmp).unlink(missing_ok=True)
        raise


def load_checkpoint(path: str | Path, ident: Mapping[str, Any], ignore: tuple[str, ...] = ()) -> Any:
    """The state saved at ``path`` if it belongs to ``ident``; ``None`` if there is no checkpoint.

    Raises :class:`CheckpointError` for an unreadable file and :class:`CheckpointMismatch`, naming
    each differing field (theirs and ours), for a checkpoint of other settings.

    Parameters
    ----------
    path:
        The checkpoint file.
    ident:
        What it must belong to (:func:`identity`).
    ignore:
        Fields left out of the comparison (the caller checks them itself).
    """
    path = Path(path)
    if not path.exists():
        return None
    hint = "delete it, or run without --resume to start afresh"
    try:
        with open(path, "rb") as f:
            data = pickle.load(f)
    except Exception as exc:  # pickle raises anything from EOFError to UnpicklingError to ValueError
        raise CheckpointError(f"checkpoint {path} cannot be read ({type(exc).__name__}: {exc}): {hint}") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT or "identity" not in data:
        raise CheckpointError(f"checkpoint {path} was written by an older pyco and does not say which settings it "
                              f"belongs to: {hint}")
    theirs, ours = data["identity"], _plain(dict(ident))
    theirs, ours = ({k: v for k, v in d.items() if k not in ignore} for d in (theirs, ours))
    if theirs != ours:
        diff = [f"{k} {_describe(a)} there, {_describe(b)} here"
                for k, a, b in _differences(theirs, ours)]
        raise CheckpointMismatch(f"checkpoint {path} belongs to other settings ({'; '.join(diff)}): resume with the "
                                 f"settings it was written with, or {hint}")
    return data["state"]


class DirectoryLock:
    """An exclusive lock on a directory for as long as a study writes there.

    An advisory ``flock`` on ``<directory>/.pyco.lock``: the kernel releases it when the process
    ends however it ends (SIGKILL included), so a stale lock cannot block the next study.

    Parameters
    ----------
    directory:
        The directory to lock (created if missing).
    what:
        How the holder is named in the refusal (e.g. ``"Table 2 study"``).
    """

    def __init__(self, directory: str | Path, what: str = "study"):
        self.directory = Path(directory)
        self.what = what
        self._fd: int | None = None

    def __enter__(self) -> "DirectoryLock":
        self.directory.mkdir(parents=True, exist_ok=True)
        path = self.directory / ".pyco.lock"
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            pid, _, what = os.pread(fd, 200, 0).decode(errors="replace").strip().partition(" ")
            os.close(fd)
            if exc.errno in (errno.EAGAIN, errno.EACCES):
                raise DirectoryLocked(f"another {what or 'study'} (pid {pid or 'unknown'}) is writing to "
                                      f"{self.directory}: wait for it to finish or choose another output "
                                      "directory") from None
            raise
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()} {self.what}\n".encode(), 0)
        self._fd = fd
        return self

    def __exit__(self, *exc) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing releases the lock
            self._fd = None


def run_identity(ident: Mapping[str, Any] | None, n_gen: int, seed: int) -> dict[str, Any]:
    """The identity :func:`run_checkpointed` writes and checks (``ident`` with the generations and the
    seed), compared with ``ignore=("generations",)``: a caller can check a checkpoint with it early."""
    return {**(ident or identity()), "generations": n_gen, "seed": seed}


def run_checkpointed(algorithm: Algorithm, problem: Problem, n_gen: int, path: str | Path, seed: int,
                     resume: bool = False, on_generation: Callable[[Algorithm, int], None] | None = None,
                     ident: Mapping[str, Any] | None = None,
                     on_resume: Callable[[Algorithm, int], None] | None = None, every: float = CHECKPOINT_EVERY) -> Algorithm:
    """Run ``algorithm`` on ``problem`` for ``n_gen`` generations with a checkpoint at ``path``.

    The checkpoint is written after the last generation, after any generation whose callback
    raises (a stop or an interruption between generations: it holds that generation), and
    otherwise after a generation when ``every`` seconds have passed since the last write. Writing
    after every generation pickled the whole growing archive each time, a main-process cost that
    grew with the square of the generations and took CPU from the workers; an interruption inside
    a generation loses at most ``every`` seconds of work.

    A generation is one ``algorithm.next()`` (the first evaluates the initial population). The
    count of completed generations is stored beside the algorithm: pymoo's own ``n_gen`` runs one
    ahead of it and its termination caches its progress, so neither is trusted on resume.

    A resumed run may ask for more generations than its checkpoint was written for: it continues to
    the new count, with the same result as a fresh run of that many, since the algorithm never sees
    ``n_gen`` (it is set up with a termination it never reaches; this function counts). Fewer
    generations than the checkpoint has done is refused.

    Parameters
    ----------
    algorithm:
        A fresh pymoo algorithm (used unless a checkpoint is resumed).
    problem:
        The problem; its ``runner`` is re-attached to a resumed algorithm.
    n_gen:
        Total number of generations (including those done before an interruption).
    path:
        The checkpoint file.
    seed:
        Random seed of a fresh run.
    resume:
        Continue from ``path`` if it exists and belongs to ``ident`` (else start fresh; a
        checkpoint of other settings, or with more than ``n_gen`` generations done, raises
        :class:`CheckpointMismatch`).
    on_generation:
        Called as ``on_generation(algorithm, generations_done)`` after every generation.
    ident:
        What the checkpoint belongs to (:func:`identity`); ``n_gen`` and ``seed`` are added.
    on_resume:
        Called as ``on_resume(algorithm, generations_done)`` when a checkpoint is continued (the
        algorithm as the checkpoint holds it, its problem's counts included).
    every:
        Seconds between checkpoint writes at most (0: after every generation).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ident = run_identity(ident, n_gen, seed)
    state = load_checkpoint(path, ident, ignore=("generations",)) if resume else None
    if state is not None:
        algorithm, done = state["algorithm"], state["generations_done"]
        if done > n_gen:
            raise CheckpointMismatch(f"checkpoint {path} has {done} generations done, more than the {n_gen} asked "
                                     f"for: resume with at least {done} generations, or run without --resume to "
                                     "start afresh")
        algorithm.problem.runner = problem.runner
        if hasattr(problem, "scenario"):
            # this session's specifications (the identity says they are the checkpoint's settings),
            # with its paths: a study folder moved since then still finds its plant
            algorithm.problem.scenario = problem.scenario
        if on_resume is not None:
            on_resume(algorithm, done)
    else:
        done = 0
        algorithm.setup(problem, termination=("n_gen", 10**9), seed=seed, verbose=False)
    last = time.monotonic()
    while done < n_gen:
        algorithm.next()
        done += 1
        saved = done == n_gen or time.monotonic() - last >= every
        if saved:
            save_checkpoint(path, ident, {"algorithm": algorithm, "generations_done": done})
            last = time.monotonic()
        if on_generation is not None:
            try:
                on_generation(algorithm, done)
            except BaseException:  # a stop, Ctrl-C, an error in the callback: keep this generation
                if not saved:
                    save_checkpoint(path, ident, {"algorithm": algorithm, "generations_done": done})
                raise
    return algorithm
