"""One failure stays one failure: the same mixed batch gets the same statuses on every path."""

from __future__ import annotations

import numpy as np
import pytest

from pyco import RunSettings, Status
from pyco.runners import ProcessRunner, RunSpec, SerialRunner

from .blocks import Diagnosed, Feedback

GOOD = [0.5, 2.0, 0.1, 0.05]
SETTINGS = RunSettings(stop_time=0.5, bound=100.0)


def mixed(fmu) -> tuple[list[RunSpec], list[Status]]:
    """Runs that finish, raise (two ways), make the FMU fail and diverge, with their expected status."""
    cases = [
        (Feedback(GOOD), SETTINGS, Status.OK),
        (Feedback(GOOD, divisor=0.0), SETTINGS, Status.ERROR),  # ZeroDivisionError (scalar), inf (arrays)
        (Feedback([0.7, 2.0, 0.1, 0.05]), SETTINGS, Status.OK),
        (Feedback(GOOD, trip=0.25), SETTINGS, Status.ERROR),  # raises, on arrays for the whole batch
        (Feedback(GOOD), RunSettings(stop_time=0.5, bound=100.0, parameters={"J_eq": 1e-300}), Status.FMU_ERROR),
        (Feedback([-50.0, -50.0, -5.0, -5.0]), SETTINGS, Status.DIVERGED),
        (Feedback([1.5, 2.0, 0.1, 0.05]), SETTINGS, Status.OK),
    ]
    return [RunSpec(str(fmu), [b], s, tag=i) for i, (b, s, _) in enumerate(cases)], [st for _, _, st in cases]


@pytest.fixture(scope="module")
def scalar(dfjm_fmu):
    specs, expected = mixed(dfjm_fmu)
    with SerialRunner(batch_size=1) as runner:
        results = runner.run(specs, progress=False)
    assert [r.status for r in results] == expected
    return results


def _same(a, b):
    assert [r.tag for r in b] == [r.tag for r in a]
    for x, y in zip(a, b):
        assert (x.status, x.stop_time) == (y.status, y.stop_time), x.tag
        assert np.array_equal(x.data.to_numpy(), y.data.to_numpy()), x.tag
        if x.status is Status.ERROR:
            assert y.message == x.message


def test_scalar_path_names_the_exception(scalar):
    assert "ZeroDivisionError" in scalar[1].message
    assert scalar[3].message == "at t = 0.25: RuntimeError: tripped at t = 0.25"
    assert 0.249 < scalar[3].stop_time < 0.251


def test_batched_path_agrees(dfjm_fmu, scalar):
    specs, _ = mixed(dfjm_fmu)
    with SerialRunner() as runner:
        _same(scalar, runner.run(specs, progress=False))


def test_process_path_agrees_and_loses_no_other_run(dfjm_fmu, scalar):
    specs, _ = mixed(dfjm_fmu)
    with ProcessRunner(workers=2) as runner:
        _same(scalar, runner.run(specs, progress=False))


def test_dask_path_agrees(dfjm_fmu, scalar):
    distributed = pytest.importorskip("distributed")
    from pyco.runners import DaskRunner

    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None,
                                  silence_logs=50) as cluster, distributed.Client(cluster) as client:
        specs, _ = mixed(dfjm_fmu)
        _same(scalar, DaskRunner(client=client).run(specs, progress=False))


def test_a_diagnostic_dividing_by_zero_is_an_error_in_the_batch_too(dfjm_fmu):
    """A block output that feeds nothing into the plant: inf on arrays, ZeroDivisionError in the scalar master."""
    specs = [RunSpec(str(dfjm_fmu), [Diagnosed(GOOD, divisor=d)], SETTINGS, tag=i) for i, d in enumerate([1.0, 0.0, 2.0])]
    with SerialRunner(batch_size=1) as runner:
        scalar = runner.run(specs, progress=False)
    assert [r.status for r in scalar] == [Status.OK, Status.ERROR, Status.OK]
    assert "ZeroDivisionError" in scalar[1].message
    with SerialRunner() as runner:
        _same(scalar, runner.run(specs, progress=False))


def test_dask_workers_replace_planted_files_before_loading(tmp_path, monkeypatch, dfjm_fmu):
    from pyco.runners.dask import _materialise

    monkeypatch.setenv("PYCO_CACHE_DIR", str(tmp_path / "cache"))
    files = {"DFJM.fmu": dfjm_fmu.read_bytes()}
    folder = _materialise("d1", files)
    assert oct(folder.stat().st_mode & 0o777) == "0o700"
    (folder / "DFJM.fmu").write_bytes(b"planted")  # someone else's FMU in its place
    assert _materialise("d1", files) == folder
    assert (folder / "DFJM.fmu").read_bytes() == files["DFJM.fmu"]
