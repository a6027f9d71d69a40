"""The committed plant FMUs, driven with plain fmpy calls, against independent scipy references."""

from __future__ import annotations

from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

from conftest import FMUS
from reference import DFJM_PARAMS, DFJM_X0, PENDULUM_PARAMS, dfjm_constants, dfjm_rhs, integrate, pendulum_rhs

STATES = ["theta", "alpha", "theta_dot", "alpha_dot"]


@pytest.mark.parametrize("fmu", sorted(FMUS.glob("*.fmu")), ids=lambda p: p.name)
def test_fmpy_validate_reports_no_problems(fmu):
    assert validate_fmu(str(fmu)) == []


class Slave:
    """A bare fmpy co-simulation loop, so the plant is tested without pyco's master."""

    def __init__(self, path: Path, tmp_path: Path):
        self.md = fmpy.read_model_description(str(path))
        unzipped = fmpy.extract(str(path), unzipdir=str(tmp_path / path.stem))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=unzipped,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName="test")
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.t = 0.0

    def set(self, **values):
        self.fmu.setReal([self.vr[k] for k in values], list(values.values()))

    def get(self, names):
        return np.array(self.fmu.getReal([self.vr[n] for n in names]))

    def run(self, stop, step, names, inputs=lambda t: {}):
        rows = [self.get(names)]
        n = int(round((stop - self.t) / step))
        t0 = self.t
        for k in range(n):
            if (vals := inputs(self.t)):
                self.set(**vals)
            self.fmu.doStep(self.t, step)
            self.t = t0 + (k + 1) * step
            rows.append(self.get(names))
        return np.array(rows)

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


@pytest.fixture
def dfjm(dfjm_fmu, tmp_path):
    s = Slave(dfjm_fmu, tmp_path)
    yield s
    s.close()


def test_uncontrolled_dfjm_matches_scipy(dfjm):
    got = dfjm.run(15.0, 1e-3, STATES)
    t = np.linspace(0, 15, len(got))
    ref = integrate(lambda t, x: dfjm_rhs(x, 0.0, 0.0, DFJM_PARAMS), DFJM_X0, t)
    assert np.abs(got - ref).max() < 1e-8
    # the hanging link (g = -9.81) settles by itself: the baseline every controller is compared to
    assert np.abs(got[-1]).max() < 1e-6


def test_voltage_step_matches_scipy(dfjm):
    def u(t):
        return 0.5 if t >= 1.0 - 1e-12 else 0.0

    got = dfjm.run(15.0, 1e-3, STATES, inputs=lambda t: {"u": u(t)})
    t = np.linspace(0, 15, len(got))
    # the reference holds u over each communication step, as the FMU does, by integrating per piece
    ref1 = integrate(lambda t, x: dfjm_rhs(x, 0.0, 0.0, DFJM_PARAMS), DFJM_X0, t[t <= 1.0 + 1e-12])
    ref2 = integrate(lambda t, x: dfjm_rhs(x, 0.5, 0.0, DFJM_PARAMS), ref1[-1], t[t >= 1.0 - 1e-12])
    ref = np.vstack([ref1, ref2[1:]])
    assert np.abs(got - ref).max() < 1e-8
    assert abs(got[-1, 0]) > 0.1  # the servo really moved


def test_derived_parameters_follow_m_and_h(dfjm):
    n1, n2, n3 = dfjm_constants(DFJM_PARAMS)
    assert dfjm.get(["N1", "N2", "N3"]) == pytest.approx([n1, n2, n3], rel=1e-14)
    assert dfjm.get(["N1", "N2", "N3"]) == pytest.approx([-836.91, 28.019, 49.322], abs=5e-3)  # ERRATA.md


def test_changing_m_and_h_mid_run_matches_reference(dfjm):
    first = dfjm.run(4.0, 1e-3, STATES, inputs=lambda t: {"u": 0.2})
    dfjm.set(m=0.42315, h=0.057)
    second = dfjm.run(10.0, 1e-3, STATES, inputs=lambda t: {"u": 0.2})
    p2 = dict(DFJM_PARAMS, m=0.42315, h=0.057)
    t1, t2 = np.linspace(0, 4, len(first)), np.linspace(4, 10, len(second))
    ref1 = integrate(lambda t, x: dfjm_rhs(x, 0.2, 0.0, DFJM_PARAMS), DFJM_X0, t1)
    ref2 = integrate(lambda t, x: dfjm_rhs(x, 0.2, 0.0, p2), ref1[-1], t2)
    assert np.abs(first - ref1).max() < 1e-8
    assert np.abs(second - ref2).max() < 1e-8
    # and the change matters: without it the trajectory is measurably different
    ref_unchanged = integrate(lambda t, x: dfjm_rhs(x, 0.2, 0.0, DFJM_PARAMS), ref1[-1], t2)
    assert np.abs(second - ref_unchanged).max() > 1e-5


def test_every_value_read_reflects_the_latest_step_input_and_parameter(dfjm):
    """The FMU recomputes its derived values (derivatives, the output ``tip``, N1..N3) lazily, each
    group on its first read after what it depends on changed: every read, in any order and after
    any change, must equal the hand-typed model at the FMU's current states, inputs and parameters."""
    der = [f"der({s})" for s in STATES]
    p = dict(DFJM_PARAMS)
    reads = [["tip"], der, ["N1", "N2", "N3"], der + ["tip"], ["N1"] + der]  # one group alone, or several
    for k in range(40):
        if k % 3 == 0:
            dfjm.set(u=0.1 * (k % 7) - 0.3, d=0.01 * (k % 5))
        if k % 10 == 5:  # a tunable parameter mid-run: N1 and the derivatives change with it
            p["K_s"] = 1.2485 * (1 + 0.05 * (k // 10))
            dfjm.set(K_s=p["K_s"])
        for names in (reads[k % len(reads)], STATES + der + ["tip", "N1", "N2", "N3"]):
            got = dict(zip(names, dfjm.get(names)))
            x = dfjm.get(STATES)
            u, d = dfjm.get(["u", "d"])
            want = dict(zip(der, dfjm_rhs(x, u, d, p)), tip=x[0] + x[1], **dict(zip(["N1", "N2", "N3"], dfjm_constants(p))))
            for n in names:
                if n in want:
                    assert got[n] == pytest.approx(want[n], rel=1e-12, abs=1e-12), (k, n)
        dfjm.fmu.doStep(dfjm.t, 1e-3)
        dfjm.t += 1e-3
    assert abs(dfjm.get(["theta"])[0]) > 1e-4  # the inputs moved the plant: the derivatives were not all zero


def test_disturbance_input_enters_link_acceleration(dfjm):
    got = dfjm.run(1.0, 1e-3, STATES, inputs=lambda t: {"d": 3.0})
    t = np.linspace(0, 1, len(got))
    ref = integrate(lambda t, x: dfjm_rhs(x, 0.0, 3.0, DFJM_PARAMS), DFJM_X0, t)
    assert np.abs(got - ref).max() < 1e-8


def test_fmu_state_save_and_restore_reproduces_trajectory(dfjm):
    dfjm.run(3.0, 1e-3, STATES, inputs=lambda t: {"u": 0.1})
    saved = dfjm.fmu.getFMUstate()
    blob = dfjm.fmu.serializeFMUstate(saved)
    a = dfjm.run(6.0, 1e-3, STATES, inputs=lambda t: {"u": 0.1})
    dfjm.fmu.setFMUstate(saved)
    dfjm.t = 3.0
    b = dfjm.run(6.0, 1e-3, STATES, inputs=lambda t: {"u": 0.1})
    assert np.array_equal(a, b)
    restored = dfjm.fmu.deSerializeFMUstate(blob)
    dfjm.fmu.setFMUstate(restored)
    dfjm.t = 3.0
    c = dfjm.run(6.0, 1e-3, STATES, inputs=lambda t: {"u": 0.1})
    assert np.array_equal(a, c)
    dfjm.fmu.freeFMUstate(saved)


def test_model_exchange_runs_under_cvode(dfjm_fmu):
    res = fmpy.simulate_fmu(str(dfjm_fmu), fmi_type="ModelExchange", stop_time=5.0, output_interval=1e-2,
                            relative_tolerance=1e-10, output=STATES)
    got = np.column_stack([res[n] for n in STATES])
    ref = integrate(lambda t, x: dfjm_rhs(x, 0.0, 0.0, DFJM_PARAMS), DFJM_X0, res["time"])
    assert np.abs(got - ref).max() < 1e-7


def test_initial_state_parameters(dfjm_fmu):
    res = fmpy.simulate_fmu(str(dfjm_fmu), stop_time=0.5, output_interval=1e-3,
                            start_values={"theta0": 0.1, "alpha_dot0": -0.5}, output=STATES)
    x0 = np.array([0.1, 0.0, 0.0, -0.5])
    assert np.array([res[n][0] for n in STATES]) == pytest.approx(x0, abs=1e-15)
    ref = integrate(lambda t, x: dfjm_rhs(x, 0.0, 0.0, DFJM_PARAMS), x0, res["time"])
    assert np.abs(np.column_stack([res[n] for n in STATES]) - ref).max() < 1e-8


def test_pendulum_matches_scipy(pendulum_fmu, tmp_path):
    s = Slave(pendulum_fmu, tmp_path)
    got = s.run(10.0, 1e-3, ["phi", "omega", "x_tip"], inputs=lambda t: {"tau": 0.05})
    s.close()
    t = np.linspace(0, 10, len(got))
    ref = integrate(lambda t, x: pendulum_rhs(x, 0.05, PENDULUM_PARAMS), np.array([0.5, 0.0]), t)
    assert np.abs(got[:, :2] - ref).max() < 1e-8
    assert np.abs(got[:, 2] - 0.3 * np.sin(ref[:, 0])).max() < 1e-8


def test_non_finite_state_fails_the_step_with_a_logged_reason(dfjm_fmu, tmp_path):
    from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

    messages = []

    def logger(env, name, status, category, message, *args):
        messages.append(message.decode())

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(logger)
    md = fmpy.read_model_description(str(dfjm_fmu))
    unzipped = fmpy.extract(str(dfjm_fmu), unzipdir=str(tmp_path / "x"))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier="DFJM", instanceName="bad")
    fmu.instantiate(callbacks=callbacks)
    fmu.setupExperiment(startTime=0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.setReal([vr["J_eq"], vr["u"]], [1e-300, 1.0])
    with pytest.raises(FMICallException):
        for k in range(100):
            fmu.doStep(k * 1e-3, 1e-3)
    assert any("non-finite" in m for m in messages), messages
    fmu.freeInstance()


def test_fixed_parameter_cannot_change_after_initialization(dfjm):
    with pytest.raises(FMICallException):
        dfjm.set(theta0=0.3)
