"""The Modelica -> FMU exporter: reproducible builds, and clear refusals of what it cannot translate."""

from __future__ import annotations

import textwrap
import zipfile

import pytest

pytest.importorskip("pymoca")
pytest.importorskip("casadi")
pytest.importorskip("rumoca")

from pyco.export import UnsupportedModelError, export_fmu  # noqa: E402

from conftest import FMUS, MODELICA  # noqa: E402


@pytest.mark.parametrize("mo", sorted(MODELICA.glob("*.mo")), ids=lambda p: p.name)
def test_committed_fmu_is_what_the_sources_build(mo, tmp_path):
    """`make fmu` reproduces the committed FMU byte for byte (so the FMU is not stale)."""
    built = export_fmu(mo, tmp_path / f"{mo.stem}.fmu")
    committed = FMUS / f"{mo.stem}.fmu"
    assert committed.exists(), f"{committed} is missing: run `make fmu` and commit it"
    with zipfile.ZipFile(committed) as a, zipfile.ZipFile(built.path) as b:
        assert sorted(a.namelist()) == sorted(b.namelist())
        for name in a.namelist():
            assert a.read(name) == b.read(name), f"{name} differs: run `make fmu` and commit the result"
    assert committed.read_bytes() == built.path.read_bytes()


def test_fmu_carries_sources_and_guid_in_binary(tmp_path):
    built = export_fmu(MODELICA / "Pendulum.mo", tmp_path / "P.fmu")
    with zipfile.ZipFile(built.path) as z:
        names = set(z.namelist())
        assert {"sources/fmu.c", "sources/model_functions.c", "sources/model.h", "sources/Pendulum.mo",
                "binaries/linux64/Pendulum.so", "modelDescription.xml"} <= names
        assert built.guid.encode() in z.read("binaries/linux64/Pendulum.so")
        assert built.guid in z.read("modelDescription.xml").decode()


def test_fmu_compiles_from_its_sources(tmp_path):
    """A platform without a binary can rebuild one from sources/ with fmpy's standard build tool."""
    import shutil

    import fmpy
    from fmpy.build import build_platform_binary

    if shutil.which("cmake") is None:
        pytest.skip("fmpy builds platform binaries with cmake, which is not installed")
    built = export_fmu(MODELICA / "Pendulum.mo", tmp_path / "P.fmu")
    unzipped = tmp_path / "P"
    fmpy.extract(str(built.path), unzipdir=str(unzipped))
    shutil.rmtree(unzipped / "binaries")
    (tmp_path / "build").mkdir()
    build_platform_binary(unzipped, build_dir=tmp_path / "build")
    assert (unzipped / "binaries" / "linux64" / "Pendulum.so").exists()
    res = fmpy.simulate_fmu(str(unzipped), stop_time=1.0, output_interval=0.1)
    ref = fmpy.simulate_fmu(str(built.path), stop_time=1.0, output_interval=0.1)
    assert abs(res["phi"][-1] - ref["phi"][-1]) < 1e-12


MODEL = """\
model M
  parameter Real k = 2;
  Real x(start = 1, fixed = true);
  Real y;
equation
{body}
end M;
"""


def _model(tmp_path, body: str, decl: str = ""):
    text = MODEL.format(body=textwrap.indent(body, "  "))
    if decl:
        text = text.replace("  Real y;\n", "  Real y;\n" + decl)
    path = tmp_path / "M.mo"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "body, decl, construct, line",
    [
        ("der(x) = -k*x;\nwhen x < 0.5 then\n  reinit(x, 1);\nelsewhen x > 2 then\n  reinit(x, 0);\nend when;\ny = x;",
         "", "elsewhen", 9),
        ("der(x) = -k*x;\ny = if sample(0, 0.1) then 1 else 0;", "", "sample()", 7),
        ("der(x) = -k*x;\ny = pre(x);", "", "pre() outside a when-clause", 7),
        ("der(x) = -k*x;\ny = Modelica.Math.sin(x);", "", "Modelica Standard Library", 7),
        ("der(x) = -k*x;\ny = x;", "  Integer n = 1;\n", "Integer variable", 5),
        ("der(x) = -k*x;\ny = delay(x, 0.1);", "", "delay()", 7),
    ],
)
def test_refused_constructs_name_themselves_and_their_line(tmp_path, body, decl, construct, line):
    with pytest.raises(UnsupportedModelError) as err:
        export_fmu(_model(tmp_path, body, decl), tmp_path / "M.fmu")
    assert construct in str(err.value)
    assert f"line {line}" in str(err.value)
    assert not (tmp_path / "M.fmu").exists()


def test_algebraic_loop_is_refused_with_its_equations(tmp_path):
    path = _model(tmp_path, "der(x) = -k*x + y;\ny = z - x;\nz = y + 2*x;", "  Real z;\n")
    with pytest.raises(UnsupportedModelError) as err:
        export_fmu(path, tmp_path / "M.fmu")
    msg = str(err.value)
    assert "algebraic loop" in msg and "line 8" in msg and "line 9" in msg and "y" in msg and "z" in msg


def test_nonlinear_dependence_on_derivative_is_refused(tmp_path):
    path = _model(tmp_path, "der(x)*der(x) = k*x;\ny = x;")
    with pytest.raises(UnsupportedModelError) as err:
        export_fmu(path, tmp_path / "M.fmu")
    assert "non-linear in der(x)" in str(err.value) and "line 6" in str(err.value)


def test_initial_equation_is_refused(tmp_path):
    path = _model(tmp_path, "der(x) = -k*x;\ny = x;")
    path.write_text(path.read_text().replace("equation", "initial equation\n  x = 2;\nequation", 1))
    with pytest.raises(UnsupportedModelError, match="line 5.*initial"):
        export_fmu(path, tmp_path / "M.fmu")


def test_linear_implicit_equations_are_solved(tmp_path):
    """Derivatives that appear linearly with a coefficient (J*der(w) = ...) are fine."""
    import fmpy

    path = _model(tmp_path, "k*der(x) = -x;\ny = 2*x;")
    built = export_fmu(path, tmp_path / "M.fmu")
    res = fmpy.simulate_fmu(str(built.path), stop_time=1.0, output_interval=0.5, output=["x", "y"])
    assert res["x"][-1] == pytest.approx(pytest.importorskip("math").exp(-0.5), rel=1e-9)
