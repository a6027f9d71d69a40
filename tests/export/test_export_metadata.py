"""modelDescription.xml says what the Modelica source says, variable by variable.

Causality, unit, description, min, max and nominal of every variable are compared; Heat's
``type Temperature = Real(unit = "K", min = 0, nominal = 300)`` checks attributes from types.

The reference is rumoca's public model views (``Model.states``, ``.parameters``, ...), read from
the same source by its own API, plus hand-typed expectations for what those views do not show
(``final``, derivatives, start values).
"""

from __future__ import annotations

from pathlib import Path

import pytest

fmpy = pytest.importorskip("fmpy")
rumoca = pytest.importorskip("rumoca")

MODELS = Path(__file__).parent / "models"
PLANTS = Path(__file__).parents[2] / "modelica"

CASES = [
    (MODELS / "Mechanics.mo", "Mechanics.TwoMass"),
    (MODELS / "Mechanics.mo", "Mechanics.LeverMass"),
    (MODELS / "Events.mo", "Events.BouncingBall"),
    (MODELS / "Heat.mo", "Heat"),
    (MODELS / "Constructs.mo", "Constructs.RL"),
    (MODELS / "Constructs.mo", "Constructs.ArrayParams"),
    (PLANTS / "DFJM.mo", "DFJM"),
    (PLANTS / "Pendulum.mo", "Pendulum"),
]


# rumoca's `outputs` view lists algebraic outputs only: the states declared `output`, by hand
OUTPUT_STATES = {
    "Constructs.RL": {"i"},
    "Events.BouncingBall": {"h", "v"},
    "DFJM": {"theta", "alpha", "theta_dot", "alpha_dot"},
    "Pendulum": {"phi", "omega"},
}


def _scalars(info) -> list[str]:
    import itertools

    if not info.dims:
        return [info.name]
    return [f"{info.name}[{','.join(map(str, idx))}]" for idx in itertools.product(*[range(1, d + 1) for d in info.dims])]


def _expected(path: Path, model: str) -> dict[str, dict]:
    m = rumoca.Session().load(str(path), model=model)
    out: dict[str, dict] = {}
    for view, causality in (("states", None), ("algebraics", None), ("inputs", "input"), ("parameters", "parameter")):
        for info in getattr(m, view):
            for name in _scalars(info):
                out[name] = dict(causality=causality, unit=info.unit, min=info.min, max=info.max,
                                 nominal=info.nominal, description=info.description or None, view=view)
    for info in m.outputs:
        for name in _scalars(info):
            out.setdefault(name, dict(unit=info.unit, min=info.min, max=info.max, nominal=info.nominal,
                                      description=info.description or None, view="outputs"))
            out[name]["causality"] = "output"
    for name in OUTPUT_STATES.get(model, ()):
        assert out[name]["view"] == "states", name
        out[name]["causality"] = "output"
    return out


@pytest.fixture(scope="module")
def description(request, tmp_path_factory, built):
    from pyco.export import export_fmu

    path, model = request.param
    if path.parent == MODELS:  # the session's FMUs, shared with the other export tests
        fmu = built(path.name, model)
    else:
        fmu = export_fmu(path, tmp_path_factory.mktemp("md") / f"{model}.fmu", model=model).path
    return fmpy.read_model_description(str(fmu)), _expected(path, model)


@pytest.mark.parametrize("description", CASES, indirect=True, ids=[m for _, m in CASES])
def test_every_variable_has_the_attributes_of_its_declaration(description):
    md, expected = description
    exported = {v.name: v for v in md.modelVariables}
    structural = {n for n, e in expected.items() if e["view"] == "parameters" and n not in exported}
    # only Integer size parameters (evaluated into the array sizes) may be absent
    assert structural <= {"n"}, f"dropped: {structural}"
    for name, want in expected.items():
        if name in structural:
            continue
        assert name in exported, f"{name} is missing from modelDescription.xml"
        v = exported[name]
        if want["causality"] == "parameter":
            assert v.causality in ("parameter", "calculatedParameter"), name
        elif want["causality"] in ("input", "output"):
            assert v.causality == want["causality"], name
        else:
            assert v.causality == "local", name
        assert (v.unit or None) == (want["unit"] or None), f"{name}: unit {v.unit} vs {want['unit']}"
        assert (v.description or None) == want["description"], name
        for bound in ("min", "max", "nominal"):
            got = getattr(v, bound)
            assert (None if got is None else float(got)) == want[bound], f"{name}.{bound}"
    for v in md.modelVariables:  # nothing exported that the source does not have, but der()
        assert v.name in expected or v.name.startswith("der("), v.name


def test_final_start_and_bounds_by_hand(built):
    fmu = built("Constructs.mo", "Constructs.RL")
    md = {v.name: v for v in fmpy.read_model_description(str(fmu)).modelVariables}
    assert (md["tau"].causality, md["tau"].variability) == ("calculatedParameter", "fixed")  # final
    assert (md["turns"].causality, md["turns"].variability, md["turns"].unit) == ("calculatedParameter", "fixed", "1")
    assert (md["R"].causality, md["R"].variability, float(md["R"].start)) == ("parameter", "tunable", 2.0)
    assert (md["R"].unit, float(md["R"].min)) == ("Ohm", 0.0)  # unit and min from `type Resistance`
    assert (md["v"].causality, float(md["v"].start), md["v"].unit) == ("input", 3.0, "V")
    assert md["der(i)"].unit == "A/s" and md["der(i)"].derivative is md["i"]
    res = fmpy.simulate_fmu(str(fmu), stop_time=0.1, output=["tau"])
    assert res["tau"][-1] == pytest.approx(0.25, rel=1e-15)


def test_final_parameter_cannot_be_set(built):
    fmu = built("Constructs.mo", "Constructs.RL")
    with pytest.raises(Exception, match="cannot be set|tau"):
        fmpy.simulate_fmu(str(fmu), stop_time=0.1, start_values={"tau": 1.0})


def test_parameter_outside_its_range_is_refused(tmp_path):
    from pyco.export import UnsupportedModelError, export_fmu

    text = (MODELS / "Constructs.mo").read_text().replace("parameter Resistance R = 2", "parameter Resistance R = -1")
    path = tmp_path / "Constructs.mo"
    path.write_text(text)
    with pytest.raises(UnsupportedModelError, match=r"line 9: parameter R = -1 is outside its range \[0"):
        export_fmu(path, tmp_path / "RL.fmu", model="Constructs.RL")


@pytest.mark.parametrize("file, model", [("Events.mo", "Events.BouncingBall"), ("Mechanics.mo", "Mechanics.TwoMass"),
                                         ("Mechanics.mo", "Mechanics.LeverMass"), ("Heat.mo", "Heat"),
                                         ("Constructs.mo", "Constructs.RL"), ("Constructs.mo", "Constructs.ArrayParams")])
def test_fmpy_validation_finds_no_problem(built, file, model):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(built(file, model))) == []
