"""Shared fixtures: paths to the committed FMUs and the independent reference models."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FMUS = ROOT / "fmus"
MODELICA = ROOT / "modelica"


def pytest_configure(config) -> None:
    """The suite's own cache for the C helper and the compiled loops (subprocesses inherit it): a
    developer's ~/.cache/pyco, with other checkouts' loops in it, never takes part in a test."""
    import os
    import tempfile

    config._pyco_cache = tempfile.TemporaryDirectory(prefix="pyco-test-cache-")
    os.environ["PYCO_CACHE_DIR"] = config._pyco_cache.name


def pytest_unconfigure(config) -> None:
    cache = getattr(config, "_pyco_cache", None)
    if cache is not None:
        cache.cleanup()


def interruptible() -> None:
    """``preexec_fn`` for a child that a test interrupts with SIGINT: a process started in the
    background of a non-interactive shell inherits SIGINT ignored, and Python then installs no
    KeyboardInterrupt handler, so the test would measure how it was launched, not pyco."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.fixture(scope="session")
def dfjm_fmu() -> Path:
    return FMUS / "DFJM.fmu"


@pytest.fixture(scope="session")
def pendulum_fmu() -> Path:
    return FMUS / "Pendulum.fmu"


@pytest.fixture(scope="session")
def reference_fmus(tmp_path_factory):
    """Build the Modelica Reference FMUs from tests/fmus/reference/ (gcc, ~8 s, once per session).

    Returns a function ``(model, fmi_version=2, interfaces=("me", "cs")) -> Path``; the
    ME-only and CS-only variants strip the other interface from the model description.
    """
    import shutil
    import sys

    if shutil.which("gcc") is None:
        pytest.skip("building the Reference FMUs needs gcc")
    sys.path.insert(0, str(ROOT / "tests" / "fmus"))
    from build_reference import build

    out = tmp_path_factory.mktemp("reference-fmus")
    cache: dict = {}

    def get(model: str, fmi_version: int = 2, interfaces: tuple[str, ...] = ("me", "cs")) -> Path:
        key = (model, fmi_version, tuple(interfaces))
        if key not in cache:
            suffix = "" if set(interfaces) == {"me", "cs"} else "_" + "_".join(interfaces)
            cache[key] = build(model, fmi_version, out / f"{fmi_version}.0", tuple(interfaces), suffix=suffix)
        return cache[key]

    return get
