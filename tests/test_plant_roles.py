"""Roles without a TOML file: every Real input, output and parameter under the FMU's own name."""

from __future__ import annotations

import math
import shutil

import fmpy

from pyco import Master, Plant, RunSettings, StateFeedback
from pyco.plant import PlantRoles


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
