"""What runs inside a worker, run in this process: the process worker's loop and the Dask task.

The runner tests (``test_runners.py``) drive real worker processes; these call the same worker
code here, so each of its branches is seen, and compare with :func:`pyco.runners.execute` one by one.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import shutil
import threading

import numpy as np
import pytest

from pyco import RunSettings, StateFeedback
from pyco.runners import PlantCache, RunSpec, execute, make_runner, ProcessRunner, SerialRunner
from pyco.runners.processes import _death, _worker

STATES = ["theta", "alpha", "theta_dot", "alpha_dot"]


def final_theta(result):
    return float(result.data["theta"].iloc[-1])


def _specs(fmu, n=3, **kw):
    return [RunSpec(str(fmu), [StateFeedback(STATES, [0.5 + k, 2.0, 0.1, 0.05])], RunSettings(stop_time=0.05), tag=k, **kw)
            for k in range(n)]


def _alone(specs):
    cache = PlantCache()
    try:
        return [execute(s, cache) for s in specs]
    finally:
        cache.close()


def _same(a, b):
    assert [r.tag for r in a] == [r.tag for r in b]
    for x, y in zip(a, b):
        assert x.status == y.status and np.array_equal(x.data.to_numpy(), y.data.to_numpy())


def test_process_worker_loop_runs_jobs_and_returns_errors(dfjm_fmu):
    parent, child = mp.Pipe()
    thread = threading.Thread(target=_worker, args=(child, os.getpid()), daemon=True)
    thread.start()
    specs = _specs(dfjm_fmu)
    parent.send(((0, 1, 2), specs))
    assert parent.poll(120), "the worker loop did not answer"
    index, ok, results = parent.recv()
    assert index == (0, 1, 2) and ok is True
    _same(_alone(specs), results)
    bad = [RunSpec(str(dfjm_fmu), [StateFeedback(["nope"], [1.0])], RunSettings(stop_time=0.1))]
    parent.send(((7,), bad))
    assert parent.poll(120), "the worker loop did not answer"
    index, ok, (exc, tb) = parent.recv()
    assert index == (7,) and ok is False and "nothing provides" in str(exc) and "Traceback" in tb
    parent.send(None)  # the worker stops on None
    thread.join(timeout=10)
    assert not thread.is_alive()


def test_death_says_how_a_worker_died():
    assert _death(-11) == "killed by SIGSEGV"
    assert _death(-9) == "killed by SIGKILL"
    assert _death(-200) == "killed by signal 200"
    assert _death(3) == "exited with code 3"
    assert _death(None) == "exited with code None"


def test_make_runner_picks_by_the_command_line():
    serial = make_runner(1)
    assert type(serial) is SerialRunner
    assert type(make_runner()) is SerialRunner  # the default: one, in this process
    with pytest.raises(ValueError, match="at least 1"):  # zero workers is a mistake, not a request for serial
        make_runner(0)
    isolated = make_runner(1, isolate=True)
    assert type(isolated) is ProcessRunner and isolated.n_workers == 1
    isolated.close()
    for n in (2, 3):
        procs = make_runner(n)
        assert type(procs) is ProcessRunner and procs.n_workers == n
        procs.close()


def test_dask_task_runs_in_process_and_unpacks_the_plant_files(dfjm_fmu, tmp_path):
    distributed = pytest.importorskip("distributed")
    from pyco.runners import DaskRunner
    from pyco.runners.dask import _plant_files

    toml = tmp_path / "plant.toml"
    shutil.copy(dfjm_fmu, tmp_path / "DFJM.fmu")
    toml.write_text(dfjm_fmu.with_suffix(".toml").read_text())  # names DFJM.fmu, beside it
    files = _plant_files(toml)
    assert sorted(files) == ["DFJM.fmu", "plant.toml"] and files["DFJM.fmu"] == dfjm_fmu.read_bytes()
    assert sorted(_plant_files(dfjm_fmu)) == ["DFJM.fmu", "DFJM.toml"]
    specs = _specs(dfjm_fmu, 4, reduce=final_theta) + _specs(toml, 1)
    with distributed.LocalCluster(processes=False, n_workers=1, threads_per_worker=1, dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            got = DaskRunner(client=client, batch_size=2).run(specs, progress=False)
        by_address = make_runner(scheduler=cluster.scheduler_address)  # what --scheduler ADDRESS makes
        assert type(by_address) is DaskRunner and by_address.client.scheduler.address == cluster.scheduler_address
        by_address.close()
    want = _alone(specs)
    assert [r.tag for r in got] == [s.tag for s in specs]
    assert [r.summary for r in got[:4]] == [r.summary for r in want[:4]] and len(set(r.summary for r in got[:4])) == 4
    _same(want[4:], got[4:])
    with pytest.raises(ValueError, match="scheduler address or a client"):
        DaskRunner()


def test_a_script_without_a_main_guard_is_told_so_not_that_its_runs_died(tmp_path, pendulum_fmu):
    """multiprocessing imports the main script again in each worker; without the guard the worker
    dies starting a runner of its own. Every run came back as fmu_error 'the worker process running
    this run died (exited with code 1)', a fresh worker per run, blaming the FMU."""
    import subprocess
    import sys

    script = tmp_path / "no_guard.py"
    script.write_text(
        "from pyco import Constant, RunSettings\n"
        "from pyco.runners import ProcessRunner, RunSpec\n"
        f"specs = [RunSpec(plant={str(pendulum_fmu)!r}, blocks=[Constant('tau', 0.1)], "
        "settings=RunSettings(stop_time=0.01, step=1e-3))] * 3\n"
        "with ProcessRunner(workers=1) as runner:\n"
        "    print([r.status.value for r in runner.run(specs, progress=False)])\n")
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    res = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120, cwd=tmp_path,
                         env={**os.environ, "PYTHONPATH": root})
    assert res.returncode != 0 and "fmu_error" not in res.stdout
    assert "a worker process exited with code 1 before it started; in a script, create the runner and run under " \
           "`if __name__ == \"__main__\":`" in res.stderr, res.stderr[-2000:]
