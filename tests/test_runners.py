"""Every runner gives the same results for the same batch; a dying worker fails only its run."""

from __future__ import annotations


import numpy as np
import pytest

from pyco import RunSettings, StateFeedback, Status
from pyco.runners import ProcessRunner, RunSpec, SerialRunner, run_many

from runners.blocks import Segfault

STATES = ["theta", "alpha", "theta_dot", "alpha_dot"]


def final_theta(result):
    return float(result.data["theta"].iloc[-1]) if len(result.data) else float("nan")


def batch(fmu, n=6):
    return [RunSpec(str(fmu), [StateFeedback(STATES, [0.5 + k, 2.0, 0.1, 0.05])], RunSettings(stop_time=0.5), tag=k)
            for k in range(n)]


@pytest.fixture(scope="module")
def serial_results(dfjm_fmu):
    return run_many(batch(dfjm_fmu), progress=False)


def _same(a, b):
    assert [r.tag for r in a] == [r.tag for r in b]
    for x, y in zip(a, b):
        assert x.status == y.status
        assert np.array_equal(x.data.to_numpy(), y.data.to_numpy())


def test_serial_runner_returns_in_order_with_tags(serial_results):
    assert [r.tag for r in serial_results] == list(range(6))
    assert all(r.ok for r in serial_results)
    assert len({final_theta(r) for r in serial_results}) == 6  # the gains differ, so do the runs


def test_process_runner_gives_identical_results(dfjm_fmu, serial_results):
    with ProcessRunner(workers=2) as runner:
        _same(serial_results, runner.run(batch(dfjm_fmu), progress=False))


def test_reduce_ships_a_summary_instead_of_the_data(dfjm_fmu, serial_results):
    specs = [RunSpec(s.plant, s.blocks, s.settings, s.tag, reduce=final_theta) for s in batch(dfjm_fmu)]
    with ProcessRunner(workers=2) as runner:
        results = runner.run(specs, progress=False)
    assert [r.summary for r in results] == [final_theta(r) for r in serial_results]
    assert all(len(r.data) == 0 for r in results)


def recorded(result):
    return result.data.to_numpy().copy()


def _root(a: np.ndarray) -> np.ndarray:
    while a.base is not None:
        a = a.base
    return a


def test_a_reduced_batch_sees_the_same_data_and_keeps_none_of_it(dfjm_fmu, serial_results):
    # reduced runs of a batch are handed views of its record (no copy); the reduce must see exactly
    # the data a kept run gets, and the emptied result must not pin the batch's record
    specs = [RunSpec(s.plant, s.blocks, s.settings, s.tag, reduce=recorded) for s in batch(dfjm_fmu)]
    results = SerialRunner().run(specs, progress=False)
    for r, full in zip(results, serial_results):
        assert np.array_equal(r.summary, full.data.to_numpy())
        assert len(r.data) == 0 and list(r.data.columns) == list(full.data.columns)
        assert _root(r.data.to_numpy()).nbytes == 0


def test_a_dying_worker_fails_its_run_only(dfjm_fmu):
    specs = batch(dfjm_fmu, 4)
    specs.insert(2, RunSpec(str(dfjm_fmu), [Segfault()], RunSettings(stop_time=0.5), tag="crash"))
    with ProcessRunner(workers=2) as runner:
        results = runner.run(specs, progress=False)
        assert [r.tag for r in results] == [0, 1, "crash", 2, 3]
        crashed = results[2]
        assert crashed.status is Status.FMU_ERROR and "SIGSEGV" in crashed.message
        assert all(r.ok for i, r in enumerate(results) if i != 2)
        # the runner replaced the worker and keeps going
        again = runner.run(batch(dfjm_fmu, 2), progress=False)
        assert all(r.ok for r in again)


def test_configuration_errors_still_raise_from_workers(dfjm_fmu):
    """As themselves (a caller handles them by kind: the command line says one line, exit 2), with
    the worker's traceback as a note (they came wrapped in a RuntimeError, a traceback at the CLI)."""
    from pyco import WiringError

    bad = [RunSpec(str(dfjm_fmu), [StateFeedback(["nope"], [1.0])], RunSettings(stop_time=0.1))]
    with ProcessRunner(workers=1) as runner, pytest.raises(WiringError, match="nothing provides") as info:
        runner.run(bad, progress=False)
    assert "raised in a ProcessRunner worker" in info.value.__notes__[0]


@pytest.fixture(scope="module")
def dask_client():
    distributed = pytest.importorskip("distributed")
    import dask

    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                           dashboard_address=None, silence_logs=50)
        client = distributed.Client(cluster)
        yield client
        client.close()
        cluster.close()


def test_dask_runner_gives_identical_results(dfjm_fmu, serial_results, dask_client):
    from pyco.runners import DaskRunner

    _same(serial_results, DaskRunner(client=dask_client).run(batch(dfjm_fmu), progress=False))


def test_dask_dying_worker_fails_its_run_only(dfjm_fmu, dask_client):
    from pyco.runners import DaskRunner

    specs = batch(dfjm_fmu, 3) + [RunSpec(str(dfjm_fmu), [Segfault()], RunSettings(stop_time=0.5), tag="crash")]
    results = DaskRunner(client=dask_client, retry_timeout=60).run(specs, progress=False)
    assert results[-1].status is Status.FMU_ERROR and "died" in results[-1].message
    assert all(r.ok for r in results[:-1])


def test_serial_runner_keeps_plants_open_between_batches(dfjm_fmu):
    with SerialRunner() as runner:
        runner.run(batch(dfjm_fmu, 1), progress=False)
        plant = runner._cache.get(dfjm_fmu)
        inst = plant.instance
        runner.run(batch(dfjm_fmu, 2), progress=False)
        assert plant.instance is inst
