"""Wall-clock limits that hold: checked by time, per run in a batch, and enforced on hung workers."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from pyco import Constant, RunSettings, Status
from pyco.batch import BatchMaster
from pyco.master import Master
from pyco.plant import Plant
from pyco.runners import ProcessRunner, RunSpec

from conftest import ROOT, interruptible

from .blocks import Hang, HangAt, Sleepy


def test_scalar_limit_is_checked_by_time_not_every_1024_steps(dfjm_fmu):
    # 2000 steps of 20 ms would take 40 s; a check every 1024 steps would let 20 s pass
    t0 = time.perf_counter()
    with Master(str(dfjm_fmu), [Sleepy(0.02)]) as master:
        res = master.run(RunSettings(stop_time=2.0, wall_clock_limit=0.2))
    assert res.status is Status.TIMEOUT
    assert time.perf_counter() - t0 < 2.0
    assert 0 < res.stop_time < 0.05  # about ten steps of 1 ms (fewer on a loaded machine), not 1024


def test_batch_limit_is_per_run(dfjm_fmu):
    # each run costs ~20 us per step, alone or in a batch; the batch of 20 as a whole takes ~20x
    # longer (past 1024 steps, where the old check looked once)
    n, settings = 20, RunSettings(stop_time=1.1, wall_clock_limit=0.25)
    with Plant(dfjm_fmu) as plant:
        t0 = time.perf_counter()
        results = BatchMaster(plant, [[Sleepy(20e-6)] for _ in range(n)]).run([settings] * n)
        wall = time.perf_counter() - t0
    assert wall > settings.wall_clock_limit  # the batch exceeded one run's limit ...
    assert all(r.status is Status.OK for r in results)  # ... but no run did


def test_batch_stops_runs_past_their_limit(dfjm_fmu):
    with Plant(dfjm_fmu) as plant:
        results = BatchMaster(plant, [[Sleepy(0.01)] for _ in range(3)]).run(
            [RunSettings(stop_time=5.0, wall_clock_limit=0.3)] * 3)
    assert all(r.status is Status.TIMEOUT for r in results)
    assert all(r.stop_time < 0.1 for r in results)


def test_process_runner_kills_a_hung_worker_and_goes_on(dfjm_fmu):
    # Only the hanging run has a limit: a fresh worker's first run (imports, loading the plant) took
    # 5-9 s under mutmut's instrumented code, and a limit on the healthy runs killed them too there
    # (a failure of the environment, not of the runner). The hang is caught after 0.3 s + grace;
    # the bound asserted is loose for the same reason.
    free, limited = RunSettings(stop_time=0.1), RunSettings(stop_time=0.1, wall_clock_limit=0.3)
    specs = [RunSpec(str(dfjm_fmu), [Constant("u", 0.0)], free, tag="a"),
             RunSpec(str(dfjm_fmu), [Hang()], limited, tag="hang"),
             RunSpec(str(dfjm_fmu), [Constant("u", 0.0)], free, tag="b")]
    with ProcessRunner(workers=1, grace=3.0) as runner:
        t0 = time.perf_counter()
        results = runner.run(specs, progress=False)
        assert time.perf_counter() - t0 < 60  # not the hour the block sleeps
        assert [r.status for r in results] == [Status.OK, Status.TIMEOUT, Status.OK], [r.message for r in results]
        assert "killed" in results[1].message
        assert all(w.process.is_alive() for w in runner._workers)  # a fresh worker took its place


@pytest.mark.slow
def test_a_hung_batch_is_killed_within_one_runs_limit(dfjm_fmu):
    """16 runs in one lockstep chunk, limit 1 s each; the batch hangs after 50 steps. The kill comes
    about 1 s + grace after its last progress, not after the 16 runs' limits summed (17 s)."""
    n, limit, grace = 16, 1.0, 0.5
    settings = RunSettings(stop_time=0.1, wall_clock_limit=limit)
    specs = [RunSpec(str(dfjm_fmu), [HangAt(0.05 if i == 5 else float("inf"))], settings, tag=i) for i in range(n)]
    with ProcessRunner(workers=1, grace=grace, batch_size=n) as runner:
        t0 = time.perf_counter()
        results = runner.run(specs, progress=False)
        wall = time.perf_counter() - t0
    assert [r.status for r in results] == [Status.TIMEOUT if i == 5 else Status.OK for i in range(n)]
    assert "no progress" in results[5].message
    # the hung batch (~1.5 s), the 16 runs again one by one (the hung one ~1.5 s more), new workers
    assert wall < n * limit, f"{wall:.1f} s: the hung batch was only killed after the runs' limits summed"


@pytest.mark.slow
def test_a_slow_batch_that_makes_progress_is_not_killed(dfjm_fmu):
    """16 runs of 0.2 s each (charged to each) in one chunk take ~3.2 s, past one run's limit plus
    grace (2 s): the worker's progress keeps it alive, so its worker is the one it started with."""
    n, limit, grace = 16, 0.5, 1.5
    settings = RunSettings(stop_time=0.4, wall_clock_limit=limit)
    specs = [RunSpec(str(dfjm_fmu), [Sleepy(0.5e-3)], settings, tag=i) for i in range(n)]
    with ProcessRunner(workers=1, grace=grace, batch_size=n) as runner:
        runner._ensure()
        pid = runner._workers[0].process.pid
        t0 = time.perf_counter()
        results = runner.run(specs, progress=False)
        wall = time.perf_counter() - t0
        assert [w.process.pid for w in runner._workers] == [pid]  # not killed and replaced
    assert all(r.status is Status.OK for r in results)
    assert wall > limit + grace  # the batch did outlast one run's limit plus grace


PARENT = textwrap.dedent("""
    import sys
    sys.path[:0] = [{tests!r}, {root!r}]
    from pyco import RunSettings
    from pyco.runners import ProcessRunner, RunSpec
    from runners.blocks import Hang

    if __name__ == "__main__":
        runner = ProcessRunner(workers=1)
        runner._ensure()
        print(runner._workers[0].process.pid, flush=True)
        runner.run([RunSpec({fmu!r}, [Hang()], RunSettings(stop_time=0.1))], progress=False)
""")


def _gone(pid: int, within: float) -> bool:
    end = time.monotonic() + within
    while True:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        if time.monotonic() >= end:
            return False
        time.sleep(0.1)


def _parent_dies(dfjm_fmu, tmp_path, sig) -> None:
    script = tmp_path / "parent.py"
    script.write_text(PARENT.format(tests=str(ROOT / "tests"), root=str(ROOT), fmu=str(dfjm_fmu)))
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=interruptible)
    worker = int(proc.stdout.readline())
    time.sleep(1.0)  # the worker is now stuck in its run
    os.kill(proc.pid, sig)
    proc.wait(timeout=20)
    try:
        # a worker exits within about 0.5 s of its parent once it runs; 60 s because under mutmut's
        # instrumented imports a worker took many seconds to get that far (and failed at 10 s)
        assert _gone(worker, 60), "the worker outlived its parent"
    finally:
        if not _gone(worker, 0):
            os.kill(worker, signal.SIGKILL)


def test_sigterm_to_the_parent_takes_its_workers_down(dfjm_fmu, tmp_path):
    _parent_dies(dfjm_fmu, tmp_path, signal.SIGTERM)


def test_sigint_to_the_parent_takes_its_workers_down(dfjm_fmu, tmp_path):
    _parent_dies(dfjm_fmu, tmp_path, signal.SIGINT)


def test_sigkill_to_the_parent_takes_its_workers_down(dfjm_fmu, tmp_path):
    # no clean-up runs in a killed parent: only the worker's own watch on its parent ends it
    _parent_dies(dfjm_fmu, tmp_path, signal.SIGKILL)


def test_a_batch_of_one_records_like_a_scalar_run(dfjm_fmu):
    settings = RunSettings(stop_time=0.05)
    with Plant(dfjm_fmu) as plant:
        (batched,) = BatchMaster(plant, [[Constant("u", 0.1)]]).run([settings])
        scalar = Master(plant, [Constant("u", 0.1)]).run(settings)
    assert batched.data.equals(scalar.data) and len(batched.data) == 51
