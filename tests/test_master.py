"""The co-simulation master against independent references, and its refusals and stops."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from pyco import (AlgebraicLoopError, Block, Constant, Master, Plant, RunSettings, Schedule, SettingsError,
                  StateFeedback, Status, WiringError)
from pyco.fmi import UnknownVariableError
from reference import DFJM_PARAMS, DFJM_X0, PENDULUM_PARAMS, dfjm_rhs, pendulum_rhs, zoh_closed_loop

STATES = ["theta", "alpha", "theta_dot", "alpha_dot"]
GAINS = [1.0, 2.0, 0.1, 0.05]


@pytest.fixture(scope="module")
def plant(dfjm_fmu):
    p = Plant(dfjm_fmu)
    yield p
    p.close()


def test_state_feedback_matches_scipy_zoh_reference(plant):
    step, n = 2e-3, 1000
    res = Master(plant, [StateFeedback(STATES, GAINS)]).run(RunSettings(stop_time=n * step, step=step))
    assert res.ok, res.message
    xs, us = zoh_closed_loop(lambda x, u, p: dfjm_rhs(x, u, 0.0, DFJM_PARAMS),
                             lambda t, x, z, p: (-float(np.dot(GAINS, x)), ()), DFJM_X0, step, n)
    assert np.abs(res.data[STATES].to_numpy() - xs).max() < 1e-6
    assert np.abs(res.data["u"].to_numpy() - us).max() < 1e-6
    assert res.data["time"].iloc[-1] == pytest.approx(2.0)
    # the feedback changed the response compared to u = 0 (so the comparison means something)
    open_loop = Master(plant, []).run(RunSettings(stop_time=n * step, step=step))
    assert np.abs(open_loop.data["theta"].to_numpy() - xs[:, 0]).max() > 1e-3


class IntegralAction(Block):
    """u = -K x - ki z with z' = theta: a block with a state the master integrates."""

    inputs = tuple(STATES)
    outputs = ("u",)
    states = ("z",)

    def __init__(self, ki: float):
        self.ki = ki

    def initial_state(self):
        return [0.01]

    def _outputs(self, t, x, u):
        return (-sum(k * v for k, v in zip(GAINS, u)) - self.ki * x[0],)

    def _derivatives(self, t, x, u):
        return (u[0],)


def test_block_states_are_integrated_by_euler_at_the_step(plant):
    step, n = 1e-3, 1500
    res = Master(plant, [IntegralAction(5.0)]).run(RunSettings(stop_time=n * step, step=step))
    assert res.ok, res.message

    def control(t, x, z, p):
        return -float(np.dot(GAINS, x)) - 5.0 * z[0], [x[0]]

    xs, us = zoh_closed_loop(lambda x, u, p: dfjm_rhs(x, u, 0.0, DFJM_PARAMS), control, DFJM_X0, step, n, z0=[0.01])
    assert np.abs(res.data[STATES].to_numpy() - xs).max() < 1e-6
    assert np.abs(res.data["u"].to_numpy() - us).max() < 1e-6


def test_parameter_schedule_changes_m_and_h_at_the_right_step(plant):
    step, n = 1e-3, 1200
    sched = Schedule({"m": [(0.0, 0.403), (0.5, 0.42315)], "h": [(0.0, 0.06), (0.5, 0.057)]})
    res = Master(plant, [StateFeedback(STATES, GAINS), sched]).run(
        RunSettings(stop_time=n * step, step=step, record=STATES + ["u", "m", "h", "N1"]))
    assert res.ok, res.message

    def params(t):
        return dict(DFJM_PARAMS, m=0.42315, h=0.057) if t >= 0.5 - 1e-12 else DFJM_PARAMS

    xs, _ = zoh_closed_loop(lambda x, u, p: dfjm_rhs(x, u, 0.0, p), lambda t, x, z, p: (-float(np.dot(GAINS, x)), ()),
                            DFJM_X0, step, n, params=params)
    assert np.abs(res.data[STATES].to_numpy() - xs).max() < 1e-8
    m = res.data["m"].to_numpy()
    assert m[499] == 0.403 and m[500] == 0.42315  # the change happens for the step starting at t = 0.5
    # the run is measurably different from a change one step late, by more than the tolerance above
    late = zoh_closed_loop(lambda x, u, p: dfjm_rhs(x, u, 0.0, p), lambda t, x, z, p: (-float(np.dot(GAINS, x)), ()),
                           DFJM_X0, step, n, params=lambda t: params(t - step))[0]
    assert np.abs(res.data[STATES].to_numpy() - late).max() > 1e-8


def test_plant_parameters_reach_blocks_and_follow_the_schedule(plant):
    class Reader(Block):
        inputs = ("m", "N3")
        outputs = ("seen_m",)
        recorded = ("seen_m",)  # a signal for recording only, declared so

        def _outputs(self, t, x, u):
            return (u[0],)

    sched = Schedule({"m": [(0.0, 0.403), (0.2, 0.41)]})
    res = Master(plant, [Reader(), sched]).run(RunSettings(stop_time=0.4, step=0.01, record=["seen_m", "N3"]))
    assert res.data["seen_m"].iloc[0] == 0.403 and res.data["seen_m"].iloc[-1] == 0.41
    assert res.data["N3"].iloc[0] == pytest.approx(49.3217, abs=1e-4)


def test_second_plant_runs_through_the_same_api(pendulum_fmu):
    step, n = 1e-3, 2000
    with Master(pendulum_fmu, [StateFeedback(["phi", "omega"], [0.5, 0.05], output="tau")]) as master:
        res = master.run(RunSettings(stop_time=n * step, step=step))
    assert res.ok
    xs, _ = zoh_closed_loop(lambda x, u, p: pendulum_rhs(x, u, PENDULUM_PARAMS),
                            lambda t, x, z, p: (-0.5 * x[0] - 0.05 * x[1], ()), np.array([0.5, 0.0]), step, n)
    assert np.abs(res.data[["phi", "omega"]].to_numpy() - xs).max() < 1e-6


def test_runs_are_repeatable_after_reset(plant):
    master = Master(plant, [StateFeedback(STATES, GAINS)])
    a = master.run(RunSettings(stop_time=1.0))
    b = master.run(RunSettings(stop_time=1.0, parameters={"m": 0.5}))
    c = master.run(RunSettings(stop_time=1.0))
    assert np.array_equal(a.data.to_numpy(), c.data.to_numpy())
    assert not np.array_equal(a.data.to_numpy(), b.data.to_numpy())


def test_initial_state_by_role(plant):
    res = Master(plant, []).run(RunSettings(stop_time=0.01, initial_state={"theta": 0.2, "alpha": -0.1}))
    assert res.data[["theta", "alpha"]].iloc[0].tolist() == [0.2, -0.1]
    with pytest.raises(UnknownVariableError, match="initial-state role"):
        Master(plant, []).run(RunSettings(stop_time=0.01, initial_state={"x": 1.0}))


def test_decimation_and_record_selection(plant):
    res = Master(plant, [StateFeedback(STATES, GAINS)]).run(
        RunSettings(stop_time=1.0, step=1e-3, decimation=10, record=["theta", "u"]))
    assert list(res.data.columns) == ["time", "theta", "u"]
    assert len(res.data) == 101 and res.data["time"].iloc[-1] == pytest.approx(1.0)


# -- stops -------------------------------------------------------------------------------------


class NaNAt(Block):
    outputs = ("u",)

    def __init__(self, t_nan):
        self.t_nan = t_nan

    def _outputs(self, t, x, u):
        return (math.nan if t >= self.t_nan else 0.0,)


def test_nan_from_a_block_stops_the_run_and_names_it(plant):
    res = Master(plant, [NaNAt(0.5)]).run(RunSettings(stop_time=1.0))
    assert res.status is Status.DIVERGED
    assert "NaNAt gave u = nan" in res.message and res.stop_time == pytest.approx(0.5)
    assert len(res.data) == 501  # everything up to the stop is kept


def test_output_bound_stops_a_diverging_run(plant):
    # g = +9.81 with positive feedback: the link falls over
    res = Master(plant, [StateFeedback(STATES, [-5, -5, 0, 0])]).run(
        RunSettings(stop_time=15.0, parameters={"g": 9.81}, bound=10.0))
    assert res.status is Status.DIVERGED and "left the bound" in res.message
    assert 0 < res.stop_time < 15.0


def test_fmu_error_carries_the_fmu_log(plant):
    res = Master(plant, [Constant("u", 1.0)]).run(RunSettings(stop_time=1.0, parameters={"J_eq": 1e-300}))
    assert res.status is Status.FMU_ERROR
    assert "fmi2DoStep" in res.message and "non-finite" in res.message
    # the plant recovers for the next run
    assert Master(plant, []).run(RunSettings(stop_time=0.1)).ok


def test_wall_clock_limit(plant):
    res = Master(plant, []).run(RunSettings(stop_time=1000.0, wall_clock_limit=0.2))
    assert res.status is Status.TIMEOUT and res.stop_time < 1000.0


# -- refusals ----------------------------------------------------------------------------------


@pytest.mark.parametrize("settings, words", [
    (RunSettings(step=0.0), "must be positive"),
    (RunSettings(step=-1e-3), "must be positive"),
    (RunSettings(stop_time=1.0005, step=1e-3), "not a whole number of steps"),
    (RunSettings(stop_time=0.0), "must be after start"),
])
def test_bad_settings(plant, settings, words):
    with pytest.raises(SettingsError, match=words):
        Master(plant, []).run(settings)


class Echo(Block):
    def __init__(self, src, dst):
        self.inputs, self.outputs = (src,), (dst,)

    def _outputs(self, t, x, u):
        return (u[0],)


def test_algebraic_loop_names_the_blocks(plant):
    with pytest.raises(AlgebraicLoopError, match=r"Echo\[0\] -> Echo\[1\] -> Echo\[0\]|Echo\[1\] -> Echo\[0\] -> Echo\[1\]"):
        Master(plant, [Echo("a", "b"), Echo("b", "a")])


def test_blocks_are_sorted_by_their_signals(plant):
    # given in the wrong order, the gain block must still see this step's value of "v"
    res = Master(plant, [Echo("v", "u"), Constant("v", 0.25)]).run(RunSettings(stop_time=0.01, record=["u"]))
    assert (res.data["u"] == 0.25).all()


def test_unknown_input_lists_signals(plant):
    with pytest.raises(WiringError, match="'omega', which nothing provides.*theta_dot"):
        Master(plant, [Echo("omega", "u")])


def test_writing_a_plant_output_or_a_fixed_parameter_is_refused(plant):
    with pytest.raises(WiringError, match="plant output"):
        Master(plant, [Constant("theta", 1.0)])
    with pytest.raises(WiringError, match="not tunable"):
        Master(plant, [Constant("N1", 1.0)])
    with pytest.raises(WiringError, match="two blocks"):
        Master(plant, [Constant("u", 1.0), Constant("u", 2.0)])


def test_unknown_role_in_toml_lists_the_fmu_names(dfjm_fmu, tmp_path):
    import shutil

    shutil.copy(dfjm_fmu, tmp_path / "DFJM.fmu")
    (tmp_path / "DFJM.toml").write_text('[inputs]\nu = "voltage"\n[outputs]\ntheta = "theta"\n')
    with pytest.raises(UnknownVariableError, match=r"\[inputs\].*no input variable named 'voltage'.*It has: u, d"):
        Plant(tmp_path / "DFJM.fmu")


def test_block_contract_is_checked(plant):
    class Wrong(Block):
        outputs = ("u", "v")
        recorded = ("v",)

        def _outputs(self, t, x, u):
            return (1.0,)

    from pyco import BlockContractError

    with pytest.raises(BlockContractError, match="1 outputs where it declares 2"):
        Master(plant, [Wrong()]).run(RunSettings(stop_time=0.01))


@pytest.mark.parametrize("interface", ["cs", "me"])
def test_a_parameter_that_depends_on_a_scheduled_one_follows_it_on_both_interfaces(pendulum_fmu, interface):
    """J = m l^2 (a calculated parameter) read as a signal while a Schedule changes m: from the row
    after the change on, J is the new m's, in the scalar and the batched master. Model Exchange
    applies the write in event mode at the step's start, so a read right after the write saw the
    old J, and it stayed so for the rest of the run."""
    from pyco.batch import BatchMaster

    l = PENDULUM_PARAMS["l"]  # modelica/Pendulum.mo: J = m*l^2
    sched = [(0.0, 0.5), (0.5, 5.0)]
    settings = RunSettings(stop_time=1.0, step=0.01, record=["m", "J"])
    with Plant(pendulum_fmu.with_suffix(".toml"), interface=interface) as p:
        scalar = Master(p, [Schedule({"m": sched})]).run(settings)
        batch = BatchMaster(p, [[Schedule({"m": sched})]] * 2).run([settings] * 2)
    for res in (scalar, *batch):
        assert res.ok, res.message
        t, J = res.data["time"].to_numpy(), res.data["J"].to_numpy()
        np.testing.assert_allclose(J[t > 0.5 + 1e-9], 5.0 * l ** 2, rtol=1e-14)
        np.testing.assert_allclose(J[t <= 0.5 + 1e-9], 0.5 * l ** 2, rtol=1e-14)  # the row of the change: before it


@pytest.mark.parametrize("interface", ["cs", "me"])
def test_a_tunable_parameter_a_block_sets_from_t0_holds_in_the_first_row(pendulum_fmu, interface):
    """A Schedule setting l = 0.6 from t = 0: the first row is the plant with l = 0.6 (x_tip = l sin
    phi0, modelica/Pendulum.mo), as when l is a start value. The block's write went in only after
    the first row, so that row showed the signal l = 0.6 beside the old l's x_tip (0.3 sin phi0)."""
    from pyco.batch import BatchMaster

    settings = RunSettings(stop_time=0.2, step=0.01, record=["x_tip", "l", "J"])
    with Plant(pendulum_fmu.with_suffix(".toml"), interface=interface) as p:
        scalar = Master(p, [Schedule({"l": [(0.0, 0.6)]})]).run(settings)
        batch = BatchMaster(p, [[Schedule({"l": [(0.0, 0.6)]})]] * 2).run([settings] * 2)
        started = Master(p, []).run(RunSettings(stop_time=0.2, step=0.01, record=["x_tip", "J"], parameters={"l": 0.6}))
    for res in (scalar, *batch):
        assert res.ok, res.message
        first = res.data.iloc[0]
        assert first["x_tip"] == pytest.approx(0.6 * math.sin(0.5), rel=1e-12)
        assert first["J"] == pytest.approx(0.5 * 0.6 ** 2, rel=1e-12)
        np.testing.assert_allclose(res.data["x_tip"].to_numpy(), started.data["x_tip"].to_numpy(), rtol=0, atol=1e-12)


def test_a_variable_set_both_as_parameter_and_as_initial_state_is_refused(pendulum_fmu):
    """phi0 as a parameter and the initial-state role phi (which the roles map to phi0): the run
    took the initial state, pyco's LQR linearised at the parameter; now neither guesses."""
    with Plant(pendulum_fmu) as p:
        with pytest.raises(SettingsError, match="phi0 is set twice, as parameter 'phi0' and as initial state 'phi'"):
            Master(p, []).run(RunSettings(stop_time=0.1, step=0.01, parameters={"phi0": 0.0}, initial_state={"phi": 0.3}))


class _Diagnostic(Block):
    """tau = 0 and a diagnostic output that turns NaN at t = 0.05; or, with ``length``, a value for
    the Pendulum's tunable l (True: a bool where a Real goes)."""

    inputs = ("phi",)

    def __init__(self, length=None):
        self.length = length
        self.outputs = ("tau", "diag") if length is None else ("tau", "l")
        self.recorded = ("diag",) if length is None else ()

    def _outputs(self, t, x, u):
        if self.length is not None:
            return (u[0] * 0.0, self.length)
        v = np.where(t >= 0.05, math.nan, 0.0)
        return (u[0] * 0.0, float(v) if np.ndim(v) == 0 else v)


def test_a_non_finite_diagnostic_output_stops_the_run_in_both_masters(pendulum_fmu):
    """The batch stopped it as diverged, the scalar master ran on to 'ok' (found by review)."""
    from pyco.batch import BatchMaster

    s = RunSettings(stop_time=0.1, step=0.01, record=["phi", "diag"])
    with Plant(pendulum_fmu) as p:
        scalar = Master(p, [_Diagnostic()]).run(s)
        batch = BatchMaster(p, [[_Diagnostic()], [_Diagnostic()]]).run([s, s], kernels=False)
    for res in (scalar, *batch):
        assert (res.status, res.stop_time, len(res.data)) == (Status.DIVERGED, pytest.approx(0.05), 5), res.message
    assert scalar.message == "a block output became non-finite at t = 0.05: _Diagnostic gave diag = nan"


class _Huge(Block):
    """Two finite diagnostics whose sum overflows."""

    inputs = ("phi",)
    outputs = ("tau", "d1", "d2")
    recorded = ("d1", "d2")

    def _outputs(self, t, x, u):
        return (u[0] * 0.0, 1e308 + 0.0 * u[0], 1e308 + 0.0 * u[0])


def test_finite_diagnostics_whose_sum_overflows_do_not_stop_a_run(pendulum_fmu):
    """The check summed the values, so 1e308 + 1e308 = inf stopped a healthy run (review)."""
    from pyco.batch import BatchMaster

    s = RunSettings(stop_time=0.05, step=0.01, record=["phi", "d1", "d2"])
    with Plant(pendulum_fmu) as p:
        scalar = Master(p, [_Huge()]).run(s)
        batch = BatchMaster(p, [[_Huge()], [_Huge()]]).run([s, s], kernels=False)
    for res in (scalar, *batch):
        assert res.ok and len(res.data) == 6, res.message


def test_a_bool_for_a_real_parameter_is_written_alike_at_t0_and_later(pendulum_fmu):
    """True for the Real l: the loop writes it as 1.0 (fmi2SetReal); the new write at t0 coerced it
    and failed the scalar run only (found by review). Both masters: l = 1 from the first row."""
    from pyco.batch import BatchMaster

    s = RunSettings(stop_time=0.05, step=0.01, record=["x_tip", "l"])
    with Plant(pendulum_fmu) as p:
        scalar = Master(p, [_Diagnostic(length=True)]).run(s)
        batch = BatchMaster(p, [[_Diagnostic(length=True)]] * 2).run([s, s])
    for res in (scalar, *batch):
        assert res.ok, res.message
        assert res.data["x_tip"].iloc[0] == pytest.approx(1.0 * math.sin(0.5), rel=1e-12)


def test_a_parameter_write_refused_at_t0_fails_the_run_alike_in_both_masters(pendulum_fmu, monkeypatch):
    """An FMU that refuses a tunable write in initialization mode (fault injected into the real
    instance's fmi2SetReal): the scalar master failed the run, the batch went on with an instance
    that had returned an error (found by review). Both: fmu_error, initialization failed."""
    import pyco.fmi as fmi
    from pyco.batch import BatchMaster
    from pyco.fmi import FMUError

    initializing: dict[int, bool] = {}
    enter, leave, set_real = fmi.Instance.enter_initialization_mode, fmi.Instance.exit_initialization_mode, \
        fmi.Instance.set_real

    def entering(self):
        initializing[id(self)] = True
        enter(self)

    def leaving(self):
        initializing[id(self)] = False
        leave(self)

    def refusing(self, vrs, values):
        if initializing.get(id(self)) and len(vrs) == 1 and values[0] == 0.6:
            raise FMUError("fmi2SetReal", 3, ["refused in initialization mode"])
        set_real(self, vrs, values)

    monkeypatch.setattr(fmi.Instance, "enter_initialization_mode", entering)
    monkeypatch.setattr(fmi.Instance, "exit_initialization_mode", leaving)
    monkeypatch.setattr(fmi.Instance, "set_real", refusing)
    s = RunSettings(stop_time=0.05, step=0.01, record=["x_tip"])
    with Plant(pendulum_fmu) as p:
        scalar = Master(p, [Schedule({"l": [(0.0, 0.6)]})]).run(s)
        batch = BatchMaster(p, [[Schedule({"l": [(0.0, 0.6)]})]] * 2).run([s, s], kernels=False)
    for res in (scalar, *batch):
        assert res.status is Status.FMU_ERROR and len(res.data) == 0, (res.status, res.message)
        assert res.message.startswith("initialization failed: ")


def test_a_variable_named_twice_among_the_parameters_is_refused(pendulum_fmu, tmp_path):
    """A role and the FMU's own name of one variable (mass -> m): the later write won silently."""
    import shutil

    shutil.copy(pendulum_fmu, tmp_path / "Pendulum.fmu")
    (tmp_path / "Pendulum.toml").write_text('fmu = "Pendulum.fmu"\n[inputs]\ntau = "tau"\n[outputs]\nphi = "phi"\n'
                                            '[parameters]\nmass = "m"\n')
    with Plant(tmp_path / "Pendulum.toml") as p:
        with pytest.raises(SettingsError, match="m is set twice, as parameters 'mass' and 'm': set it once"):
            Master(p, []).run(RunSettings(stop_time=0.1, step=0.01, parameters={"mass": 1.0, "m": 2.0}))


@pytest.mark.parametrize("stop, step, words", [
    (3e-10, 1e-9, "stop time 3e-10 is not a whole number of steps of 1e-09"),  # ran 0 steps, exit 0
    (2.5e-10, 1e-10, "stop time 2.5e-10 is not a whole number of steps of 1e-10"),  # ended at 2e-10
])
def test_the_grid_check_is_relative_to_the_step(stop, step, words):
    """An absolute tolerance of 1e-9 s let any span pass with a tiny step (found by a probe)."""
    with pytest.raises(SettingsError, match=re.escape(words)):
        RunSettings(stop_time=stop, step=step).n_steps()
    assert RunSettings(stop_time=15.0, step=1e-3).n_steps() == 15000
    assert RunSettings(stop_time=1e4, step=1e-3).n_steps() == 10_000_000


@pytest.mark.parametrize("settings, message", [
    (dict(bound=math.nan), "bound must be positive (inf: no bound), got nan"),
    (dict(bound=0.0), "bound must be positive (inf: no bound), got 0.0"),
    (dict(bound=-1.0), "bound must be positive (inf: no bound), got -1.0"),
    (dict(bound="1e6"), "bound must be a number, got '1e6'"),
    (dict(wall_clock_limit=math.nan), "wall_clock_limit must be seconds >= 0 or None, got nan"),
    (dict(wall_clock_limit=-1), "wall_clock_limit must be seconds >= 0 or None, got -1"),
    (dict(wall_clock_limit="10"), "wall_clock_limit must be a number, got '10'"),
    (dict(decimation=2.5), "decimation must be a whole number, got 2.5"),
    (dict(start_time=True), "start_time must be a number, got True"),
    (dict(record=["phi", "omega", "phi"]), "record names 'phi' more than once"),
])
def test_settings_that_cannot_mean_anything_are_refused_before_the_run(pendulum_fmu, settings, message):
    """NaN as bound or wall-clock limit turned the check off (ok), a bound of 0 or less stopped every
    run at once (diverged), a negative limit too (timeout; 0 still means at once), text ended in a
    TypeError, a record named twice gave two columns."""
    from pyco.batch import BatchMaster

    s = RunSettings(stop_time=0.1, step=0.01, **settings)
    with Plant(pendulum_fmu) as p:
        for run in (lambda: Master(p, []).run(s), lambda: BatchMaster(p, [[], []]).run([s, s])):
            with pytest.raises(SettingsError) as info:
                run()
            assert str(info.value) == message
        assert Master(p, []).run(RunSettings(stop_time=0.1, step=0.01, bound=math.inf, wall_clock_limit=math.inf)).ok


class _Writes(Block):
    """Writes a constant to each of ``names`` (the Pendulum's tau among them, so the plant sees one)."""

    inputs = ()

    def __init__(self, *names):
        self.outputs = names

    def _outputs(self, t, x, u):
        return tuple(0.0 for _ in self.outputs)


@pytest.mark.parametrize("outputs, nearest", [(("tau", "tua"), "tau"), (("tau", "Tau"), "tau"),
                                              (("tau", "bb"), "b"), (("tau", "diag"), None)])
def test_an_output_that_reaches_nothing_is_refused_beside_one_that_does(pendulum_fmu, outputs, nearest):
    """Only a block all of whose outputs went nowhere was refused before: a typo beside a real
    output (or of a parameter by one letter, or in case) ran ok with its column recorded."""
    with Plant(pendulum_fmu) as p:
        with pytest.raises(WiringError, match=rf"block _Writes writes {outputs[1]!r}, which is no plant input.*"
                                              + (rf"Did you mean {nearest!r}\?" if nearest else r"never see it\. The plant")):
            Master(p, [_Writes(*outputs)])
        blk = _Writes(*outputs)
        blk.recorded = (outputs[1],)  # declared a recorded-only signal: accepted, and recorded
        res = Master(p, [blk]).run(RunSettings(stop_time=0.01, step=1e-3))
        assert res.ok and outputs[1] in res.data


def test_a_schedule_of_a_misspelt_parameter_beside_a_right_one_is_refused(plant):
    with pytest.raises(WiringError, match=r"writes 'hh'.*Did you mean 'h'\?"):
        Master(plant, [Schedule({"m": [(0.0, 0.403), (5.0, 0.42)], "hh": [(0.0, 0.06), (5.0, 0.063)]})])
    with pytest.raises(WiringError, match=r"writes 'K_S'.*Did you mean 'K_s'\?"):
        Master(plant, [Schedule({"m": [(0.0, 0.403)], "K_S": [(0.0, 1.2)]})])
