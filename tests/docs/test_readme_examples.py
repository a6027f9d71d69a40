"""The README's Python examples run as printed, from the repository root, and do what the text says."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def _blocks(path: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)


def test_every_python_block_of_the_readme_runs(monkeypatch, capsys):
    monkeypatch.chdir(ROOT)  # the examples name fmus/... from the repository root
    blocks = _blocks(ROOT / "README.md")
    assert len(blocks) >= 2
    for code in blocks:
        scope: dict = {}
        exec(compile(code, "README.md", "exec"), scope)
        res = scope["result"]
        assert res.ok, res.message
        if "Schedule" in code:  # the DFJM example: the hand-typed law and schedule on its own record
            d = res.data
            assert res.stop_time == 15.0 and len(d) == 15001
            law = -(1.0 * d["theta"] + 2.0 * d["alpha"] + 0.1 * d["theta_dot"] + 0.05 * d["alpha_dot"])
            np.testing.assert_allclose(d["u"], law, rtol=1e-12, atol=1e-15)
            assert (d.loc[d["time"] < 5.0, "m"] == 0.403).all() and (d.loc[d["time"] >= 5.0, "m"] == 0.42315).all()
            scope["plant"].close()
    capsys.readouterr()


def test_the_readmes_closed_loop_example_is_the_one_checked_against_scipy():
    """docs/plant-fmus.md's copy is run against an independent scipy loop (test_plant_fmus_doc.py)."""
    readme = next(c for c in _blocks(ROOT / "README.md") if "class PD" in c)
    docs = next(c for c in _blocks(ROOT / "docs" / "plant-fmus.md") if "class PD" in c)
    assert readme == docs
