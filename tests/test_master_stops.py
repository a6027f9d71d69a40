"""How runs stop and what they say, word for word, in the scalar and the batched master; derived
parameters re-read after a block writes a primary one."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from pyco import Block, Master, Plant, RunSettings, SettingsError, StateFeedback, Status, Step
from pyco.batch import BatchMaster
from pyco.fmi import UnknownVariableError
from pyco.master import WiringError

STATES = ["theta", "alpha", "theta_dot", "alpha_dot"]
INIT_LOG = "[Error] logStatusError: fmi2ExitInitializationMode: initial state is not finite"


@pytest.fixture(scope="module")
def plant(dfjm_fmu):
    p = Plant(dfjm_fmu)
    yield p
    p.close()


def _both(plant, blocks, settings, other=None):
    """The scalar run and the same run as instance 0 of a batch of two."""
    other = other or settings
    scalar = Master(plant, blocks).run(settings, tag="s")
    batched = BatchMaster(plant, [blocks, blocks]).run([settings, other], tags=["b0", "b1"])
    return scalar, batched


class Runaway(Block):
    """A state that doubles every step: from 1e308 it overflows to inf at the first step."""

    outputs = ("u",)
    states = ("z",)

    def initial_state(self):
        return [1e308]

    def _outputs(self, t, x, u):
        return (0.0 * x[0],)

    def _derivatives(self, t, x, u):
        return (x[0] / 1e-3,)


class NaNAfter(StateFeedback):
    """u = NaN from t = offset on (stackable: the offset becomes an array in a batch)."""

    def _outputs(self, t, x, u):
        v = np.where(t >= self.offset, math.nan, 0.0)
        return (float(v) if np.ndim(v) == 0 else v,)


def test_failing_initialization_is_an_fmu_error_with_the_fmus_log(plant):
    # an infinite initial state: the FMU refuses it in fmi2ExitInitializationMode (pyco passes inf
    # on, as it may be a parameter's legitimate value; NaN it refuses itself, below)
    scalar, (b0, b1) = _both(plant, [StateFeedback(STATES, [1, 2, 0.1, 0.05])],
                             RunSettings(stop_time=0.1, initial_state={"theta": math.inf}))
    for res in (scalar, b0, b1):
        assert res.status is Status.FMU_ERROR and res.stop_time == 0.0 and len(res.data) == 0
        assert res.message == f"initialization failed: fmi2ExitInitializationMode returned Error; FMU log: {INIT_LOG}"
    assert (scalar.tag, b0.tag, b1.tag) == ("s", "b0", "b1")
    assert list(scalar.data.columns) == list(b0.data.columns) == ["time", *STATES, "tip", "u"]


@pytest.mark.parametrize("settings, words", [
    (RunSettings(stop_time=0.1, initial_state={"theta": math.nan}), "theta = nan: a start value must be a number"),
    (RunSettings(stop_time=0.1, parameters={"m": math.nan}), "m = nan: a start value must be a number"),
])
def test_a_nan_start_value_is_refused_before_any_run(plant, settings, words):
    """NaN passes every min/max check and reached the FMU: the DFJM's refuses it as a state, but a
    parameter went in (and another exporter's FMU might start from either)."""
    from pyco.variables import VariableValueError

    for run in (lambda s: Master(plant, []).run(s), lambda s: BatchMaster(plant, [[], []]).run([s, s])):
        with pytest.raises(VariableValueError, match=re.escape(words)):
            run(settings)


def test_a_tolerance_the_fmu_would_refuse_is_refused_before_any_run(plant):
    for run in (lambda s: Master(plant, []).run(s), lambda s: BatchMaster(plant, [[], []]).run([s, s])):
        with pytest.raises(SettingsError, match="the tolerance must be positive and finite, got -1.0"):
            run(RunSettings(stop_time=0.1, tolerance=-1.0))


def test_a_non_finite_input_stops_the_run_and_names_the_block(plant):
    scalar, (b0, _) = _both(plant, [NaNAfter(STATES, [0, 0, 0, 0], offset=0.05)], RunSettings(stop_time=0.1))
    assert scalar.status is Status.DIVERGED and scalar.stop_time == pytest.approx(0.05)
    assert scalar.message == "non-finite plant input at t = 0.05: NaNAfter gave u = nan"
    assert b0.status is Status.DIVERGED and b0.message == "non-finite plant input at t = 0.05"
    assert len(scalar.data) == len(b0.data) == 51 and math.isnan(scalar.data["u"].iloc[-1])


def test_a_non_finite_block_state_stops_the_run(plant):
    scalar, (b0, _) = _both(plant, [Runaway()], RunSettings(stop_time=0.1))
    assert scalar.status is Status.DIVERGED and b0.status is Status.DIVERGED
    assert scalar.message == "block Runaway: a state became non-finite at t = 0: [inf]"
    assert b0.message == "a block state became non-finite at t = 0"
    assert scalar.stop_time == b0.stop_time == 0.0 and len(scalar.data) == len(b0.data) == 0
    assert scalar.block_states == {0: [math.inf]} and b0.block_states == {0: [math.inf]}


def test_timeout_reports_the_time_reached(plant):
    res = Master(plant, []).run(RunSettings(stop_time=1000.0, step=1e-3, wall_clock_limit=0.0))
    assert res.status is Status.TIMEOUT
    # checked every 1024 steps, the first check right after step 0
    assert res.stop_time == pytest.approx(1e-3) and res.message == "wall-clock limit of 0.0 s reached at t = 0.001"
    b = BatchMaster(plant, [[], []]).run([RunSettings(stop_time=1000.0, step=1e-3, wall_clock_limit=0.0)] * 2)
    assert [r.status for r in b] == [Status.TIMEOUT] * 2
    assert b[0].message == "wall-clock limit of 0.0 s reached at t = 0.001" and b[0].stop_time == pytest.approx(1e-3)


def test_results_carry_step_tag_states_and_times(plant):
    class Count(Block):
        outputs, states = ("u",), ("n",)

        def _outputs(self, t, x, u):
            return (0.0,)

        def _derivatives(self, t, x, u):
            return (1.0,)

    res = Master(plant, [Count()]).run(RunSettings(stop_time=0.05, step=1e-3), tag=("x", 1))
    assert res.ok and res.tag == ("x", 1) and res.step == 1e-3 and res.stop_time == pytest.approx(0.05)
    assert res.block_states == {0: [pytest.approx(0.051)]}  # advanced after every one of the 51 points
    assert res.wall_time > 0 and res.message == ""
    assert repr(res) == "Result(status=ok, stop_time=0.05, rows=51)"


@pytest.mark.parametrize("settings, message", [
    (RunSettings(stop_time=1.0, decimation=0), "decimation must be >= 1, got 0"),
    (RunSettings(stop_time=1.0, step=math.inf), "the communication step must be positive and finite, got inf"),
    (RunSettings(stop_time=0.5, start_time=0.5), "stop time 0.5 must be after start time 0.5"),
    (RunSettings(stop_time=1.0015, start_time=0.001, step=1e-3), "stop time 1.0015 is not a whole number of steps of 0.001 after 0.001 (1000.5 steps)"),
])
def test_bad_settings_say_what_is_wrong(plant, settings, message):
    with pytest.raises(SettingsError) as info:
        Master(plant, []).run(settings)
    assert str(info.value) == message


def test_grid_with_a_start_time(plant):
    assert RunSettings(stop_time=1.5, start_time=0.5, step=1e-3).n_steps() == 1000
    assert RunSettings(stop_time=3.0, start_time=1.0, step=0.1).n_steps() == 20


def test_wiring_refusals_say_what_is_wrong(plant):
    class Twice(Block):
        outputs = ("u", "u")

    with pytest.raises(WiringError) as info:
        Master(plant, [Twice()])
    assert str(info.value) == "block 0 (Twice) declares an output twice: ['u', 'u']"

    class WrongStart(Block):
        outputs, states = ("u",), ("a", "b")

        def initial_state(self):
            return [0.0]

        def _outputs(self, t, x, u):
            return (0.0,)

    with pytest.raises(WiringError) as info:
        Master(plant, [WrongStart()]).run(RunSettings(stop_time=0.01))
    assert str(info.value) == "WrongStart: initial_state() gives 1 values for states ['a', 'b']"
    with pytest.raises(UnknownVariableError) as info:
        Master(plant, []).run(RunSettings(stop_time=0.01, record=["theta", "nope"]))
    assert str(info.value).startswith("cannot record ['nope']: signals are theta, alpha, theta_dot, alpha_dot, tip, m, ")


def test_derived_parameters_are_reread_after_a_block_writes_a_primary_one(plant):
    # K_s is a tunable primary parameter; N1 = -K_s (J_eq + J_l) / (J_eq J_l) is derived from it
    blocks = [Step("K_s", time=0.02, after=1.5, before=1.2485)]
    settings = RunSettings(stop_time=0.04, step=1e-3, record=["K_s", "N1"])
    scalar, (b0, b1) = _both(plant, blocks, settings, RunSettings(stop_time=0.04, step=1e-3, record=["K_s", "N1"]))
    for res in (scalar, b0, b1):
        assert res.ok
        ks = np.where(np.arange(41) >= 20, 1.5, 1.2485)
        np.testing.assert_array_equal(res.data["K_s"], ks)
        # N1 as the block saw it: the row after each write, the FMU's recomputed value
        np.testing.assert_allclose(res.data["N1"].to_numpy()[1:], -ks[:-1] * (0.0026 + 0.0035) / (0.0026 * 0.0035),
                                   rtol=1e-14)


def test_non_finite_inputs_from_two_blocks_are_all_named(plant):
    class Both(Block):
        outputs = ("u", "d")

        def _outputs(self, t, x, u):
            return (math.nan, math.inf)

    res = Master(plant, [Both()]).run(RunSettings(stop_time=0.01))
    assert res.message == "non-finite plant input at t = 0: Both gave u = nan; Both gave d = inf"


def test_batch_refusals_say_what_is_wrong(plant):
    fb = [StateFeedback(STATES, [1, 2, 0.1, 0.05])]
    with pytest.raises(ValueError, match=r"^a batch needs at least one run$"):
        BatchMaster(plant, [])
    with pytest.raises(ValueError, match=r"^every run of a batch needs the same blocks$"):
        BatchMaster(plant, [fb, fb + [Step("d", 0.1, 1.0)]])
    batch = BatchMaster(plant, [fb, fb])
    with pytest.raises(ValueError, match=r"^1 settings for a batch of 2$"):
        batch.run([RunSettings(stop_time=0.01)])
    for other in (dict(stop_time=0.02), dict(step=2e-3), dict(start_time=0.005), dict(record=["u"]), dict(decimation=2),
                  dict(bound=5.0), dict(wall_clock_limit=9.0), dict(tolerance=1e-6)):
        with pytest.raises(ValueError, match=r"^runs of a batch must share horizon, step, recording, bound and limits$"):
            batch.run([RunSettings(stop_time=0.01), RunSettings(**{"stop_time": 0.01, **other})])
    # what may differ: parameters and initial states
    ok = batch.run([RunSettings(stop_time=0.01, parameters={"m": 0.41}), RunSettings(stop_time=0.01, initial_state={"theta": 0.1})])
    assert [r.ok for r in ok] == [True, True] and [r.tag for r in ok] == [None, None]


def test_a_master_closes_only_the_plant_it_opened(dfjm_fmu, plant):
    m = Master(plant, [])
    m.run(RunSettings(stop_time=0.01))
    m.close()
    assert plant._instance is not None and Master(plant, []).run(RunSettings(stop_time=0.01)).ok  # still open
    with Master(str(dfjm_fmu), []) as own:
        assert own.run(RunSettings(stop_time=0.01)).ok
        opened = own.plant
    assert opened._instance is None  # closed with its master


def test_default_settings_are_fifteen_seconds_at_one_millisecond(plant):
    res = Master(plant, []).run()
    assert res.ok and res.stop_time == 15.0 and res.step == 1e-3 and len(res.data) == 15001
    assert RunSettings() == RunSettings(stop_time=15.0, step=1e-3, start_time=0.0, decimation=1, bound=1e6)
