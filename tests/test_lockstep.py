"""The compiled lockstep loop (pyco.lockstep) gives the interpreted batch's and the scalar master's results.

Each case runs the same population three ways: the scalar :class:`pyco.Master` one run at a time
(the reference: no stacking, no compiled code), the batch interpreted (``kernels=False``) and the
batch compiled; statuses, stop times, messages, records and final block states must agree, values
to 1e-12. The populations include runs that stop (bound, non-finite block state, non-finite input,
an FMU error, the wall clock), so the hand-over between the compiled and interpreted loops is
exercised, not only the happy path.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

numba = pytest.importorskip("numba")

from pyco import Constant, Master, Plant, RunSettings, SineBurst, StateFeedback, Status, Step  # noqa: E402
from pyco.batch import BatchMaster  # noqa: E402
from pyco.blocks import PID, Block, Gain  # noqa: E402
from pyco.dfjm import ARSMCController, FBLController  # noqa: E402
from pyco.lockstep import Kernel  # noqa: E402

POINT_B = dict(k1=315.7167, k2=558.7352, k3=34.8271, k4=13.0941, lam=9.4526, K0=4678.4326, phi0=49.6325,
               gamma1=275.2667, gamma2=42.5641)


@pytest.fixture(scope="module")
def dfjm(dfjm_fmu):
    p = Plant(dfjm_fmu)
    yield p
    p.close()


@pytest.fixture(scope="module")
def pendulum(pendulum_fmu):
    p = Plant(pendulum_fmu)
    yield p
    p.close()


def _three_ways(plant, runs, settings):
    """(scalar, interpreted batch, compiled batch) results, and the compiled master (for its reason)."""
    settings = settings if isinstance(settings, list) else [settings] * len(runs)
    scalar = [Master(plant, blocks).run(s) for blocks, s in zip(runs, settings)]
    interpreted = BatchMaster(plant, runs).run(settings, kernels=False)
    master = BatchMaster(plant, runs)
    compiled = master.run(settings, kernels=True)
    assert master.lockstep_reason == ""
    return scalar, interpreted, compiled


def _same(reference, other, tol=1e-12, messages=True):
    for a, b in zip(reference, other):
        assert (a.status, a.stop_time) == (b.status, b.stop_time), (a.message, b.message)
        assert a.message == b.message or not messages
        assert list(a.data.columns) == list(b.data.columns) and a.data.shape == b.data.shape, (a.data.shape, b.data.shape)
        x, y = a.data.to_numpy(float), b.data.to_numpy(float)
        assert np.array_equal(np.isnan(x), np.isnan(y))
        np.testing.assert_allclose(y, x, rtol=tol, atol=tol, equal_nan=True)
        assert a.block_states.keys() == b.block_states.keys()
        for k in a.block_states:
            np.testing.assert_allclose(b.block_states[k], a.block_states[k], rtol=tol, atol=tol, equal_nan=True)


def _check(plant, runs, settings):
    scalar, interpreted, compiled = _three_ways(plant, runs, settings)
    _same(scalar, compiled, messages=False)  # the scalar master words a few stops differently
    _same(interpreted, compiled)
    return compiled


def _arsmc_population(n, seed, **kw):
    rng = np.random.default_rng(seed)
    return [ARSMCController(**{k: abs(v * (1 + 0.3 * rng.standard_normal())) for k, v in POINT_B.items()}, **kw)
            for _ in range(n)]


@pytest.mark.parametrize("reading", ["errata", "gradient", "eq49+65", "eq50-double-alpha"])
def test_arsmc_readings_agree_with_the_interpreted_paths(dfjm, reading):
    kw = dict(reading=reading, expose_states=reading == "errata")
    ctrls = _arsmc_population(6, 1, **kw)
    ctrls[2] = ARSMCController(**dict(POINT_B, K0=1e8, phi0=1e-3), **kw)  # leaves the bound at once
    runs = [[c, SineBurst("d", start=0.3, duration=0.2)] for c in ctrls]
    bound = 50.0 if reading in ("errata", "gradient") else 1e12  # let the unstable literal readings run a while
    res = _check(dfjm, runs, RunSettings(stop_time=1.0, step=1e-3, bound=bound))
    assert res[2].status is Status.DIVERGED
    if reading == "errata":  # the literal readings are unstable at these points (ERRATA.md): they diverge later
        assert sum(r.ok for r in res) >= 3
    assert max(len(r.data) for r in res) > 5


@pytest.mark.parametrize("rows_per_flush", [1, 7])
def test_a_record_flushed_every_few_rows_is_the_same(dfjm, monkeypatch, rows_per_flush):
    """The record's staging buffer (pyco.record) flushed from the compiled loop (memmove) and from
    the interpreted one at rows that do not divide the run, with runs stopping in between."""
    import pyco.record

    ctrls = _arsmc_population(5, 7)
    ctrls[1] = ARSMCController(**dict(POINT_B, K0=1e8, phi0=1e-3))  # leaves the bound at once
    runs = [[c, SineBurst("d", start=0.1, duration=0.05)] for c in ctrls]
    settings = RunSettings(stop_time=0.2, step=1e-3, bound=50.0, decimation=3)
    columns = len(Master(dfjm, runs[0]).run(settings).data.columns)
    monkeypatch.setattr(pyco.record, "STAGE_BYTES", rows_per_flush * len(runs) * columns * 8)
    made = []

    class Watched(pyco.record.BatchRecord):
        def __init__(self, *args, **kw):
            super().__init__(*args, **kw)
            made.append(self)

    monkeypatch.setattr("pyco.batch.BatchRecord", Watched)
    res = _check(dfjm, runs, settings)
    assert len(made) == 2 and all(r.block == rows_per_flush for r in made)  # the batches' own records
    for r in res:  # each result holds its own rows only: a run stopped early does not keep the rest
        root = r.data.to_numpy()
        while root.base is not None:
            root = root.base
        assert root.size == r.data.size
    assert res[1].status is Status.DIVERGED and sum(r.ok for r in res) >= 3
    assert len(res[0].data) == 68  # 200 steps every 3rd, and the last


def test_a_controller_model_apart_from_the_plant_agrees(dfjm):
    """The kernels take the controller's own model (here not the plant's)."""
    from pyco.dfjm import NOMINAL

    wrong = NOMINAL.with_values({"m": 0.45, "K_s": 1.1})
    runs = [[c] for c in _arsmc_population(3, 3, model=wrong)] + [[FBLController(315.7, 558.7, 34.8, 13.1, model=wrong)]]
    _check(dfjm, runs[:3], RunSettings(stop_time=0.5, step=1e-3))
    _check(dfjm, runs[3:] * 2, RunSettings(stop_time=0.5, step=1e-3))


@pytest.mark.parametrize("measured", [("m", "h"), ("K_s",), ("h", "J_l", "m")])
def test_measured_constants_are_read_from_each_runs_plant_on_both_paths(dfjm, measured):
    """Measured constants come from the plant's parameters, which differ per run here (Table 4's
    setting): a kernel reading a wrong input index or the model's value instead fails the comparison."""
    wrong = __import__("pyco.dfjm", fromlist=["NOMINAL"]).NOMINAL.with_values({"m": 0.45, "h": 0.05, "K_s": 1.0,
                                                                                "J_l": 0.002})
    runs = [[c] for c in _arsmc_population(3, 4, measured=measured, model=wrong)]
    runs += [[FBLController(315.7, 558.7, 34.8, 13.1, measured=measured, model=wrong)]]
    plant_values = [{"m": 0.39, "h": 0.058}, {"m": 0.42, "h": 0.0625, "K_s": 1.4}, {"m": 0.40, "h": 0.06, "J_l": 0.0024},
                    {"m": 0.41, "h": 0.059, "K_s": 1.3}]
    settings = [RunSettings(stop_time=0.4, step=1e-3, parameters=v) for v in plant_values]
    _check(dfjm, runs[:3], settings[:3])
    res = _check(dfjm, runs[3:] * 2, [settings[3], settings[0]])
    assert res[0].ok and len(res[0].data) == 401


def test_fbl_with_sources_and_an_fmu_error(dfjm):
    gains = [(315.7, 558.7, 34.8, 13.1), (200.0, 400.0, 30.0, 12.0), (315.7, 558.7, 34.8, 13.1), (100.0, 300.0, 25.0, 10.0)]
    runs = [[FBLController(*g), Step("d", 0.2, 0.3)] for g in gains]
    settings = [RunSettings(stop_time=0.5, step=1e-3, bound=100.0)] * 4
    settings[2] = RunSettings(stop_time=0.5, step=1e-3, bound=100.0, parameters={"J_eq": 1e-300})
    res = _check(dfjm, runs, settings)
    assert [r.status for r in res] == [Status.OK, Status.OK, Status.FMU_ERROR, Status.OK]


@pytest.mark.slow  # four block layouts, each compiled once (~8 s on a loaded machine)
def test_generic_blocks_on_the_pendulum(pendulum):
    runs = []
    for k in range(4):
        runs.append([StateFeedback(["phi", "omega"], [8.0 + k, 1.5], output="tau", references={"phi": "r"},
                                   lower=-2.0 - k, upper=3.0), Step("r", 0.1, 0.4 + 0.1 * k)])
    _check(pendulum, runs, RunSettings(stop_time=1.0, step=1e-3, decimation=3))
    runs = [[PID("r", "phi", "tau", kp=10.0 + k, ki=2.0, kd=0.5 + 0.1 * k, step=1e-3, lower=-1.5, upper=1.5 + k),
             SineBurst("r", amplitude=0.5, start=0.05, half_period=0.2, duration=0.4)] for k in range(4)]
    _check(pendulum, runs, RunSettings(stop_time=1.0, step=1e-3))
    runs = [[StateFeedback(["phi", "omega"], [6.0, 1.0 + k], output="tau", references={"phi": "r"}), Constant("r", 0.2 * k)]
            for k in range(3)]
    _check(pendulum, runs, RunSettings(stop_time=0.3, step=1e-3))
    runs = [[Gain("phi", "tau", -5.0 - k)] for k in range(3)]
    _check(pendulum, runs, RunSettings(stop_time=0.3, step=1e-3))


class Blowup(Block):
    """dx/dt = a x^2 and u = x: x reaches inf in finite time (a non-finite state), or NaN input if ``nan_at``."""

    inputs = ("phi",)
    outputs = ("tau",)
    states = ("x",)

    def __init__(self, a: float, nan_at: float = math.inf):
        self.a, self.nan_at = float(a), float(nan_at)

    def initial_state(self):
        return [1.0]

    def _outputs(self, t, x, u):
        return (x[0] * 0.0 + np.where(t >= self.nan_at, np.nan, 0.0) if not isinstance(x[0], float)
                else (math.nan if t >= self.nan_at else x[0] * 0.0),)

    def _derivatives(self, t, x, u):
        return (self.a * x[0] * x[0],)

    def lockstep_kernel(self):
        return Kernel(_blowup, np.column_stack([np.broadcast_to(self.a, (np.size(self.a),)),
                                                np.broadcast_to(self.nan_at, (np.size(self.a),))]))


@numba.njit
def _blowup(t, h, x, u, p, y, dx):
    y[0] = np.nan if t >= p[1] else x[0] * 0.0
    dx[0] = p[0] * x[0] * x[0]


def test_non_finite_states_and_inputs_stop_the_same_runs_at_the_same_row(pendulum):
    runs = [[Blowup(0.0)], [Blowup(1e4)], [Blowup(0.0, nan_at=0.0123)], [Blowup(3e3)], [Blowup(0.0)]]
    res = _check(pendulum, runs, RunSettings(stop_time=0.05, step=1e-3))
    assert [r.status for r in res] == [Status.OK, Status.DIVERGED, Status.DIVERGED, Status.DIVERGED, Status.OK]
    assert "non-finite plant input" in res[2].message and "block state" in res[1].message


def test_a_wall_clock_limit_times_out_on_both_paths(dfjm):
    import sys

    from pyco.lockstep import _clock

    if sys.platform.startswith("linux"):  # the compiled loop charges the clock itself (else Python does)
        assert _clock() is not None
    runs = [[c] for c in _arsmc_population(3, 2)]
    settings = RunSettings(stop_time=50.0, step=1e-3, wall_clock_limit=0.005)  # a run of 50 s takes ~0.02 s
    for kernels in (False, True):
        res = BatchMaster(dfjm, runs).run([settings] * 3, kernels=kernels)
        assert all(r.status is Status.TIMEOUT for r in res)
        assert all(0 < r.stop_time < 50.0 for r in res)


def test_a_generous_wall_clock_limit_changes_nothing_on_the_compiled_path(dfjm):
    """The loop that charges the clock (a limit set, as in every study) against the one that does
    not: the same results, none timed out (a variable of the fused loop once shadowed the clock
    reading, and every study run timed out at its first charge)."""
    runs = [[c, SineBurst("d", start=0.3, duration=0.2)] for c in _arsmc_population(6, 3)]
    free = BatchMaster(dfjm, runs).run([RunSettings(stop_time=1.0, step=1e-3, bound=50.0)] * 6, kernels=True)
    timed = BatchMaster(dfjm, runs).run([RunSettings(stop_time=1.0, step=1e-3, bound=50.0, wall_clock_limit=60.0)] * 6,
                                        kernels=True)
    assert not any(r.status is Status.TIMEOUT for r in timed)
    _same(free, timed)
    interpreted = BatchMaster(dfjm, runs).run([RunSettings(stop_time=1.0, step=1e-3, bound=50.0,
                                                           wall_clock_limit=60.0)] * 6, kernels=False)
    _same(interpreted, timed)


def test_blocks_without_kernels_fall_back_with_the_reason(dfjm):
    runs = [[c] for c in _arsmc_population(2, 3, online=False)]
    from pyco.blocks import Schedule
    from pyco.dfjm.kernels import _arsmc_kernel
    from pyco.lockstep import kernel_for

    assert "online" in _arsmc_kernel(ARSMCController(**POINT_B, online=True), 1)
    assert isinstance(kernel_for(runs[0][0], 1), Kernel)

    sched = BatchMaster(dfjm, [r + [Schedule({"m": [(0.0, 0.403), (0.5, 0.42)]})] for r in runs])
    sched.run([RunSettings(stop_time=0.01, step=1e-3)] * 2)
    assert "plant parameters" in sched.lockstep_reason
    with pytest.raises(RuntimeError, match="plant parameters"):
        sched.run([RunSettings(stop_time=0.01, step=1e-3)] * 2, kernels=True)


class Squares(Block):
    """u = -k x with dx/dt = -x, its kernel computing through a temporary array (an allocation)."""

    inputs = ("phi",)
    outputs = ("tau",)
    states = ("x",)

    def __init__(self, k: float):
        self.k = k

    def initial_state(self):
        return [0.01]

    def _outputs(self, t, x, u):
        return (-self.k * x[0],)

    def _derivatives(self, t, x, u):
        return (-x[0],)

    def lockstep_kernel(self):
        return Kernel(_squares, np.broadcast_to(np.asarray(self.k, float), (np.size(self.k),))[:, None])


@numba.njit
def _squares(t, h, x, u, p, y, dx):
    tmp = np.empty(1)  # allocates: the loop cannot compile without numba's reference counting
    tmp[0] = -p[0] * x[0]
    y[0] = tmp[0]
    dx[0] = -x[0]


def test_a_kernel_that_allocates_runs_on_the_loop_with_reference_counting(pendulum):
    res = _check(pendulum, [[Squares(k)] for k in (0.5, 2.0, 4.0)], RunSettings(stop_time=0.2, step=1e-3))
    assert all(r.ok for r in res) and len(res[0].data) == 201
    # the recorded control is the hand-typed law on the recorded state: u = -k x(t), x(t) = 0.01 (1 - h)^k
    x = 0.01 * (1 - 1e-3) ** np.arange(201)
    np.testing.assert_allclose(res[1].data["tau"].to_numpy(), -2.0 * x, rtol=1e-12)


class Lead(Block):
    """u = -k (phi + x) with dx/dt = phi - x, x kept at or below ``cap``; ``bug`` picks what its kernel gets wrong."""

    inputs = ("phi",)
    outputs = ("tau",)
    states = ("x",)

    def __init__(self, k: float, bug: float = 0.0, cap: float = 1.0):
        self.k, self.bug, self.cap = k, bug, cap

    def _outputs(self, t, x, u):
        return (-self.k * (u[0] + x[0]),)

    def _derivatives(self, t, x, u):
        return (u[0] - x[0],)

    def _constrain(self, x):
        return [np.minimum(x[0], self.cap)]

    def lockstep_kernel(self):
        n = np.size(self.k)
        return Kernel(_lead, np.column_stack([np.broadcast_to(v, (n,)) for v in (self.k, self.bug, self.cap)]),
                      constrain=_lead_cap)


@numba.njit
def _lead(t, h, x, u, p, y, dx):
    if p[1] == 1.0:  # a wrong sign in the output
        y[0] = p[0] * (u[0] + x[0])
    elif p[1] == 2.0:  # the output never written
        pass
    elif p[1] == 4.0:  # wrong only once the run is under way
        y[0] = -p[0] * (u[0] + x[0]) * (2.0 if t > 0.1 else 1.0)
    elif p[1] == 5.0:  # the same law, its terms in another order: rounding only
        y[0] = -(p[0] * x[0] + p[0] * u[0])
    else:
        y[0] = -p[0] * (u[0] + x[0])
    dx[0] = (x[0] - u[0]) if p[1] == 3.0 else (u[0] - x[0])  # 3: a wrong derivative


@numba.njit
def _lead_cap(x, p):
    if x[0] > p[2] * (0.5 if p[1] == 6.0 else 1.0):  # 6: a constraint at another bound
        x[0] = p[2] * (0.5 if p[1] == 6.0 else 1.0)


@pytest.mark.parametrize("bug, what", [(1.0, "output 'tau'"), (2.0, "output 'tau' is nan from the kernel"),
                                       (3.0, "derivative of state 'x'"), (6.0, "state 'x' after the Euler step")])
def test_a_kernel_that_disagrees_with_its_block_is_refused(pendulum, bug, what):
    from pyco.lockstep import KernelMismatch

    runs = [[Lead(2.0)], [Lead(3.0, bug=bug, cap=1e-4)]]  # the cap bites at the first step
    settings = RunSettings(stop_time=0.05, step=1e-3, initial_state={"phi": 0.5})
    with pytest.raises(KernelMismatch, match=r"Lead's lockstep kernel disagrees .* at t = 0 \(run 1 of the batch\): " + what):
        BatchMaster(pendulum, runs).run([settings] * 2, kernels=True)
    BatchMaster(pendulum, runs).run([settings] * 2, kernels=False)  # the block itself is fine


def test_a_kernel_wrong_only_later_is_refused_at_a_return_of_the_loop(pendulum, monkeypatch):
    import pyco.lockstep
    from pyco.lockstep import KernelMismatch

    runs = [[Lead(2.0, bug=4.0)], [Lead(3.0)]]
    settings = RunSettings(stop_time=0.3, step=1e-3, initial_state={"phi": 0.5})
    monkeypatch.setattr(pyco.lockstep, "SLICE", 0.0)  # the loop hands back every 8 steps: checked each time
    with pytest.raises(KernelMismatch, match=r"disagrees with the block's Python at t = 0\.10[1-8] \(run 0"):
        BatchMaster(pendulum, runs).run([settings] * 2, kernels=True)


def test_a_kernel_that_rounds_otherwise_is_accepted_and_agrees(pendulum, monkeypatch):
    import pyco.lockstep

    monkeypatch.setattr(pyco.lockstep, "SLICE", 0.0)
    runs = [[Lead(2.0 + k, bug=5.0, cap=0.2)] for k in range(3)]
    res = _check(pendulum, runs, RunSettings(stop_time=0.3, step=1e-3, initial_state={"phi": 0.5}))
    assert all(r.ok for r in res)
    assert res[0].data["tau"].iloc[0] == -2.0 * 0.5  # the hand-typed law at t = 0: x = 0


def test_a_wrong_kernel_is_refused_through_a_process_runner_in_one_line(pendulum_fmu):
    from pyco.lockstep import KernelMismatch
    from pyco.runners import ProcessRunner, RunSpec

    settings = RunSettings(stop_time=0.05, step=1e-3, initial_state={"phi": 0.5})
    specs = [RunSpec(plant=str(pendulum_fmu), blocks=[Lead(2.0 + k, bug=1.0)], settings=settings) for k in range(4)]
    with ProcessRunner(workers=1) as runner:
        with pytest.raises(KernelMismatch, match=r"^Lead's lockstep kernel disagrees") as info:
            runner.run(specs, progress=False)
    assert "\n" not in str(info.value)


class ScalarCap(Lead):
    """Lead with a scalar-only _constrain (fine in the scalar master, raises on arrays) and a kernel
    whose derivative is wrong (bug 3)."""

    def _constrain(self, x):
        return [x[0] if x[0] <= self.cap else self.cap]


def test_a_block_whose_python_fails_on_arrays_never_runs_its_kernel_unchecked(pendulum, pendulum_fmu):
    """The check returned without checking when the block's Python raised on arrays: the wrong
    kernel ran, ok, 0.54 against 0.45 alone. Now the exception goes out of the batch and a runner
    runs each run alone on the block's Python."""
    from pyco.runners import RunSpec, SerialRunner, run_many

    settings = RunSettings(stop_time=0.05, step=1e-3, initial_state={"phi": 0.5})
    runs = [[ScalarCap(2.0, bug=3.0)], [ScalarCap(3.0, bug=3.0)]]
    with pytest.raises(ValueError, match="truth value of an array"):
        BatchMaster(pendulum, runs).run([settings] * 2, kernels=True)
    specs = [RunSpec(plant=str(pendulum_fmu), blocks=r, settings=settings) for r in runs]
    alone = [Master(pendulum, r).run(settings) for r in runs]
    _same(alone, run_many(specs, SerialRunner(), progress=False))
