"""Output files that cannot clobber their inputs: checked before a run, written whole or not at all.

:func:`check_outputs` runs before any simulation, so a bad path costs nothing and destroys
nothing; :func:`write_atomic` writes to a temporary file beside the target and renames it, so an
interrupted or failing write (a full disk) leaves the old file, never half a new one.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Callable, Mapping, Sequence

__all__ = ["OutputPathError", "check_outputs", "write_atomic"]


class OutputPathError(ValueError):
    """An output path that cannot or must not be written."""


def _same(a: Path, b: Path) -> bool:
    if a.exists() and b.exists():
        return os.path.samefile(a, b)
    return a.resolve() == b.resolve()


def check_outputs(outputs: Mapping[str, str | Path | None], inputs: Sequence[str | Path] = ()) -> None:
    """Refuse outputs that are directories, unwritable, one of ``inputs`` or each other.

    Parameters
    ----------
    outputs:
        Option name (for the message, e.g. ``"--output-file"``) -> path; ``None`` entries are skipped.
    inputs:
        Files the run reads (the FMU, its role file): never to be overwritten.
    """
    seen: dict[str, Path] = {}
    for flag, value in outputs.items():
        if value is None:
            continue
        path = Path(value)
        if path.is_dir():
            raise OutputPathError(f"{flag} {path} is a directory; give a file name")
        for inp in inputs:
            if _same(path, Path(inp)):
                raise OutputPathError(f"{flag} {path} is an input of the run; writing it would destroy it")
        for other_flag, other in seen.items():
            if _same(path, other):
                raise OutputPathError(f"{flag} and {other_flag} are the same file ({path}); give two names")
        parent = path.parent
        try:
            parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputPathError(f"{flag} {path}: cannot create its directory: {exc.strerror}") from None
        if not parent.is_dir():
            raise OutputPathError(f"{flag} {path}: {parent} is not a directory")
        if not os.access(parent, os.W_OK | os.X_OK):
            raise OutputPathError(f"{flag} {path}: directory {parent} is not writable")
        if path.exists() and not os.access(path, os.W_OK):
            raise OutputPathError(f"{flag} {path} exists and is not writable")
        seen[flag] = path


def write_atomic(path: str | Path, write: Callable[[Path], None]) -> None:
    """Call ``write(tmp)`` on a temporary file beside ``path``, then rename it over ``path``.

    On any failure the temporary file is removed and ``path`` keeps its old content.
    """
    path = Path(path)
    # the real suffix last: writers that pick a format by it (matplotlib) still see it
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=f".tmp{path.suffix}")
    os.close(fd)
    try:
        write(Path(tmp))
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except OSError as exc:  # a full disk, a file size limit: name the file
        Path(tmp).unlink(missing_ok=True)
        raise OSError(f"cannot write {path}: {exc.strerror or exc}") from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
