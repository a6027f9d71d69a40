"""The closed-loop example of docs/plant-fmus.md runs as printed and matches an independent scipy loop."""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from reference import PENDULUM_PARAMS, pendulum_rhs, zoh_closed_loop

ROOT = Path(__file__).resolve().parents[2]


def test_doc_closed_loop_example_matches_scipy(monkeypatch):
    text = (ROOT / "docs" / "plant-fmus.md").read_text()
    code = next(c for c in re.findall(r"```python\n(.*?)```", text, flags=re.S) if "class PD" in c)
    monkeypatch.chdir(ROOT)  # the example names fmus/Pendulum.toml from the repository root
    scope: dict = {}
    exec(compile(code, "docs/plant-fmus.md", "exec"), scope)
    res = scope["result"]
    assert res.ok
    step, n = 1e-3, 5000
    xs, us = zoh_closed_loop(lambda x, u, p: pendulum_rhs(x, u, PENDULUM_PARAMS),
                             lambda t, x, z, p: (-2.0 * x[0] - 0.5 * x[1], ()), np.array([0.5, 0.0]), step, n)
    assert np.abs(res.data[["phi", "omega"]].to_numpy() - xs).max() < 1e-6
    assert np.abs(res.data["tau"].to_numpy() - us).max() < 1e-6
