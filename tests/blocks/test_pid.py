"""The PID block against the issue's formula typed by hand, alone and in a lockstep batch."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pyco import BatchMaster, Master, Plant, RunSettings, Step
from pyco.blocks import PID, StateFeedback
from pyco.blocks.stack import stack_blocks


def by_hand(errors, kp, ki, kd, h, lo, hi):
    """u_k = kp e_k + ki I_k + kd (e_k - e_{k-1})/h, e_{-1} = e_0, I_0 = 0, clamped integrator."""
    out, integral, prev = [], 0.0, errors[0]
    for e in errors:
        raw = kp * e + ki * integral + kd * (e - prev) / h
        u = min(max(raw, lo), hi)
        if not ((raw > hi and e > 0) or (raw < lo and e < 0)):
            integral += h * e
        prev = e
        out.append(u)
    return out


def drive(block, errors, h):
    """Feed the block r = e, y = 0 and advance its states as the master does (x += h dx)."""
    x, out = [float(v) for v in block.initial_state()], []
    for e in errors:
        out.append(block.outputs_at(0.0, x, [e, 0.0])[0])
        x = [xi + h * d for xi, d in zip(x, block.derivatives_at(0.0, x, [e, 0.0]))]
    return out


ERRORS = [1.0, 0.8, 0.5, 0.1, -0.2, -0.6, -0.9, -0.4, 0.3, 0.7, 1.5, 2.0, 1.0, 0.0]


@pytest.mark.parametrize("limits", [(-math.inf, math.inf), (-0.5, 0.5), (-2.0, 1.0)])
def test_pid_is_the_formula(limits):
    h = 0.01
    got = drive(PID("r", "y", "u", kp=2.0, ki=30.0, kd=0.004, step=h, lower=limits[0], upper=limits[1]), ERRORS, h)
    want = by_hand(ERRORS, 2.0, 30.0, 0.004, h, *limits)
    assert got == pytest.approx(want, rel=1e-12, abs=1e-12)


def test_anti_windup_holds_the_integrator_only_while_pushing_into_the_limit():
    h = 0.1
    pid = PID("r", "y", "u", kp=0.0, ki=1.0, step=h, lower=-1.0, upper=1.0)
    # a long positive error saturates u; I stops at 1.1 (the first step past the limit), where
    # without clamping it would reach 2.0 and keep u at the limit for 10 steps after the error turns
    errors = [1.0] * 20 + [-1.0] * 3
    u = drive(pid, errors, h)
    assert u[19] == 1.0 and u[20] == 1.0
    assert u[21] == pytest.approx(1.0, abs=1e-12) and u[22] == pytest.approx(0.9, abs=1e-12)


def test_a_stacked_pid_computes_each_member():
    h = 0.01
    blocks = [PID("r", "y", "u", kp=kp, ki=5.0, kd=0.01, step=h, lower=-1.0, upper=1.0) for kp in (0.5, 2.0, 8.0)]
    st = stack_blocks(blocks)
    x = [np.zeros(3) for _ in st.states]
    outs = []
    for e in ERRORS:
        u = [np.full(3, e), np.zeros(3)]
        outs.append(st._outputs(0.0, x, u)[0])
        x = [xi + h * d for xi, d in zip(x, st._derivatives(0.0, x, u))]
    for i, kp in enumerate((0.5, 2.0, 8.0)):
        assert [o[i] for o in outs] == pytest.approx(by_hand(ERRORS, kp, 5.0, 0.01, h, -1.0, 1.0), rel=1e-12)


def test_batch_and_scalar_masters_agree_on_pid_and_state_feedback(pendulum_fmu):
    plant = Plant(pendulum_fmu)
    settings = RunSettings(stop_time=1.0, step=0.01, parameters={"phi0": 0.0})
    runs = [[Step("phi_ref", 0.0, 0.5), PID("phi_ref", "phi", "tau", kp=kp, ki=2.0, kd=0.3, step=0.01, lower=-1, upper=1)]
            for kp in (1.0, 5.0)]
    runs += [[Step("phi_ref", 0.0, 0.5), StateFeedback(["phi", "omega"], [k, 0.2], output="tau",
                                                        references={"phi": "phi_ref"}, lower=-1, upper=1)]
             for k in (1.0, 5.0)]
    for group in (runs[:2], runs[2:]):
        batch = BatchMaster(plant, group).run([settings] * 2)
        for blocks, res in zip(group, batch):
            alone = Master(plant, blocks).run(settings)
            assert np.abs(alone.data.to_numpy() - res.data.to_numpy()).max() < 1e-12
    plant.close()


def test_state_feedback_tracks_its_reference_signal():
    sf = StateFeedback(["a", "b"], [2.0, 3.0], output="u", offset=0.5, setpoints=[0.0, 1.0], references={"a": "r"})
    assert sf.inputs == ("a", "b", "r")
    # u = 0.5 - 2 (a - r) - 3 (b - 1)
    assert sf.outputs_at(0.0, [], [1.0, 2.0, 4.0])[0] == 0.5 - 2 * (1 - 4) - 3 * (2 - 1)
    limited = StateFeedback(["a"], [10.0], output="u", lower=-1.0, upper=1.0)
    assert limited.outputs_at(0.0, [], [5.0]) == [-1.0]


def test_the_started_flag_is_one_after_the_first_step_and_stays():
    # the state a result reports (block_states): 0 before the first step, exactly 1 ever after
    h = 0.01
    pid = PID("r", "y", "u", kp=1.0, kd=0.1, step=h)
    x = [float(v) for v in pid.initial_state()]
    assert x[2] == 0.0
    for e in ERRORS:
        x = [xi + h * d for xi, d in zip(x, pid.derivatives_at(0.0, x, [e, 0.0]))]
        assert x[2] == 1.0


def test_a_run_of_another_step_than_the_pids_is_refused(pendulum_fmu):
    """PID(step=0.02) in a 0.01 s run halved its derivative term (status ok); with the default
    step=1e-3 it diverged. Both masters now refuse the run, naming the step to build it with."""
    from pyco import SettingsError

    settings = RunSettings(stop_time=0.1, step=0.01)
    with Plant(pendulum_fmu) as plant:
        for step in (0.02, 1e-3):
            blocks = [Step("phi_r", 0.05, 1.0), PID("phi_r", "phi", "tau", kd=0.01, step=step)]
            with pytest.raises(SettingsError, match=r"PID was built for a step of .* s, the run's step is 0.01 s: "
                                                    r"build it with step=0.01"):
                Master(plant, blocks).run(settings)
            with pytest.raises(SettingsError, match="PID was built for a step of"):
                BatchMaster(plant, [blocks, [Step("phi_r", 0.05, 1.0),
                                             PID("phi_r", "phi", "tau", kd=0.01, step=0.01)]]).run([settings] * 2)
        ok = Master(plant, [Step("phi_r", 0.05, 1.0), PID("phi_r", "phi", "tau", kd=0.01, step=0.01)]).run(settings)
    assert ok.ok
    tau = ok.data["tau"].to_numpy()
    # by hand: e = r - phi jumps by 1 at t = 0.05, so there tau = kd (e_k - e_{k-1}) / h
    k = int(round(0.05 / 0.01))
    assert tau[k] == pytest.approx(0.01 * (1.0 + (ok.data["phi"].iloc[k - 1] - ok.data["phi"].iloc[k])) / 0.01, rel=1e-9)
