"""Shared fixtures: paths to the committed FMUs and the independent reference models."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FMUS = ROOT / "fmus"
MODELICA = ROOT / "modelica"


@pytest.fixture(scope="session")
def dfjm_fmu() -> Path:
    return FMUS / "DFJM.fmu"


@pytest.fixture(scope="session")
def pendulum_fmu() -> Path:
    return FMUS / "Pendulum.fmu"
