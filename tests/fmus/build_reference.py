"""Build the Modelica Reference FMUs (tests/fmus/reference/, BSD-2, see its LICENSE.txt) for this machine.

The sources are the FMI project's own test models (github:modelica/Reference-FMUs at commit
1258711a41e28b1c25e058abd04f6214beefa3cb), copied unchanged: the C model, its configuration and its
FMI 2.0 / 3.0 model descriptions. This module compiles one model for one FMI version with gcc, the
way the project's CMakeLists.txt does (one shared library from model.c, fmiNFunctions.c and
cosimulation.c, ``FMI_VERSION`` and ``DISABLE_PREFIX`` defined), and zips it into an ``.fmu``.
Tests build them once per session (a few seconds) instead of committing binaries; no network.

``interfaces`` strips the other interface from the model description, which gives the
Model-Exchange-only (and Co-Simulation-only) variants many exporting tools produce.

Usage as a script: ``python tests/fmus/build_reference.py OUTDIR`` builds every FMU there.
"""

from __future__ import annotations

import platform
import re
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

SOURCES = Path(__file__).resolve().parent / "reference"

FMI2_MODELS = ("BouncingBall", "Dahlquist", "Feedthrough", "Resource", "Stair", "VanDerPol")
FMI3_MODELS = FMI2_MODELS + ("Clocks", "StateSpace")


def _platform_dir(fmi_version: int) -> str:
    machine = platform.machine().lower()
    arch = {"amd64": "x86_64", "x86_64": "x86_64", "aarch64": "aarch64", "arm64": "aarch64"}[machine]
    system = {"Linux": "linux", "Darwin": "darwin", "Windows": "windows"}[platform.system()]
    if fmi_version == 3:
        return f"{arch}-{system}"
    short = {"linux": "linux", "darwin": "darwin", "windows": "win"}[system]
    return f"{short}64" if arch == "x86_64" else f"{short}-{arch}"


def _strip_interface(xml: str, keep: tuple[str, ...], fmi_version: int) -> str:
    tags = {"me": "ModelExchange", "cs": "CoSimulation"}
    for key, tag in tags.items():
        if key not in keep:
            if f"</{tag}>" in xml:
                xml = re.sub(rf"\s*<{tag}\b.*?</{tag}>", "", xml, count=1, flags=re.S)
            else:
                xml = re.sub(rf"\s*<{tag}\b[^>]*/>", "", xml, count=1, flags=re.S)
    return xml


def build(model: str, fmi_version: int, out_dir: Path, interfaces: tuple[str, ...] = ("me", "cs"),
          suffix: str = "") -> Path:
    """Compile ``model`` for FMI ``fmi_version`` (2 or 3) and write ``out_dir/<model><suffix>.fmu``."""
    src = SOURCES / model
    xml = (src / f"FMI{fmi_version}.xml").read_text()
    xml = _strip_interface(xml, interfaces, fmi_version)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f"refmu-{model}{fmi_version}-"))
    try:
        so = work / f"{model}.so"
        cmd = ["gcc", "-shared", "-fPIC", "-O1", "-fvisibility=hidden", f"-DFMI_VERSION={fmi_version}",
               "-DDISABLE_PREFIX", f"-I{SOURCES / 'include'}", f"-I{src}", "-o", str(so),
               str(src / "model.c"), str(SOURCES / "src" / f"fmi{fmi_version}Functions.c"),
               str(SOURCES / "src" / "cosimulation.c"), "-lm"]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"building {model} (FMI {fmi_version}) failed:\n{proc.stderr}")
        fmu = out_dir / f"{model}{suffix}.fmu"
        with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr("modelDescription.xml", xml)
            zf.write(so, f"binaries/{_platform_dir(fmi_version)}/{model}.so")
            if (src / "y.txt").exists():
                zf.write(src / "y.txt", "resources/y.txt")
        return fmu
    finally:
        shutil.rmtree(work, ignore_errors=True)


def main(argv: list[str]) -> int:
    out = Path(argv[0] if argv else "reference-fmus")
    for model in FMI2_MODELS:
        print(build(model, 2, out / "2.0"))
    for model in FMI3_MODELS:
        print(build(model, 3, out / "3.0"))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
