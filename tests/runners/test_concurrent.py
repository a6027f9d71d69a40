"""One ProcessRunner, several threads calling it at once: each call gets its own runs' results,
a crash stays in its run, and a call cut short by close() or cancel() raises instead of reporting
runs that never ran as failed."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from pyco import RunSettings, StateFeedback, Status
from pyco.runners import ProcessRunner, RunSpec, SerialRunner
from pyco.runners.base import RunnerClosed

from .blocks import Segfault, Sleepy

STATES = ["theta", "alpha", "theta_dot", "alpha_dot"]


def feedback_specs(fmu, gains0: float, n: int = 6) -> list[RunSpec]:
    return [RunSpec(str(fmu), [StateFeedback(STATES, [gains0 + k, 2.0, 0.1, 0.05])], RunSettings(stop_time=0.4),
                    tag=k) for k in range(n)]


def _same(a, b):
    assert [r.tag for r in a] == [r.tag for r in b]
    for x, y in zip(a, b):
        assert (x.status, x.stop_time) == (y.status, y.stop_time), x.tag
        assert np.array_equal(x.data.to_numpy(), y.data.to_numpy()), x.tag


def _in_threads(*calls):
    """Each callable in its own thread, started together; their results (or exceptions) in order."""
    out: list = [None] * len(calls)
    go = threading.Barrier(len(calls))

    def work(i):
        go.wait()
        try:
            out[i] = calls[i]()
        except BaseException as exc:  # noqa: BLE001 - the test looks at it
            out[i] = exc

    threads = [threading.Thread(target=work, args=(i,)) for i in range(len(calls))]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert not any(t.is_alive() for t in threads), "a call never returned"
    return out


def test_calls_from_three_threads_each_get_their_own_results(dfjm_fmu):
    batches = [feedback_specs(dfjm_fmu, g) for g in (0.5, 3.0, 7.0)]
    with SerialRunner() as serial:
        expected = [serial.run(b, progress=False) for b in batches]
    with ProcessRunner(workers=2) as runner:
        got = _in_threads(*[lambda b=b: runner.run(b, progress=False) for b in batches])
        assert not runner._calls and not runner._pumping  # nothing left behind
        again = runner.run(batches[0], progress=False)  # and the pool still works alone
    for e, g in zip(expected, got):
        _same(e, g)
    _same(expected[0], again)


def test_a_crash_in_one_call_fails_its_run_alone_and_not_the_other_calls(dfjm_fmu):
    good = feedback_specs(dfjm_fmu, 0.5)
    crashing = feedback_specs(dfjm_fmu, 3.0, 3)
    crashing.insert(1, RunSpec(str(dfjm_fmu), [Segfault()], RunSettings(stop_time=0.4), tag="crash"))
    with SerialRunner() as serial:
        expected_good = serial.run(good, progress=False)
        expected_rest = serial.run([s for s in crashing if s.tag != "crash"], progress=False)
    with ProcessRunner(workers=2) as runner:
        got_good, got_crashing = _in_threads(lambda: runner.run(good, progress=False),
                                             lambda: runner.run(crashing, progress=False))
    _same(expected_good, got_good)
    crash = got_crashing[1]
    assert crash.status is Status.FMU_ERROR and "died (killed by SIGSEGV)" in crash.message
    _same(expected_rest, [r for r in got_crashing if r.tag != "crash"])


def _cut_short(runner, fmu, stop):
    """A call of two ~3 s runs (300 steps of 10 ms) in another thread, ``stop()`` after 0.5 s: it
    must raise RunnerClosed when stopped, not return (failed) results after the runs."""
    slow = [RunSpec(str(fmu), [Sleepy(0.01)], RunSettings(stop_time=0.3), tag=k) for k in range(2)]
    runner.run(feedback_specs(fmu, 0.5, 2), progress=False)  # workers up, plant loaded
    done: dict = {}

    def call():
        t0 = time.monotonic()
        try:
            done["value"] = runner.run(slow, progress=False)
        except BaseException as exc:  # noqa: BLE001 - the test looks at it
            done["value"] = exc
        done["seconds"] = time.monotonic() - t0

    t = threading.Thread(target=call)
    t.start()
    time.sleep(0.5)
    stop()
    t.join(timeout=60)
    assert isinstance(done["value"], RunnerClosed), done["value"]
    assert done["seconds"] < 2.5


@pytest.mark.parametrize("how", ["cancel", "close"])
def test_a_call_cut_short_raises_and_reports_no_run_as_failed(dfjm_fmu, how):
    with ProcessRunner(workers=2) as runner:
        _cut_short(runner, dfjm_fmu, getattr(runner, how))
        # the runner is usable afterwards, with the right results
        after = runner.run(feedback_specs(dfjm_fmu, 0.5, 2), progress=False)
    with SerialRunner() as serial:
        _same(serial.run(feedback_specs(dfjm_fmu, 0.5, 2), progress=False), after)


def test_a_call_that_cannot_be_sent_raises_in_its_own_thread_and_the_pool_goes_on(dfjm_fmu):
    """A chunk that cannot be pickled (a lambda as reduce) is its own call's error: raised in that
    caller's thread, never in a sibling's, and no worker is left marked busy with it (the next
    call, with one worker, must not wait for a job that was never sent)."""
    bad = [RunSpec(str(dfjm_fmu), [StateFeedback(STATES, [0.5, 2.0, 0.1, 0.05])], RunSettings(stop_time=0.2),
                   reduce=lambda r: r.status)]
    good = feedback_specs(dfjm_fmu, 0.5, 3)
    with SerialRunner() as serial:
        expected = serial.run(good, progress=False)
    with ProcessRunner(workers=1) as runner:
        with pytest.raises(Exception, match="pickle"):
            runner.run(bad, progress=False)
        got_bad, got_good = _in_threads(lambda: runner.run(bad, progress=False),
                                        lambda: runner.run(good, progress=False))
        assert "pickle" in str(got_bad) and not isinstance(got_bad, list)
        _same(expected, got_good)
        _same(expected, runner.run(good, progress=False))


@pytest.fixture(scope="module")
def dask_client():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  silence_logs=50) as cluster, distributed.Client(cluster) as client:
        yield client


def test_dask_calls_from_two_threads_get_their_own_results(dfjm_fmu, dask_client):
    from pyco.runners import DaskRunner

    batches = [feedback_specs(dfjm_fmu, g) for g in (0.5, 3.0)]
    with SerialRunner() as serial:
        expected = [serial.run(b, progress=False) for b in batches]
    runner = DaskRunner(client=dask_client)
    got = _in_threads(*[lambda b=b: runner.run(b, progress=False) for b in batches])
    for e, g in zip(expected, got):
        _same(e, g)


def test_a_dask_call_cut_short_raises_and_reports_no_run_as_failed(dfjm_fmu, dask_client):
    from pyco.runners import DaskRunner

    runner = DaskRunner(client=dask_client)
    _cut_short(runner, dfjm_fmu, runner.cancel)


def test_a_dask_chunk_cancelled_under_its_call_is_run_again_not_raised(dfjm_fmu, dask_client):
    # what a lost scheduler connection or an outside cancel does to a call's tasks: the runs of the
    # cancelled chunk count as lost and run again alone, the call does not fail
    from pyco.runners import DaskRunner

    runner = DaskRunner(client=dask_client)
    runner.run(feedback_specs(dfjm_fmu, 0.5, 2), progress=False)
    captured: list = []
    submit = dask_client.submit

    def capturing(*args, **kwargs):
        captured.append(submit(*args, **kwargs))
        return captured[-1]

    slow = [RunSpec(str(dfjm_fmu), [Sleepy(0.005)], RunSettings(stop_time=0.2), tag=k) for k in range(4)]
    dask_client.submit = capturing
    try:
        threading.Timer(0.5, lambda: dask_client.cancel([captured[0]])).start()
        results = runner.run(slow, progress=False)
    finally:
        dask_client.submit = submit
    assert [r.status for r in results] == [Status.OK] * 4
    assert len(captured) > 2  # the chunks, then the cancelled chunk's runs one by one
