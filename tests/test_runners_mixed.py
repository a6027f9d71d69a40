"""``run_many`` on specifications with mixed settings equals running each one alone on a Master.

The runners group specifications into lockstep batches by what must be shared (horizon, step,
recording, bound, limits, tolerance, block kinds); a grouping that ignores one of these either
raises (``BatchMaster`` refuses mixed settings) or runs a spec with another's settings. The
reference is a plain :class:`~pyco.master.Master` per spec, which the scalar tests hold to scipy.
"""

from __future__ import annotations

import numpy as np
import pytest

from pyco import Master, Plant, RunSettings, StateFeedback, Status
from pyco.runners import RunSpec, SerialRunner, run_many
from pyco.runners.base import chunks

STATES = ["theta", "alpha", "theta_dot", "alpha_dot"]


def _fb(k1: float, offset: float = 0.0) -> StateFeedback:
    return StateFeedback(STATES, [k1, 2.0, 0.1, 0.05], offset=offset)


def peak_theta(result):
    return float(np.abs(result.data["theta"]).max()) if len(result.data) else float("nan")


def _specs(fmu):
    base = dict(stop_time=0.2, step=1e-3)
    variants = [
        dict(),
        dict(bound=0.5),  # a different bound: with the offset below, this one diverges
        dict(stop_time=0.3),
        dict(step=2e-3),
        dict(decimation=7),
        dict(record=["theta", "u"]),
        dict(tolerance=1e-4),
        dict(parameters={"m": 0.42}),
        dict(initial_state={"theta": 0.05}),
        dict(start_time=0.1, stop_time=0.3),
    ]
    specs = []
    for i, v in enumerate(variants):
        for j in range(2):  # two of each, so every group of equal settings is a real batch
            offset = 3.0 if "bound" in v else 0.0
            specs.append(RunSpec(str(fmu), [_fb(1.0 + i + 0.5 * j, offset)], RunSettings(**{**base, **v}), tag=(i, j)))
    specs.append(RunSpec(str(fmu), [_fb(2.0)], RunSettings(**base), tag="reduced", reduce=peak_theta))
    return specs


@pytest.mark.parametrize("batch_size", [100, 3])
def test_mixed_settings_equal_one_by_one_runs(dfjm_fmu, batch_size):
    specs = _specs(dfjm_fmu)
    with SerialRunner(batch_size=batch_size) as runner:
        got = runner.run(specs, progress=False)
    with Plant(dfjm_fmu) as plant:
        want = [Master(plant, s.blocks).run(s.settings, tag=s.tag) for s in specs]
    assert [r.tag for r in got] == [s.tag for s in specs]
    for s, a, b in zip(specs, want, got):
        assert a.status == b.status and a.stop_time == b.stop_time, s.tag
        if s.reduce is not None:
            assert b.summary == peak_theta(a) and len(b.data) == 0
            continue
        assert list(a.data.columns) == list(b.data.columns), s.tag
        np.testing.assert_allclose(b.data.to_numpy(), a.data.to_numpy(), rtol=1e-12, atol=1e-14, err_msg=str(s.tag))
    # the settings did reach the runs
    by_tag = {r.tag: r for r in got}
    assert by_tag[(1, 0)].status is Status.DIVERGED and by_tag[(0, 0)].ok
    assert by_tag[(2, 0)].stop_time == pytest.approx(0.3) and len(by_tag[(3, 0)].data) == 101
    assert len(by_tag[(4, 0)].data) == 200 // 7 + 2 and list(by_tag[(5, 0)].data.columns) == ["time", "theta", "u"]
    assert by_tag[(9, 0)].data["time"].iloc[0] == pytest.approx(0.1)


def test_specs_are_grouped_by_every_shared_setting(dfjm_fmu):
    specs = _specs(dfjm_fmu)
    groups = chunks(specs, 100)
    assert sorted(i for g in groups for i in g) == list(range(len(specs)))
    # each pair of equal settings shares a group; parameters and initial states may differ within a
    # batch, so those pairs join the base pair and the reduced spec; no group mixes other settings
    for g in groups:
        assert len({(specs[i].settings.stop_time, specs[i].settings.step, specs[i].settings.start_time,
                     specs[i].settings.bound, specs[i].settings.decimation, specs[i].settings.tolerance,
                     tuple(specs[i].settings.record or ())) for i in g}) == 1
    assert sorted(len(g) for g in groups) == [2] * 7 + [7]
    assert sorted(len(g) for g in chunks(specs, 2)) == [1] + [2] * 10  # batch_size caps a group


def test_run_many_default_runner_is_serial_and_closed(dfjm_fmu):
    specs = _specs(dfjm_fmu)[:4]
    got = run_many(specs, progress=False)
    with SerialRunner(batch_size=1) as single:
        want = single.run(specs, progress=False)
    for a, b in zip(want, got):
        assert a.status == b.status and np.array_equal(a.data.to_numpy(), b.data.to_numpy())


def test_execute_many_runs_every_chunk(dfjm_fmu):
    from pyco.runners.base import PlantCache, execute, execute_many

    specs = _specs(dfjm_fmu)
    order = [2, 0, 1, 4, 14, 15]  # a lone spec first, then a batch of two, a lone one, a pair
    chosen = [specs[i] for i in order]
    cache = PlantCache()
    try:
        got = execute_many(chosen, cache, batch_size=2)
        want = [execute(s, cache) for s in chosen]
        assert cache.get(dfjm_fmu) is cache.get(str(dfjm_fmu)) is cache.get(f"{dfjm_fmu.parent}/../fmus/DFJM.fmu")
    finally:
        cache.close()
    assert all(r is not None for r in got) and [r.tag for r in got] == [s.tag for s in chosen]
    for a, b in zip(want, got):
        assert a.status == b.status and np.array_equal(a.data.to_numpy(), b.data.to_numpy())


def test_progress_bar_only_when_asked(dfjm_fmu, capsys):
    specs = _specs(dfjm_fmu)[:3]
    run_many(specs, progress=False)
    assert capsys.readouterr().err == ""
    run_many(specs, progress=True)
    assert "runs:   0%|          | 0/3" in capsys.readouterr().err
    with SerialRunner() as runner:
        given = run_many(specs, runner, progress=False)  # a runner of the caller's
        assert capsys.readouterr().err == "" and [r.tag for r in given] == [s.tag for s in specs]
        run_many(specs, runner, progress=True)
        assert "runs:   0%|          | 0/3" in capsys.readouterr().err
        runner.run(specs[:1])  # one run: no bar by default
        assert capsys.readouterr().err == ""
        runner.run(specs)  # more than one: a bar by default
        assert "runs:   0%|          | 0/3" in capsys.readouterr().err
