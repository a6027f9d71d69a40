"""Roles without a TOML file: every Real input, output and parameter under the FMU's own name."""

from __future__ import annotations

import math
import shutil

import fmpy
import pytest

from pyco import Master, Plant, RunSettings, StateFeedback
from pyco.plant import PlantConfigError, PlantRoles


def _by_causality(fmu, causality):
    md = fmpy.read_model_description(str(fmu))
    return [v.name for v in md.modelVariables if v.causality in causality and v.type == "Real"]


def test_an_fmu_without_a_role_file_gets_its_own_names(dfjm_fmu, tmp_path):
    shutil.copy(dfjm_fmu, tmp_path / "DFJM.fmu")  # no DFJM.toml beside it
    with Plant(tmp_path / "DFJM.fmu") as plant:
        roles = plant.roles
        assert plant.role_file is None
        # what fmpy reads from the model description, in its order
        assert list(roles.inputs) == _by_causality(dfjm_fmu, ("input",)) == ["u", "d"]
        assert list(roles.outputs) == _by_causality(dfjm_fmu, ("output",))
        assert list(roles.parameters) == _by_causality(dfjm_fmu, ("parameter", "calculatedParameter"))
        assert all(k == v for k, v in {**roles.inputs, **roles.outputs, **roles.parameters}.items())
        assert dict(roles.initial_state) == {}
        assert repr(plant) == f"Plant('DFJM', inputs=['u', 'd'], outputs={list(roles.outputs)})"
        # the FMU's names work as signals: u = -theta reads theta, the parameter theta0 is readable
        res = Master(plant, [StateFeedback(["theta"], [1.0])]).run(RunSettings(stop_time=0.01, record=["theta0", "u"]))
        assert res.ok and res.data["u"].iloc[0] == -res.data["theta0"].iloc[0] == math.pi / 180


def test_fmu_names_ignores_the_role_file(dfjm_fmu):
    with Plant(dfjm_fmu, fmu_names=True) as plant:
        assert plant.role_file is None
        assert plant.roles == PlantRoles.default_for(plant.fmu)
        assert "tip" in plant.roles.outputs and "theta0" in plant.roles.parameters
    with Plant(dfjm_fmu) as plant:  # beside its TOML: the TOML's roles
        assert plant.role_file == dfjm_fmu.with_suffix(".toml") and "theta" in plant.roles.initial_state


def _plant_dir(dfjm_fmu, tmp_path, toml: str):
    shutil.copy(dfjm_fmu, tmp_path / "DFJM.fmu")
    (tmp_path / "DFJM.toml").write_text(toml)
    return tmp_path / "DFJM.toml"


@pytest.mark.parametrize("toml, message", [
    ('[inputs\nu = "u"', "not valid TOML"),
    ('colour = "red"\n', "unknown keys ['colour']; expected fmu, description, inputs, outputs, parameters, initial_state"),
    ('[inputs]\nu = 1\n', "[inputs] must map role names to FMU variable names (strings)"),
    ('inputs = "u"\n', "[inputs] must map role names to FMU variable names (strings)"),
])
def test_malformed_role_files_say_what_is_wrong(dfjm_fmu, tmp_path, toml, message):
    path = _plant_dir(dfjm_fmu, tmp_path, toml)
    with pytest.raises(PlantConfigError) as info:
        PlantRoles.from_toml(path)
    assert str(info.value).startswith(f"{path}: ") and message in str(info.value)
    with pytest.raises(PlantConfigError):
        Plant(tmp_path / "DFJM.fmu")


def test_a_missing_role_file(tmp_path):
    with pytest.raises(PlantConfigError) as info:
        PlantRoles.from_toml(tmp_path / "none.toml")
    assert str(info.value) == f"{tmp_path / 'none.toml'}: no such file"


def test_a_role_file_names_its_fmu_and_description(dfjm_fmu, tmp_path):
    shutil.copy(dfjm_fmu, tmp_path / "plant.fmu")
    (tmp_path / "roles.toml").write_text('fmu = "plant.fmu"\ndescription = "a test"\n[inputs]\nvolts = "u"\n'
                                         '[outputs]\nangle = "theta"\n[parameters]\nmass = "m"\n'
                                         '[initial_state]\nangle = "theta0"\n')
    roles, fmu = PlantRoles.from_toml(tmp_path / "roles.toml")
    assert fmu == tmp_path / "plant.fmu" and roles.description == "a test"
    assert (dict(roles.inputs), dict(roles.outputs), dict(roles.parameters), dict(roles.initial_state)) == (
        {"volts": "u"}, {"angle": "theta"}, {"mass": "m"}, {"angle": "theta0"})
    assert roles.signals() == ["volts", "angle", "mass"]
    with Plant(tmp_path / "roles.toml") as plant:
        assert plant.role_file == tmp_path / "roles.toml"
        assert plant.variable("volts").name == "u" and plant.variable("angle").name == "theta"
        assert plant.variable("theta0").name == "theta0"  # an FMU name works too
        assert plant.is_tunable("mass") and not plant.is_tunable("angle")
        with pytest.raises(KeyError) as info:
            plant.variable("speed")
        assert str(info.value).endswith("Roles: volts, angle, mass, theta0")
        res = Master(plant, [StateFeedback(["angle"], [2.0], output="volts")]).run(
            RunSettings(stop_time=0.01, initial_state={"angle": 0.1}, parameters={"mass": 0.5}, record=["volts", "mass"]))
        assert res.data["volts"].iloc[0] == -0.2 and (res.data["mass"] == 0.5).all()


@pytest.mark.parametrize("toml, message", [
    ('[inputs]\nu = "u"\n[outputs]\nu = "theta"\n', "role 'u' appears in both [inputs] and [outputs]"),
    ('[outputs]\nx = "u"\n', "[outputs]"),
    ('[initial_state]\ntheta = "tip"\n', "[initial_state]"),
])
def test_roles_that_do_not_fit_the_fmu_are_refused(dfjm_fmu, tmp_path, toml, message):
    path = _plant_dir(dfjm_fmu, tmp_path, toml)
    with pytest.raises((PlantConfigError, KeyError)) as info:
        Plant(path)
    assert message in str(info.value) and f"(roles from {path})" in str(info.value)


def test_batch_instances_are_made_once_and_named(dfjm_fmu):
    with Plant(dfjm_fmu) as plant:
        three = plant.instances(3)
        assert len(three) == 3 and three[0] is plant.instance and len({id(i) for i in three}) == 3
        assert plant.instances(2) == three[:2] and plant.instances(3) == three  # reused, not remade
        assert [i._slave.instanceName for i in three] == ["DFJM", "DFJM#1", "DFJM#2"]
    assert plant._instance is None and plant._extra == []  # closed


def test_a_role_file_beside_the_fmu_that_names_another_fmu_is_refused(pendulum_fmu, tmp_path):
    """Pendulum.toml saying fmu = "DFJM.fmu" beside Pendulum.fmu: roles written for another FMU,
    whose shared names would be wired without a word."""
    shutil.copy(pendulum_fmu, tmp_path / "Pendulum.fmu")
    text = pendulum_fmu.with_suffix(".toml").read_text()
    assert 'fmu = "Pendulum.fmu"' in text
    (tmp_path / "Pendulum.toml").write_text(text.replace('fmu = "Pendulum.fmu"', 'fmu = "DFJM.fmu"'))
    with pytest.raises(PlantConfigError, match="its fmu = 'DFJM.fmu' names another FMU than Pendulum.fmu"):
        Plant(tmp_path / "Pendulum.fmu")
    (tmp_path / "Pendulum.toml").write_text(text)
    Plant(tmp_path / "Pendulum.fmu").close()  # its own name: fine


def test_info_lists_roles_that_do_not_fit_and_says_so(pendulum_fmu, tmp_path, capsys):
    from pyco.cli import main

    shutil.copy(pendulum_fmu, tmp_path / "Pendulum.fmu")
    text = pendulum_fmu.with_suffix(".toml").read_text()
    (tmp_path / "Pendulum.toml").write_text(text.replace('tau = "tau"', 'tau = "phi"'))
    assert main(["info", str(tmp_path / "Pendulum.fmu")]) == 2
    out, err = capsys.readouterr()
    assert "roles (Pendulum.toml):" in out and "tau=phi" in out  # still described
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pyco info: error: the roles do not fit the FMU: [inputs]")
    assert "no input variable named 'phi'" in lines[0]
