"""The Modelica Reference FMUs through pyco's real paths, each compared with an independent reference.

The six cases of issue 9's "Why" (each failed before this test file existed), then the done-when:
every FMI 2.0 / 3.0 Co-Simulation Reference FMU without arrays or clocks gives fmpy.simulate_fmu's
trajectories through `pyco simulate`, and the ME-only VanDerPol and BouncingBall match fmpy's own
Model Exchange simulation to 1e-6 relative.
"""

from __future__ import annotations

import re

import fmpy
import numpy as np
import pandas as pd
import pytest

from pyco import BatchMaster, Constant, Master, Plant, RunSettings, Status, WiringError
from pyco.blocks import Block, BlockContractError
from pyco.cli import main
from pyco.fmi import FMU, FMUFormatError
from pyco.variables import VariableValueError

CS_MODELS = ["BouncingBall", "Dahlquist", "Feedthrough", "Resource", "Stair", "VanDerPol"]


def _fmpy(path, **kw):
    return fmpy.simulate_fmu(str(path), **kw)


# -- the six cases under "Why" ----------------------------------------------------------------------


@pytest.mark.parametrize("model", ["Feedthrough", "Resource"])
def test_simulate_defaults_without_step_size_do_not_crash(reference_fmus, tmp_path, capsys, model):
    # the default experiment has stopTime but no stepSize; fmpy keeps stopTime as a string
    path = reference_fmus(model)
    out = tmp_path / "f.csv"
    assert main(["simulate", str(path), "--output-file", str(out)]) == 0
    data = pd.read_csv(out)
    ref = _fmpy(path)
    assert len(data) == len(ref) and np.allclose(data["time"], ref["time"], rtol=0, atol=1e-12)


def test_integer_boolean_enumeration_string_outputs_are_recorded_typed(reference_fmus):
    # Feedthrough: every output equals its input (the model's equations), set here before the run
    with Plant(reference_fmus("Feedthrough"), fmu_names=True) as plant:
        settings = RunSettings(stop_time=0.1, step=0.05, parameters={
            "Int32_input": 3, "Boolean_input": True, "Enumeration_input": 2, "String_input": "hello",
            "Float64_discrete_input": 1.25})
        res = Master(plant).run(settings)
    d = res.data
    assert res.ok and len(d) == 3
    assert d["Int32_output"].dtype == np.int64 and (d["Int32_output"] == 3).all()
    assert d["Boolean_output"].dtype == bool and d["Boolean_output"].all()
    assert d["Enumeration_output"].dtype == np.int64 and (d["Enumeration_output"] == 2).all()
    assert d["String_output"].dtype == object and (d["String_output"] == "hello").all()
    assert (d["Float64_discrete_output"] == 1.25).all()


def test_stair_integer_output_matches_fmpy(reference_fmus, tmp_path):
    path = reference_fmus("Stair")
    out = tmp_path / "s.csv"
    assert main(["simulate", str(path), "--output-file", str(out)]) == 0  # terminated: data kept, exit 0
    data = pd.read_csv(out)
    ref = _fmpy(path)
    assert list(data.columns) == ["time", "counter"]
    np.testing.assert_array_equal(data["counter"].to_numpy(), ref["counter"])
    np.testing.assert_allclose(data["time"].to_numpy(), ref["time"], rtol=0, atol=1e-12)


def test_set_integer_and_boolean_parameters_with_type_checks(reference_fmus, tmp_path, capsys):
    path = reference_fmus("Feedthrough")
    out = tmp_path / "f.csv"
    assert main(["simulate", str(path), "--set", "Int32_input=7", "--set", "Boolean_input=true",
                 "--stop-time", "0.1", "--step", "0.05", "--output-file", str(out)]) == 0
    data = pd.read_csv(out)
    assert (data["Int32_output"] == 7).all() and data["Boolean_output"].all()
    capsys.readouterr()
    assert main(["simulate", str(path), "--set", "Int32_input=2.5", "--output-file", str(out)]) == 2
    err = capsys.readouterr().err
    assert "Int32_input (Integer) takes an integer" in err and "Traceback" not in err
    assert main(["simulate", str(path), "--set", "Boolean_input=maybe", "--output-file", str(out)]) == 2
    assert "takes true or false" in capsys.readouterr().err


def test_discard_terminate_is_its_own_status_with_data_kept(reference_fmus):
    for version in (2, 3):
        with Plant(reference_fmus("Stair", version), fmu_names=True) as plant:
            res = Master(plant).run(RunSettings(stop_time=10.0, step=0.2))
        assert res.status is Status.TERMINATED and res.completed and not res.ok
        assert "ended the simulation" in res.message
        # the counter counts seconds from 1 and the FMU stops the run when it would pass 9
        t = res.data["time"].to_numpy()
        np.testing.assert_array_equal(res.data["counter"].to_numpy(), 1 + np.floor(t + 1e-9).astype(int))
        assert res.stop_time == pytest.approx(9.0) and t[-1] == pytest.approx(9.0)


def test_direct_feedthrough_input_is_seen_at_t0(reference_fmus, tmp_path):
    path = reference_fmus("Feedthrough")
    out = tmp_path / "f.csv"
    assert main(["simulate", str(path), "--input", "Float64_continuous_input=3.5", "--stop-time", "0.1",
                 "--step", "0.05", "--output-file", str(out)]) == 0
    data = pd.read_csv(out)
    sig = np.array([(0.0, 3.5), (0.1, 3.5)], dtype=[("time", float), ("Float64_continuous_input", float)])
    ref = _fmpy(path, stop_time=0.1, output_interval=0.05, input=sig)
    assert ref["Float64_continuous_output"][0] == 3.5  # fmpy applies inputs in initialization mode
    np.testing.assert_array_equal(data["Float64_continuous_output"].to_numpy(), ref["Float64_continuous_output"])


def test_block_output_naming_nothing_is_an_error_with_a_suggestion(reference_fmus):
    with Plant(reference_fmus("Feedthrough"), fmu_names=True) as plant:
        with pytest.raises(WiringError, match="'Float64_continous_input'.*Did you mean 'Float64_continuous_input'"):
            Master(plant, [Constant("Float64_continous_input", 1.0)])
    with Plant(reference_fmus("Dahlquist"), fmu_names=True) as plant:
        with pytest.raises(WiringError, match="writes 'u'.*The plant's inputs: none"):
            Master(plant, [Constant("u", 1.0)])
        # declared recorded-only: allowed, and recorded
        res = Master(plant, [Constant("u", 1.0)], recorded=["u"]).run(RunSettings(stop_time=0.2, step=0.1))
        assert res.ok and (res.data["u"] == 1.0).all()


def test_block_returning_a_bare_number_is_named(reference_fmus):
    class Bare(Block):
        outputs = ("Float64_continuous_input",)

        def _outputs(self, t, x, u):
            return 1.0

    with Plant(reference_fmus("Feedthrough"), fmu_names=True) as plant:
        with pytest.raises(BlockContractError, match="block Bare: _outputs returned a bare float"):
            Master(plant, [Bare()]).run(RunSettings(stop_time=0.1, step=0.05))


def test_real_value_for_an_integer_input_is_refused_naming_the_block(reference_fmus):
    with Plant(reference_fmus("Feedthrough"), fmu_names=True) as plant:
        bad = Master(plant, [Constant("Int32_input", 2.5)]).run(RunSettings(stop_time=0.1, step=0.05))
        assert bad.status is Status.ERROR and len(bad.data) == 0  # refused in initialization mode, at t = 0
        assert re.match(r"at t = 0: block Constant gives plant variable Int32_input .*takes an integer", bad.message)
        res = Master(plant, [Constant("Int32_input", 4.0)]).run(RunSettings(stop_time=0.1, step=0.05))
        assert (res.data["Int32_output"] == 4).all()  # an integral float is an integer


# -- FMI 3.0, Model Exchange ------------------------------------------------------------------------


@pytest.mark.parametrize("model", ["BouncingBall", "VanDerPol"])
def test_me_only_matches_fmpy_me_to_1e6(reference_fmus, model):
    path = reference_fmus(model, 2, ("me",))
    with Plant(path, fmu_names=True) as plant:
        assert plant.fmu.interface == "me"
        stop = 3.0
        res = Master(plant).run(RunSettings(stop_time=stop, step=0.01))
    ref = _fmpy(path, stop_time=stop, output_interval=0.01, fmi_type="ModelExchange", record_events=False)
    assert res.ok and len(res.data) == len(ref)
    for name in plant.roles.outputs:
        np.testing.assert_allclose(res.data[name].to_numpy(), ref[name], rtol=1e-6, atol=1e-9)


def test_me_bouncing_ball_bounces_like_the_cs_one(reference_fmus):
    with Plant(reference_fmus("BouncingBall", 2, ("me",)), fmu_names=True) as plant:
        me = Master(plant).run(RunSettings(stop_time=3.0, step=0.01))
    with Plant(reference_fmus("BouncingBall", 2, ("cs",)), fmu_names=True) as plant:
        cs = Master(plant).run(RunSettings(stop_time=3.0, step=0.01))
    # analytic first bounce: h = 1 - g t^2 / 2 reaches 0 at t = sqrt(2 / 9.81); v jumps up by e = 0.7
    v = me.data["v"].to_numpy()
    k = int(np.argmax(np.diff(v) > 1.0)) + 1
    assert me.data["time"][k] == pytest.approx(np.sqrt(2 / 9.81), abs=0.011)
    assert v[k] > 0 and me.data["h"].min() >= -1e-6
    assert np.sum(np.diff(np.sign(v)) > 0) >= 3 and np.sum(np.diff(np.sign(cs.data["v"].to_numpy())) > 0) >= 3
    # CS (fixed-step Euler inside the FMU) and ME (CVode) agree to the CS model's own accuracy
    assert np.abs(me.data["h"] - cs.data["h"]).max() < 0.05


def test_fmi3_typed_feedthrough_with_inputs_and_ranges(reference_fmus):
    with Plant(reference_fmus("Feedthrough", 3), fmu_names=True) as plant:
        blocks = [Constant("Float32_continuous_input", 0.5), Constant("UInt16_input", 65535.0),
                  Constant("Boolean_input", True), Constant("Int64_input", -2 ** 40)]
        res = Master(plant, blocks).run(RunSettings(stop_time=0.1, step=0.05))
        d = res.data
        assert res.ok and (d["Float32_continuous_output"] == 0.5).all() and (d["UInt16_output"] == 65535).all()
        assert d["Boolean_output"].all() and (d["Int64_output"] == -2 ** 40).all()
        with pytest.raises(VariableValueError, match=r"Int8_input \(Int8\): 300 is outside the type's range"):
            Master(plant).run(RunSettings(stop_time=0.1, step=0.05, parameters={"Int8_input": 300}))


@pytest.mark.parametrize("model", ["Clocks", "StateSpace"])
def test_fmi3_clocks_and_arrays_are_refused_by_name(reference_fmus, capsys, tmp_path, model):
    what = {"Clocks": r"inClock1 \(Clock\)", "StateSpace": r"A \(array\)"}[model]
    with pytest.raises(FMUFormatError, match=f"array and clock variables.*{what}"):
        FMU(reference_fmus(model, 3))
    assert main(["simulate", str(reference_fmus(model, 3)), "--output-file", str(tmp_path / "x.csv")]) == 2
    assert "does not support yet" in capsys.readouterr().err
    # info still describes it, and says why pyco cannot run it
    assert main(["info", str(reference_fmus(model, 3))]) == 0
    out = capsys.readouterr().out
    assert "pyco cannot run it: " in out and {"Clocks": "inClock1", "StateSpace": "x0"}[model] in out


# -- done when: every CS Reference FMU as fmpy runs it ------------------------------------------------


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("model", CS_MODELS)
def test_crosscheck_every_reference_fmu(reference_fmus, capsys, model, version):
    path = reference_fmus(model, version)
    assert main(["crosscheck", str(path)]) == 0, capsys.readouterr().out
    out = capsys.readouterr().out
    assert "agree" in out and "DISAGREE" not in out
    ref = _fmpy(path)
    with Plant(path, fmu_names=True) as plant:  # every output a column, typed as its variable
        outputs = plant.role_variables("outputs")
        res = Master(plant).run(RunSettings(stop_time=0.5, step=0.1))
    assert set(v.name for v in outputs) >= set(ref.dtype.names) - {"time"}
    expected = {"float": "float64", "int": "int64", "bool": "bool", "str": "object", "bytes": "object"}
    assert {v.name: str(res.data[v.name].dtype) for v in outputs} == {
        v.name: "uint64" if v.type == "UInt64" else expected[v.kind] for v in outputs}


@pytest.mark.parametrize("model", ["BouncingBall", "VanDerPol", "Stair", "Dahlquist"])
def test_crosscheck_as_model_exchange(reference_fmus, capsys, model):
    assert main(["crosscheck", str(reference_fmus(model, 2)), "--interface", "me"]) == 0, capsys.readouterr().out
    assert main(["crosscheck", str(reference_fmus(model, 3)), "--interface", "me"]) == 0, capsys.readouterr().out


def test_crosscheck_fails_past_the_tolerance(reference_fmus, capsys):
    # ME with a loose integrator tolerance against fmpy's default: the difference shows and exits 1
    path = reference_fmus("VanDerPol", 2)
    assert main(["crosscheck", str(path), "--interface", "me", "--rtol", "1e-15", "--atol", "0"]) == 1
    assert "DISAGREE" in capsys.readouterr().out


# -- types, ranges, info ------------------------------------------------------------------------------


def test_min_max_refused_unless_overridden(reference_fmus, tmp_path, capsys):
    path = reference_fmus("Stair")  # counter: Integer, max = 10
    out = tmp_path / "s.csv"
    assert main(["simulate", str(path), "--set", "counter=11", "--output-file", str(out)]) == 2
    assert "outside its declared range [, 10]" in capsys.readouterr().err
    assert main(["simulate", str(path), "--set", "counter=11", "--allow-out-of-range", "--stop-time", "1",
                 "--output-file", str(out)]) in (0, 1)


def test_info_shows_type_and_range(reference_fmus, capsys):
    assert main(["info", str(reference_fmus("Stair"))]) == 0
    out = capsys.readouterr().out
    line = next(l for l in out.splitlines() if l.startswith("counter"))
    assert "Integer" in line and "[, 10]" in line
    assert main(["info", str(reference_fmus("Feedthrough"))]) == 0
    out = capsys.readouterr().out
    assert "Enumeration(Option)" in out and "{1=Option 1, 2=Option 2}" in out


# -- the batch path on typed plants equals the scalar path --------------------------------------------


def test_batch_equals_scalar_on_typed_and_terminating_plants(reference_fmus):
    with Plant(reference_fmus("Feedthrough"), fmu_names=True) as plant:
        runs = [[Constant("Int32_input", float(k)), Constant("Float64_continuous_input", 0.5 * k)] for k in range(3)]
        settings = RunSettings(stop_time=0.2, step=0.05)
        batch = BatchMaster(plant, runs).run([settings] * 3)
        for k, b in enumerate(batch):
            s = Master(plant, runs[k]).run(settings)
            pd.testing.assert_frame_equal(b.data, s.data)
    with Plant(reference_fmus("Stair"), fmu_names=True) as plant:
        settings = RunSettings(stop_time=10.0, step=0.2)
        b = BatchMaster(plant, [[], []]).run([settings] * 2)
        s = Master(plant).run(settings)
        for r in b:
            assert r.status is Status.TERMINATED and r.stop_time == pytest.approx(s.stop_time)
            pd.testing.assert_frame_equal(r.data, s.data)


@pytest.mark.parametrize("version", [2, 3])
def test_me_instance_gives_states_and_derivatives_for_linearization(reference_fmus, version):
    # VanDerPol: der(x0) = x1, der(x1) = mu (1 - x0^2) x1 - x0 with mu = 1, typed by hand
    fmu = FMU(reference_fmus("VanDerPol", version), interface="me")
    inst = fmu.instantiate()
    inst.setup_experiment(0.0, None, 1.0)
    inst.enter_initialization_mode()
    inst.exit_initialization_mode()
    assert inst.state_names() == ["x0", "x1"]
    np.testing.assert_array_equal(inst.states(), [2.0, 0.0])
    inst.set_states([0.5, 0.3])
    np.testing.assert_allclose(inst.derivatives(), [0.3, (1 - 0.25) * 0.3 - 0.5], rtol=1e-15)
    inst.free()
    fmu.close()


def _feedthrough_with_input_max(reference_fmus, folder):
    """Feedthrough with ``max="10"`` declared on Float64_continuous_input."""
    import zipfile

    src = reference_fmus("Feedthrough")
    dst = folder / "Feedthrough.fmu"
    with zipfile.ZipFile(src) as a, zipfile.ZipFile(dst, "w") as b:
        for item in a.infolist():
            data = a.read(item.filename)
            if item.filename == "modelDescription.xml":
                text = data.decode()
                i = text.index('name="Float64_continuous_input"')
                j = text.index("<Real start=\"0\"/>", i)
                data = (text[:j] + '<Real start="0" max="10"/>' + text[j + len('<Real start="0"/>'):]).encode()
            b.writestr(item, data)
    return dst


def test_schedules_and_inputs_outside_their_range_are_refused(reference_fmus, tmp_path):
    import zipfile

    from pyco import Schedule

    # BouncingBall: e (coefficient of restitution) is tunable with min 0.5, max 1
    with Plant(reference_fmus("BouncingBall", 2, ("cs",)), fmu_names=True) as plant:
        ok = Master(plant, [Schedule({"e": [(0.0, 0.7), (0.5, 0.9)]})]).run(RunSettings(stop_time=1.0, step=0.01))
        assert ok.ok
        bad = Master(plant, [Schedule({"e": [(0.0, 0.7), (0.5, 1.2)]})]).run(RunSettings(stop_time=1.0, step=0.01))
        assert bad.status is Status.ERROR and bad.stop_time == pytest.approx(0.5)
        assert re.match(r"at t = 0.5: block Schedule gives plant variable e .*1.2 is outside its declared "
                        r"range \[0.5, 1\]", bad.message)
        assert bad.data["time"].iloc[-1] == pytest.approx(0.5)  # the rows up to the refused value are kept
        over = Master(plant, [Schedule({"e": [(0.0, 0.7), (0.5, 1.2)]})]).run(
            RunSettings(stop_time=1.0, step=0.01, allow_out_of_range=True))
        assert over.status is not None  # the override lets it through: what the FMU makes of it is its own
    # an input with a declared max, written by a block beyond it
    dst = _feedthrough_with_input_max(reference_fmus, tmp_path)
    with Plant(dst, fmu_names=True) as plant:
        assert Master(plant, [Constant("Float64_continuous_input", 10.0)]).run(RunSettings(stop_time=0.1, step=0.05)).ok
        bad = Master(plant, [Constant("Float64_continuous_input", 11.0)]).run(RunSettings(stop_time=0.1, step=0.05))
        assert bad.status is Status.ERROR
        assert re.match(r"at t = 0: block Constant gives plant variable Float64_continuous_input.*"
                        r"outside its declared range \[, 10\]", bad.message)


@pytest.mark.parametrize("version, interface", [(3, "cs"), (2, "me"), (3, "me")])
def test_batch_equals_scalar_for_fmi3_and_model_exchange(reference_fmus, version, interface):
    with Plant(reference_fmus("BouncingBall", version), fmu_names=True, interface=interface) as plant:
        runs = [[Constant("e", 0.6 + 0.1 * k)] for k in range(3)]  # a tunable parameter written by a block
        settings = [RunSettings(stop_time=2.0, step=0.01, parameters={"g": -9.81 + k}) for k in range(3)]
        batch = BatchMaster(plant, runs).run(settings)
        for k, b in enumerate(batch):
            s = Master(plant, runs[k]).run(settings[k])
            assert b.status is s.status is Status.OK
            pd.testing.assert_frame_equal(b.data, s.data)
        assert not batch[0].data["h"].equals(batch[2].data["h"])  # e reaches the plant


@pytest.mark.slow  # starts worker processes
@pytest.mark.parametrize("model, version, interfaces", [("BouncingBall", 3, ("cs",)), ("VanDerPol", 2, ("me",))])
def test_runners_run_fmi3_and_me_only_plants(reference_fmus, model, version, interfaces):
    from pyco import ProcessRunner, RunSpec, SerialRunner, run_many

    path = reference_fmus(model, version, interfaces)
    settings = RunSettings(stop_time=1.0, step=0.01)
    ref = _fmpy(path, stop_time=1.0, output_interval=0.01,
                fmi_type="CoSimulation" if interfaces == ("cs",) else "ModelExchange",
                **({} if interfaces == ("cs",) else {"record_events": False}))
    specs = [RunSpec(str(path), [], settings, tag=k) for k in range(2)]
    with SerialRunner() as serial:
        serial_results = run_many(specs, serial, progress=False)
    with ProcessRunner(workers=2) as procs:
        proc_results = run_many(specs, procs, progress=False)
    for res in (*serial_results, *proc_results):
        assert res.ok
        for name in ref.dtype.names[1:]:
            np.testing.assert_allclose(res.data[name].to_numpy(), ref[name], rtol=1e-6, atol=1e-9)


def test_me_inputs_set_now_reach_outputs_at_once(reference_fmus):
    fmu = FMU(reference_fmus("Feedthrough", 2, ("me",)))
    inst = fmu.instantiate()
    inst.setup_experiment(0.0, None, 1.0)
    inst.enter_initialization_mode()
    inst.exit_initialization_mode()
    u, y = fmu.variables["Float64_continuous_input"], fmu.variables["Float64_continuous_output"]
    inst.set_inputs_now([u], [2.5])
    assert inst.get_values([y]) == [2.5]  # the model's equation: y = u
    with pytest.raises(ValueError, match="only continuous inputs"):
        inst.set_inputs_now([fmu.variables["Int32_input"]], [1])
    inst.free()
    fmu.close()


def test_fmi3_64_bit_integers_and_strings_pass_exactly(reference_fmus):
    # values a float would round (2**64 - 1, -(2**63 - 1)) and a string, through a block and back
    big, low = 2 ** 64 - 1, -(2 ** 63 - 1)
    with Plant(reference_fmus("Feedthrough", 3), fmu_names=True) as plant:
        blocks = [Constant("UInt64_input", big), Constant("Int64_input", low), Constant("String_input", "hi")]
        res = Master(plant, blocks).run(RunSettings(stop_time=0.1, step=0.05))
        assert res.ok and res.data["UInt64_output"].dtype == np.uint64
        assert (res.data["UInt64_output"] == big).all() and (res.data["Int64_output"] == low).all()
        assert (res.data["String_output"] == "hi").all()
        # the batch stacks block numbers as float64 arrays: exact to 2**53, beyond that refused, never rounded
        small = [Constant("UInt64_input", 2 ** 53), Constant("String_input", "hi")]
        batch = BatchMaster(plant, [small, small]).run([RunSettings(stop_time=0.1, step=0.05)] * 2)
        for r in batch:
            assert r.ok and (r.data["UInt64_output"] == 2 ** 53).all() and (r.data["String_output"] == "hi").all()
        with pytest.raises(WiringError, match="beyond 2..53 where floats skip integers") as info:
            BatchMaster(plant, [blocks, blocks]).run([RunSettings(stop_time=0.1, step=0.05)] * 2)
        # the batch made the float from the user's int: the advice is to run alone, not to pass an int
        assert "pass a Python int" not in str(info.value) and "run these runs alone, with Master" in str(info.value)


def test_cli_binary_values_in_and_out_as_hex(reference_fmus, tmp_path):
    out = tmp_path / "f.csv"
    assert main(["simulate", str(reference_fmus("Feedthrough", 3)), "--set", "Binary_input=0aff", "--stop-time", "0.1",
                 "--step", "0.05", "--output-file", str(out)]) == 0
    assert pd.read_csv(out, dtype=str)["Binary_output"].tolist() == ["0aff"] * 3  # Binary_output = Binary_input


@pytest.mark.parametrize("interface", ["cs", "me"])
def test_crosscheck_the_dfjm_both_ways(dfjm_fmu, capsys, interface):
    # pyco's own exported plant (default experiment with a tolerance, which fmpy applies)
    assert main(["crosscheck", str(dfjm_fmu), "--interface", interface, "--stop-time", "0.3", "--step", "0.001"]) == 0, \
        capsys.readouterr().out


class _Total(Block):
    """A block with a state (``x' = gain * counter``) and a time-dependent output, recorded only."""

    inputs = ("counter",)
    outputs = ("total",)
    states = ("x",)
    recorded = ("total",)

    def __init__(self, gain: float = 1.0):
        self.gain = float(gain)

    def initial_state(self):
        return [0.0]

    def _outputs(self, t, x, u):
        return (x[0] * self.gain + t,)

    def _derivatives(self, t, x, u):
        return (u[0] * self.gain,)


@pytest.mark.parametrize("step", [0.2, 0.4, 0.35])  # Stair ends at t = 9: on the grid, between grid points (twice)
def test_a_run_the_fmu_ends_is_the_same_batched(reference_fmus, step):
    """Block states take no Euler step after the last row, and the row at the FMU's end time is there."""
    from pyco.runners import RunSpec, SerialRunner

    path = reference_fmus("Stair")
    settings = RunSettings(stop_time=14.0, step=step)
    with Plant(path) as plant:
        scalar = [Master(plant, [_Total(g)]).run(settings) for g in (1.0, 2.0)]
        batch = BatchMaster(plant, [[_Total(1.0)], [_Total(2.0)]]).run([settings] * 2)
    for s in scalar:
        assert s.status is Status.TERMINATED and s.stop_time == 9.0 and s.data["time"].iloc[-1] == 9.0
        # x integrates the counter (1 + floor(t)) by Euler up to the last grid row before t = 9
        t = s.data["time"].to_numpy()[:-1]
        x = sum(step * (1 + np.floor(tk + 1e-9)) for tk in t if tk < 9.0 - 1e-9)
        assert s.block_states[0][0] / (1.0 if s is scalar[0] else 2.0) == pytest.approx(x, rel=1e-12)
    for s, b in zip(scalar, batch):
        assert b.status is Status.TERMINATED and b.stop_time == s.stop_time
        assert b.block_states == s.block_states  # no extra Euler step after the last row
        if step == 0.2:
            pd.testing.assert_frame_equal(b.data, s.data)
        else:  # the documented gap: one row short in BatchMaster itself
            pd.testing.assert_frame_equal(b.data, s.data.iloc[:-1])
    specs = [RunSpec(str(path), [_Total(g)], settings) for g in (1.0, 2.0)]
    with SerialRunner() as runner:
        for s, r in zip(scalar, runner.run(specs, progress=False)):
            assert (r.status, r.stop_time, r.block_states) == (s.status, s.stop_time, s.block_states)
            pd.testing.assert_frame_equal(r.data, s.data)


def test_a_value_an_input_cannot_take_fails_its_run_alike_on_every_path(reference_fmus, tmp_path):
    """A block's value outside an input's type or range depends on the run: status error for that run
    alone, the same in the scalar master, a lockstep batch and worker processes."""
    from pyco import Step
    from pyco.runners import ProcessRunner, RunSpec, SerialRunner

    path = _feedthrough_with_input_max(reference_fmus, tmp_path)
    settings = RunSettings(stop_time=0.1, step=0.05)
    cases = [(4.0, 1.0, 1.0, Status.OK, None),
             (2.5, 1.0, 1.0, Status.ERROR, r"at t = 0: block Constant gives plant variable Int32_input .*integer"),
             (3.0, 11.0, 11.0, Status.ERROR, r"at t = 0: block Step gives plant variable Float64_continuous_input .*\[, 10\]"),
             (1.0, 5.0, 12.0, Status.ERROR, r"at t = 0.05: block Step gives plant variable Float64_continuous_input .*12"),
             (2.0, 10.0, 10.0, Status.OK, None)]
    specs = [RunSpec(str(path), [Constant("Int32_input", n), Step("Float64_continuous_input", time=0.05, before=a,
                                                                   after=b)], settings, tag=i)
             for i, (n, a, b, _, _) in enumerate(cases)]
    with SerialRunner(batch_size=1) as runner:
        scalar = runner.run(specs, progress=False)
    assert [r.status for r in scalar] == [c[3] for c in cases]
    for r, c in zip(scalar, cases):
        if c[4]:
            assert re.match(c[4], r.message), r.message
    assert len(scalar[3].data) == 2 and scalar[3].stop_time == 0.05  # rows before the refused value kept
    with Plant(path) as plant:
        batched = BatchMaster(plant, [s.blocks for s in specs]).run([settings] * len(specs))
    with ProcessRunner(workers=1) as runner:
        processes = runner.run(specs, progress=False)
    for other in (batched, processes):
        for a, b in zip(scalar, other):
            assert (a.status, a.stop_time, a.message) == (b.status, b.stop_time, b.message), a.tag
            pd.testing.assert_frame_equal(a.data, b.data)
