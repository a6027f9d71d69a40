"""Compile the C sources for linux64 and zip them, with the model description, into an FMU.

Both steps are deterministic: the compiler gets no debug information, no build id and fixed file
names, and the archive gets sorted entries with fixed timestamps and permissions, so building the
same model twice gives the same bytes.
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
import zipfile
from pathlib import Path

__all__ = ["ExportError", "compile_binary", "write_fmu"]

_EPOCH = (1980, 1, 1, 0, 0, 0)


class ExportError(RuntimeError):
    """The FMU could not be built (for example, the C compiler failed)."""


def compile_binary(sources: dict[str, str], model_identifier: str, c_files: tuple[str, ...], cc: str = "gcc") -> bytes:
    """Compile ``c_files`` (keys of ``sources``) into ``<model_identifier>.so`` and return its bytes."""
    if shutil.which(cc) is None:
        raise ExportError(f"C compiler {cc!r} not found: it is needed to build binaries/linux64")
    with tempfile.TemporaryDirectory() as tmp:
        build = Path(tmp) / "src"
        build.mkdir()
        for name, text in sources.items():
            (build / name).write_text(text)
        out = f"{model_identifier}.so"
        cmd = [
            cc, "-shared", "-fPIC", "-O2", "-std=c99", "-Wall", "-Wno-unused-parameter",
            "-fvisibility=hidden", "-DCASADI_SYMBOL_EXPORT=", "-Wl,--build-id=none",
            "-ffile-prefix-map=" + str(build) + "=.", "-I.", *c_files, "-o", out, "-lm",
        ]
        proc = subprocess.run(cmd, cwd=build, capture_output=True, text=True)
        if proc.returncode != 0:
            raise ExportError(f"compiling {model_identifier} failed:\n{' '.join(cmd)}\n{proc.stderr}")
        return (build / out).read_bytes()


def write_fmu(path: Path, entries: dict[str, bytes]) -> None:
    """Write a zip archive with sorted entries, fixed dates and fixed permissions."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    with zipfile.ZipFile(tmp, "w") as zf:
        for name in sorted(entries):
            info = zipfile.ZipInfo(name, date_time=_EPOCH)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = (0o755 if name.endswith(".so") else 0o644) << 16
            info.create_system = 3
            zf.writestr(info, entries[name], compresslevel=9)
    tmp.replace(path)
