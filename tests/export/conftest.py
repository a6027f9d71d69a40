"""Models for the exporter's tests, and their FMUs, built once per session."""

from __future__ import annotations

from pathlib import Path

import pytest

MODELS = Path(__file__).parent / "models"


@pytest.fixture(scope="session")
def built(tmp_path_factory):
    """``built(file, model)`` -> path of the FMU, exported once per session."""
    pytest.importorskip("rumoca")
    from pyco.export import export_fmu

    out = tmp_path_factory.mktemp("export_fmus")
    cache: dict[tuple[str, str], Path] = {}

    def build(file: str, model: str) -> Path:
        key = (file, model)
        if key not in cache:
            cache[key] = export_fmu(MODELS / file, out / f"{model}.fmu", model=model).path
        return cache[key]

    return build
