"""The FMI layer's own calls and messages: errors carry the FMU's log in a fixed form, state
save/restore reproduces a trajectory, unknown names get difflib's suggestions."""

from __future__ import annotations

import difflib
import re

import numpy as np
import pytest

from pyco import Plant, RunSettings, StateFeedback
from pyco.batch import BatchMaster
from pyco.fmi import FMU, FMUError

LOG_LINE = "[Error] logStatusError: fmi2DoStep: the state became non-finite at t = 0 (step 0.001)"


@pytest.fixture(scope="module")
def fmu(dfjm_fmu):
    f = FMU(dfjm_fmu)
    yield f
    f.close()


def _started(fmu, **values):
    inst = fmu.instantiate("t")
    inst.reset()
    inst.setup_experiment(start_time=0.0)
    if values:
        inst.set_real([fmu.variables[k].value_reference for k in values], list(values.values()))
    inst.enter_initialization_mode()
    inst.exit_initialization_mode()
    return inst


def test_fmu_error_message_names_the_call_the_status_and_the_last_five_log_lines():
    e = FMUError("fmi2DoStep", 3, [f"line {i}" for i in range(7)])
    assert (e.call, e.status, e.log) == ("fmi2DoStep", 3, [f"line {i}" for i in range(7)])
    assert str(e) == "fmi2DoStep returned Error; FMU log: line 2 | line 3 | line 4 | line 5 | line 6"
    assert str(FMUError("fmi2SetReal", 2)) == "fmi2SetReal returned Discard"
    assert str(FMUError("fmi2GetReal", 9, ["x"])) == "fmi2GetReal returned 9; FMU log: x"


def test_a_failing_step_raises_with_the_fmus_log_line(fmu):
    inst = _started(fmu, J_eq=1e-300)
    inst.set_real([fmu.variables["u"].value_reference], [1.0])
    with pytest.raises(FMUError) as info:
        inst.do_step(0.0, 1e-3)
    e = info.value
    assert (e.call, e.status) == ("fmi2DoStep", 3)
    assert list(e.log) == [LOG_LINE]  # "[status] category: message", decoded from the FMU's bytes
    assert str(e) == f"fmi2DoStep returned Error; FMU log: {LOG_LINE}"
    inst.reset()  # the log starts afresh with each run
    assert len(inst.log) == 0
    inst.free()


def test_batch_error_names_the_batched_calls_and_the_instances_log(dfjm_fmu):
    states = ["theta", "alpha", "theta_dot", "alpha_dot"]
    with Plant(dfjm_fmu) as plant:
        res = BatchMaster(plant, [[StateFeedback(states, [0, 0, 0, 0], offset=1.0)]] * 2).run(
            [RunSettings(stop_time=0.01, parameters={"J_eq": 1e-300}), RunSettings(stop_time=0.01)])
    assert res[0].message == f"at t = 0: fmi2SetReal/fmi2DoStep/fmi2GetReal returned Error; FMU log: {LOG_LINE}"
    assert res[1].ok


def test_saved_state_restores_the_trajectory(fmu):
    inst = _started(fmu, theta0=0.2)
    vrs = [fmu.variables[n].value_reference for n in ("theta", "alpha", "theta_dot", "alpha_dot")]
    for k in range(50):
        inst.do_step(k * 1e-3, 1e-3)
    saved = inst.get_state()
    for k in range(50, 100):
        inst.do_step(k * 1e-3, 1e-3)
    first = inst.get_real(vrs)
    inst.set_state(saved)
    assert inst.get_real(vrs) != first  # back at t = 0.05
    for k in range(50, 100):
        inst.do_step(k * 1e-3, 1e-3)
    assert inst.get_real(vrs) == first
    inst.free_state(saved)
    inst.free()


def test_status_check_raises_above_warning(fmu):
    inst = fmu.instantiate("c")
    inst.log.append("[Error] x: y")
    inst._check("fmi2DoStep", 0)
    inst._check("fmi2DoStep", 1)  # a warning is not an error
    with pytest.raises(FMUError) as info:
        inst._check("fmi2DoStep", 2)
    assert (info.value.call, info.value.status, info.value.log) == ("fmi2DoStep", 2, ["[Error] x: y"])
    inst.free()


def test_unknown_name_suggests_difflibs_three_closest(fmu):
    known = list(fmu.variables)
    with pytest.raises(KeyError) as info:
        fmu.variable("theta_dott")
    close = difflib.get_close_matches("theta_dott", known, n=3)
    assert len(difflib.get_close_matches("theta_dott", known, n=4)) == 4  # so n=3 is a real cut
    assert str(info.value) == (f"DFJM.fmu has no variable named 'theta_dott'. 'theta_dott': did you mean "
                               f"{', '.join(close)}? It has: {', '.join(known)}")
    with pytest.raises(KeyError) as info:
        fmu.lookup(["zzz", "qqq"], causality=("input",), what="input")
    assert str(info.value) == "DFJM.fmu has no input named 'zzz', 'qqq'. It has: u, d"
    assert re.fullmatch(r"FMU\('.*DFJM\.fmu', model='DFJM'\)", repr(fmu))


def test_log_lines_are_decoded_and_keep_unknown_statuses(fmu):
    inst = fmu.instantiate("l")
    inst._on_log(None, b"l", 3, b"logStatusError", b"bad \xff byte")  # what the FMU's C logger passes
    inst._on_log(None, b"l", 1, "cat", "already text")
    inst._on_log(None, b"l", 9, b"c\xfe", b"x")
    assert list(inst.log) == ["[Error] logStatusError: bad \ufffd byte", "[Warning] cat: already text", "[9] c\ufffd: x"]
    inst.free()


def test_a_failing_state_restore_names_its_call(fmu):
    inst = _started(fmu)
    with pytest.raises(FMUError) as info:
        inst.set_state(None)
    assert (info.value.call, info.value.status) == ("fmi2SetFMUstate", 3)
    inst.free()


def test_several_unknown_names_each_get_their_suggestions(fmu):
    known = list(fmu.variables)
    with pytest.raises(KeyError) as info:
        fmu.lookup(["thetaa", "alphaa"])
    hints = [f"{n!r}: did you mean {', '.join(difflib.get_close_matches(n, known, n=3))}?" for n in ("thetaa", "alphaa")]
    assert str(info.value) == (f"DFJM.fmu has no variable named 'thetaa', 'alphaa'. {' '.join(hints)} "
                               f"It has: {', '.join(known)}")
