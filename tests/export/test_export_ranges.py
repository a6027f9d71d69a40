"""min, max, nominal and initial in modelDescription.xml are the same on both front-end routes.

A single flat model goes through pymoca (``front_end.choose``); the same model inside a package
goes through rumoca. Until this test the pymoca route wrote no ``min``/``max``/``nominal``, did
not refuse a parameter outside its range, and gave a state with ``start = 0.0, fixed = true``
``initial="calculated"`` (not settable), so ``pyco simulate --input q=-3`` ran on the flat FMU and
``--set level=0.5`` was refused, while the packaged FMU did the opposite.

The references are the values typed in the Modelica text below, and FMI 2.0 section 2.2.7: a
state initialized with its start value (``fixed = true``) is ``initial="exact"``; a start that is
only a guess (``fixed = false``) is ``"approx"``; both are settable before initialization. A start
bound to a parameter is ``"calculated"`` from it.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest

fmpy = pytest.importorskip("fmpy")
pytest.importorskip("pymoca")
pytest.importorskip("rumoca")

from pyco.export import UnsupportedModelError, export_fmu  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]

# the level starts from a parameter, as in the committed plants: the flat file stays on pymoca
TANK = """\
model Tank "a tank"
  constant Real two = 2;
  parameter Real A(unit = "m2", min = 1.0, max = 10, nominal = two) = 2.0 "area";
  parameter Real h0(unit = "m", min = 0) = 0.1 "initial level";
  parameter Real lo = 0 "lower bound of the level";
  parameter Real k(min = 0.1) = 0.5*A "outflow coefficient";
  input Real q(unit = "m3/s", min = 0, max = 5, nominal = 0.5) "inflow";
  output Real level(unit = "m", start = h0, fixed = true, min = lo, max = 3, nominal = 0.2) "level";
  output Real vel(unit = "m/s", min = -1) "rate";
equation
  A*der(level) = q - k*level;
  vel = der(level);
end Tank;
"""

# what the text above says, variable by variable (a bound bound to a parameter, level.min = lo,
# has no single value and is left out, on both routes)
TANK_ATTRIBUTES = {
    "level": dict(causality="output", unit="m", min=None, max=3.0, nominal=0.2, initial="calculated", start=None),
    # an input has no initial attribute in the XML; fmpy reads it as "exact", its FMI 2.0 default
    "q": dict(causality="input", unit="m3/s", min=0.0, max=5.0, nominal=0.5, initial="exact", start=0.0),
    "vel": dict(causality="output", unit="m/s", min=-1.0, max=None, nominal=None, initial="calculated", start=None),
    "A": dict(causality="parameter", unit="m2", min=1.0, max=10.0, nominal=2.0, initial="exact", start=2.0),
    "h0": dict(causality="parameter", unit="m", min=0.0, max=None, nominal=None, initial="exact", start=0.1),
    "lo": dict(causality="parameter", unit=None, min=None, max=None, nominal=None, initial="exact", start=0.0),
    "k": dict(causality="calculatedParameter", unit=None, min=0.1, max=None, nominal=None, initial="calculated",
              start=None),
    "der(level)": dict(causality="local", unit="m/s", min=None, max=None, nominal=None, initial="calculated",
                       start=None),
}

# literal start values: level is initialized with its start (exact), w starts from a guess (approx)
LITERAL = """\
model Lit
  parameter Real a = 0.5;
  input Real q(min = 0, max = 5) "inflow";
  output Real level(start = 0.25, fixed = true) "level";
  Real w(start = 1.5) "a second state";
equation
  der(level) = q - a*level;
  der(w) = -w;
end Lit;
"""


def _packaged(text: str, package: str = "P") -> str:
    return f"package {package}\n{textwrap.indent(text, '  ')}end {package};\n"


def _write(tmp_path: Path, text: str, packaged: bool) -> tuple[Path, str | None]:
    name = text.split()[1]
    if packaged:
        path = tmp_path / f"P{name}.mo"
        path.write_text(_packaged(text))
        return path, f"P.{name}"
    path = tmp_path / f"{name}.mo"
    path.write_text(text)
    return path, None


def _variables(fmu: Path) -> dict:
    return {v.name: v for v in fmpy.read_model_description(str(fmu)).modelVariables}


def _number(value):
    return None if value is None else float(value)


def _cli(*args: str) -> subprocess.CompletedProcess:
    """``python -m ...`` on this checkout's pyco (not an installed copy)."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]))
    return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True, cwd=ROOT, env=env)


@pytest.fixture(scope="module")
def tanks(tmp_path_factory):
    """The Tank FMU exported flat (pymoca's route) and in a package (rumoca's)."""
    out = tmp_path_factory.mktemp("ranges")
    fmus = {}
    for packaged in (False, True):
        path, model = _write(out, TANK, packaged)
        fmus[packaged] = export_fmu(path, out / f"{model or 'Tank'}.fmu", model=model).path
    return fmus


@pytest.mark.parametrize("packaged", [False, True], ids=["flat", "packaged"])
def test_attributes_are_those_typed_in_the_modelica_text(tanks, packaged):
    md = fmpy.read_model_description(str(tanks[packaged]))
    assert ("rumoca" if packaged else "pymoca") in md.generationTool  # both routes are exercised
    got = {v.name: v for v in md.modelVariables}
    assert set(got) == set(TANK_ATTRIBUTES)
    for name, want in TANK_ATTRIBUTES.items():
        v = got[name]
        assert (v.causality, v.unit, v.initial) == (want["causality"], want["unit"], want["initial"]), name
        for attr in ("min", "max", "nominal", "start"):
            assert _number(getattr(v, attr)) == want[attr], f"{name}.{attr}"


def test_both_routes_write_the_same_model_variables(tanks):
    def variables(fmu):
        with zipfile.ZipFile(fmu) as z:
            text = z.read("modelDescription.xml").decode()
        return text[text.index("<ModelVariables>"):]

    assert variables(tanks[False]) == variables(tanks[True])


def test_simulate_refuses_an_input_outside_its_range_on_the_flat_fmu(tanks, tmp_path):
    bad = _cli("pyco", "simulate", str(tanks[False]), "--input", "q=-3", "--output-file", str(tmp_path / "bad.csv"))
    assert bad.returncode == 2, bad.stdout + bad.stderr
    assert "q" in bad.stderr and "outside its declared range [0, 5]" in bad.stderr
    assert not (tmp_path / "bad.csv").exists()
    ok = _cli("pyco", "simulate", str(tanks[False]), "--input", "q=3", "--output-file", str(tmp_path / "ok.csv"))
    assert ok.returncode == 0, ok.stderr


@pytest.mark.parametrize("packaged", [False, True], ids=["flat", "packaged"])
@pytest.mark.parametrize("literal_start", [False, True], ids=["start-from-parameter", "literal-start"])
def test_a_parameter_outside_its_range_is_refused_at_export(tmp_path, packaged, literal_start):
    text = TANK.replace("min = 1.0, max = 10", "min = 3.0, max = 10")
    if literal_start:
        text = text.replace("start = h0", "start = 0.1")
    path, model = _write(tmp_path, text, packaged)
    with pytest.raises(UnsupportedModelError, match=r"line \d+: parameter A = 2 is outside its range \[3\.0, 10\.0\]"):
        export_fmu(path, tmp_path / "T.fmu", model=model)
    assert not (tmp_path / "T.fmu").exists()
    cli = _cli("pyco.export", str(path), *(["--model", model] if model else []), "-o", str(tmp_path / "out"))
    assert cli.returncode == 2 and "parameter A = 2 is outside its range" in cli.stderr, cli.stderr
    assert len(cli.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("packaged", [False, True], ids=["flat", "packaged"])
def test_literal_state_starts_are_exact_or_approx_and_settable(tmp_path, packaged):
    path, model = _write(tmp_path, LITERAL, packaged)
    fmu = export_fmu(path, tmp_path / "Lit.fmu", model=model).path
    md = _variables(fmu)
    assert (md["level"].initial, float(md["level"].start)) == ("exact", 0.25)  # fixed = true
    assert (md["w"].initial, float(md["w"].start)) == ("approx", 1.5)  # fixed = false: a guess
    assert (_number(md["q"].min), _number(md["q"].max)) == (0.0, 5.0)
    out = tmp_path / "set.csv"
    run = _cli("pyco", "simulate", str(fmu), "--set", "level=0.5", "--set", "w=2", "--stop-time", "0.1",
               "--output-file", str(out))
    assert run.returncode == 0, run.stderr
    res = fmpy.simulate_fmu(str(fmu), stop_time=0.0, output_interval=1.0, start_values={"level": 0.5, "w": 2.0},
                            output=["level", "w"])
    assert (res["level"][0], res["w"][0]) == (0.5, 2.0)
    bad = _cli("pyco", "simulate", str(fmu), "--input", "q=-3", "--output-file", str(tmp_path / "bad.csv"))
    assert bad.returncode == 2 and "outside its declared range" in bad.stderr, bad.stderr


def test_the_cross_check_refuses_a_bound_the_front_ends_read_differently(tmp_path, monkeypatch):
    """pymoca's route is checked against rumoca's flattening on min, max and nominal, too."""
    import dataclasses

    import pyco.export.translate as translate_module

    real = translate_module.translate

    def misread(path, model=None):
        flat = real(path, model)
        flat.inputs = [dataclasses.replace(v, max=50.0) for v in flat.inputs]
        return flat

    monkeypatch.setattr(translate_module, "translate", misread)
    path, _ = _write(tmp_path, TANK, packaged=False)
    with pytest.raises(UnsupportedModelError, match=r"pymoca and rumoca read variable q differently \(max 50\.0 vs 5\.0\)"):
        export_fmu(path, tmp_path / "T.fmu")
