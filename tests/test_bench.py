"""`make bench` at smoke budget, as a user runs it: every row measured and written (no timing is
asserted: speed is the benchmark's business, not a test's)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from conftest import ROOT

sys.path.insert(0, str(ROOT / "studies"))

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    proc = subprocess.run([sys.executable, str(ROOT / "studies" / "bench.py"), "--budget", "smoke", "--rk4-substeps", "0",
                           "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out, proc.stdout


def test_every_row_is_measured_and_written(bench):
    import bench as module

    out, stdout = bench
    data = json.loads((out / "bench.json").read_text())
    rows = {**data["per_step_us"], **data["alternatives_per_step_us"]}
    assert set(rows) == set(module.KEYS) | set(module.ALTERNATIVES)
    assert all(math.isfinite(v) and v > 0 for v in rows.values()), rows
    table = (out / "bench.md").read_text()
    for key in rows:
        assert key in table, key


def test_the_smoke_budget_says_its_figures_are_indicative(bench):
    _, stdout = bench
    assert "indicative only" in stdout
    assert "results in" in stdout


def test_generation_cost_accounts_for_a_whole_generation(capsys):
    # studies/generation_cost.py splits a Table 2 generation into parts: a worker's batches are the
    # sum of its runs' wall_time (a batch's time shared among its runs), which must fit inside the
    # runner's call; a per-batch time summed per run, or chunks other than the runner's, would not
    import generation_cost

    parts = generation_cost.measure("fbl", generations=1, population=6, workers=2)
    assert 0 < parts["faster_worker_loops"] <= parts["slower_worker_loops"] < parts["generation"]
    assert parts["main_outside_runner"] > 0 and parts["runner_beyond_loops"] > 0


def test_generation_cost_together_splits_the_cores_time_and_finds_the_same_populations(capsys):
    # --together: both searches in turn and at once on one runner; the populations must agree, and
    # the CPU split (main, workers, idle) must add up to the cores' time
    import generation_cost

    assert generation_cost.compare_together(rounds=1, generations=2, population=6, workers=2) == 0
    out = capsys.readouterr().out
    assert "the same populations both ways: yes" in out
    for way in ("in turn", "together"):
        line = next(ln for ln in out.splitlines() if ln.strip().startswith(way) and "main process" in ln)
        main_ms, workers_ms = (float(line.split(k)[1].split("ms")[0]) for k in ("main process", "workers"))
        assert main_ms > 0 and workers_ms > 0
