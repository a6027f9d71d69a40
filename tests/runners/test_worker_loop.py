"""ProcessRunner's worker loop run in a thread of this process (the runner starts it in a child,
where a test cannot watch it): jobs in, results and signs of life out, a stop message ends it.

The loop also starts its parent watch (a daemon thread polling this process, which stays alive
for the session and only acts if this process's parent goes) and freezes the garbage collector's
survivors after each job (unfrozen here after each test)."""

from __future__ import annotations

import gc
import multiprocessing as mp
import os
import threading
import time

from pyco import RunSettings
from pyco.dfjm import FBLController
from pyco.runners import RunSpec
from pyco.runners.base import PlantCache, execute_many
from pyco.runners.processes import _worker


class Beats:
    """Stands for the shared ``Value``: keeps every value the worker writes."""

    def __init__(self):
        self.values: list[float] = []

    @property
    def value(self) -> float:
        return self.values[-1] if self.values else 0.0

    @value.setter
    def value(self, v: float) -> None:
        self.values.append(float(v))


def test_the_worker_loop_answers_jobs_reports_progress_and_stops(dfjm_fmu):
    specs = [RunSpec(str(dfjm_fmu), [FBLController(30.0 + i, 20.0, 5.0, 1.0)], RunSettings(stop_time=0.3), tag=i)
             for i in range(3)]
    ours, theirs = mp.Pipe()
    beats = Beats()
    loop = threading.Thread(target=_worker, args=(theirs, os.getpid(), beats), daemon=True)
    loop.start()
    before = time.monotonic()
    ours.send(((0, 1, 2), specs))
    index, ok, results = ours.recv()
    after = time.monotonic()
    ours.send(None)
    loop.join(timeout=30)
    gc.unfreeze()  # the loop froze what survived its job, as a worker process does
    assert not loop.is_alive()  # the stop message ended it
    assert index == (0, 1, 2) and ok
    expected = execute_many(specs, PlantCache())
    assert [r.tag for r in results] == [0, 1, 2]
    for got, want in zip(results, expected):
        assert got.status is want.status
        assert got.data.equals(want.data)
    # a sign of life when the loop started (before any job: the runner tells a worker that died
    # starting from one that died running), when the job arrived and during the batch (its steps),
    # on the monotonic clock; only the compile ahead may be announced as a time in the future
    assert len(beats.values) > 3
    assert 0.0 < beats.values[0] <= before
    assert before <= beats.values[1] <= after and before <= beats.values[-1] <= after


def test_a_failing_job_travels_back_as_an_exception(dfjm_fmu):
    ours, theirs = mp.Pipe()
    loop = threading.Thread(target=_worker, args=(theirs, os.getpid(), Beats()), daemon=True)
    loop.start()
    ours.send(((0,), [RunSpec(str(dfjm_fmu) + ".missing", [], RunSettings(stop_time=0.1))]))
    index, ok, (exc, text) = ours.recv()
    ours.send(None)
    loop.join(timeout=30)
    gc.unfreeze()
    assert index == (0,) and not ok
    assert isinstance(exc, Exception) and "Traceback" in text
