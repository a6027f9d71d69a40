"""pyco linearize against the pendulum's Jacobian typed by hand (modelica/Pendulum.mo)."""

from __future__ import annotations

import json
import math
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pyco.linearize import LinearizeError, linearize

M, L, B_, G = 0.5, 0.3, 0.02, 9.81
J = M * L * L


def jacobian(phi, b=B_):
    A = np.array([[0.0, 1.0], [-M * G * L * math.cos(phi) / J, -b / J]])
    B = np.array([[0.0], [1.0 / J]])
    C = np.array([[1.0, 0.0], [0.0, 1.0], [L * math.cos(phi), 0.0]])
    return A, B, C, np.zeros((3, 1))


def test_pendulum_matrices_and_operating_point():
    m = linearize("fmus/Pendulum.fmu", parameters={"phi0": 0.7, "omega0": 0.3, "b": 0.05}, inputs={"tau": 0.2})
    A, B, C, D = jacobian(0.7, b=0.05)
    for got, want in ((m.A, A), (m.B, B), (m.C, C), (m.D, D)):
        np.testing.assert_allclose(got, want, rtol=1e-7, atol=1e-8)
    assert m.states == ("phi", "omega") and m.inputs == ("tau",) and m.outputs == ("phi", "omega", "x_tip")
    assert m.method == "central differences"
    np.testing.assert_allclose(m.dx0, [0.3, (0.2 - 0.05 * 0.3 - M * G * L * math.sin(0.7)) / J], rtol=1e-12)
    assert not m.equilibrium


def test_the_inverted_pendulum_is_an_unstable_equilibrium():
    m = linearize("fmus/Pendulum.fmu", parameters={"phi0": math.pi})
    assert m.equilibrium and not m.stable
    want = np.sort(np.linalg.eigvals(jacobian(math.pi)[0]).real)
    np.testing.assert_allclose(np.sort(m.poles.real), want, rtol=1e-7)
    assert want[0] < 0 < want[1]


def test_at_time_linearises_where_the_simulation_got_to():
    m = linearize("fmus/Pendulum.fmu", inputs={"tau": 0.3}, at_time=1.0)
    rhs = lambda t, x: [x[1], (0.3 - B_ * x[1] - M * G * L * math.sin(x[0])) / J]  # noqa: E731
    ref = solve_ivp(rhs, (0, 1.0), [0.5, 0.0], rtol=1e-11, atol=1e-12).y[:, -1]
    np.testing.assert_allclose(m.x0, ref, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(m.A, jacobian(ref[0])[0], rtol=1e-6, atol=1e-7)
    assert m.time == 1.0


def pyco(*args):
    return subprocess.run([sys.executable, "-m", "pyco", *map(str, args)], capture_output=True, text=True)


def test_cli_json_and_text(pendulum_fmu):
    out = pyco("linearize", pendulum_fmu, "--set", "phi0=3.141592653589793", "--json")
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    np.testing.assert_allclose(d["A"], jacobian(math.pi)[0], rtol=1e-7, atol=1e-8)
    assert d["equilibrium"] is True and d["stable"] is False and d["states"] == ["phi", "omega"]
    text = pyco("linearize", pendulum_fmu, "--set", "phi0=0.2")
    assert text.returncode == 0 and "equilibrium: no" in text.stdout and "poles:" in text.stdout
    assert re.search(r"der\(omega\)\s+-32\.0", text.stdout)  # -g/l cos(0.2) = -32.05


def test_a_cs_only_fmu_is_refused_with_one_line(pendulum_fmu, tmp_path):
    cs_only = tmp_path / "cs_only.fmu"
    with zipfile.ZipFile(pendulum_fmu) as src, zipfile.ZipFile(cs_only, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                data = re.sub(rb"<ModelExchange[^>]*?(/>|>.*?</ModelExchange>)", b"", data, flags=re.S)
                assert b"<ModelExchange" not in data
            dst.writestr(item, data)
    out = pyco("linearize", cs_only)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "no Model Exchange interface" in lines[0]


def test_unknown_names_are_refused(pendulum_fmu):
    with pytest.raises(LinearizeError, match="no input named 'torque'.*tau"):
        linearize(pendulum_fmu, inputs={"torque": 1.0})
    with pytest.raises(LinearizeError, match="no settable variable named 'mass'"):
        linearize(pendulum_fmu, parameters={"mass": 1.0})


def van_der_pol(reference_fmus, folder: Path, outputs: bool = True, fmi_version: int = 2) -> Path:
    """The Reference FMUs' Van der Pol (with directional derivatives), built by tests/fmus/build_reference.py.

    ``outputs=False`` demotes its outputs to locals: its directional derivatives say outputs x0
    and x1 depend on nothing (``dependencies=""``), which central differences contradict.
    """
    fmu = reference_fmus("VanDerPol", fmi_version)
    if outputs:
        return fmu
    demoted = folder / "VanDerPolNoOutputs.fmu"
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(demoted, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                xml = data.decode().replace('causality="output"', 'causality="local"')
                data = re.sub(r"<Outputs>.*?</Outputs>", "", xml, flags=re.S).encode()
            dst.writestr(item, data)
    return demoted


def van_der_pol_A(x0, x1, mu):
    return np.array([[0.0, 1.0], [-2 * mu * x0 * x1 - 1, mu * (1 - x0 * x0)]])


def test_directional_derivatives_where_the_fmu_provides_them(reference_fmus, tmp_path):
    fmu = van_der_pol(reference_fmus, tmp_path, outputs=False)
    m = linearize(fmu, parameters={"x0": 1.5, "x1": 0.5, "mu": 2.0})
    assert m.method == "directional derivatives (agreeing with central differences)"
    # the FMU's own partial derivatives: exact, where differences are good to about 1e-10
    np.testing.assert_allclose(m.A, van_der_pol_A(1.5, 0.5, 2.0), rtol=1e-15, atol=1e-15)
    diff = linearize(fmu, parameters={"x0": 1.5, "x1": 0.5, "mu": 2.0}, method="differences")
    assert diff.method == "central differences"
    np.testing.assert_allclose(diff.A, van_der_pol_A(1.5, 0.5, 2.0), rtol=1e-8, atol=1e-9)
    assert not np.array_equal(diff.A, m.A)  # two different computations


def test_directional_derivatives_that_contradict_the_fmu_are_not_used(reference_fmus, tmp_path):
    fmu = van_der_pol(reference_fmus, tmp_path)
    m = linearize(fmu, parameters={"x0": 1.5, "x1": 0.5, "mu": 2.0})
    assert m.method == ("directional derivatives (central differences instead for 2 entries where the FMU's "
                        "contradict what it evaluates, the differences the same at smaller steps: C[x0, x0] = 0 "
                        "(the FMU's) against 1 (differences, step 1.5e-06))")
    np.testing.assert_allclose(m.C, np.eye(2), atol=1e-9)  # the outputs are the states
    np.testing.assert_allclose(m.A, van_der_pol_A(1.5, 0.5, 2.0), rtol=1e-15, atol=1e-15)  # the FMU's, exact
    unchecked = linearize(fmu, parameters={"x0": 1.5, "x1": 0.5, "mu": 2.0}, method="directional")
    assert unchecked.method == "directional derivatives" and not unchecked.C.any()
    with pytest.raises(LinearizeError, match="does not provide directional derivatives"):
        linearize("fmus/Pendulum.fmu", method="directional")


def test_fmi3_model_exchange(reference_fmus):
    """FMI 3.0 ME (the Model-Exchange-only Van der Pol): its Jacobian by hand, its trajectory by scipy."""
    fmu = reference_fmus("VanDerPol", 3, ("me",))
    m = linearize(fmu, parameters={"x0": 1.5, "x1": 0.5, "mu": 2.0})
    np.testing.assert_allclose(m.A, van_der_pol_A(1.5, 0.5, 2.0), rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(m.C, np.eye(2), atol=1e-9)
    assert m.states == ("x0", "x1") and m.outputs == ("x0", "x1")
    exact = linearize(fmu, parameters={"x0": 1.5, "x1": 0.5, "mu": 2.0}, method="directional")
    np.testing.assert_allclose(exact.A, van_der_pol_A(1.5, 0.5, 2.0), rtol=1e-15, atol=1e-15)
    later = linearize(fmu, parameters={"mu": 2.0}, at_time=1.0)
    rhs = lambda t, x: [x[1], 2.0 * (1 - x[0] ** 2) * x[1] - x[0]]  # noqa: E731
    ref = solve_ivp(rhs, (0, 1.0), [2.0, 0.0], rtol=1e-11, atol=1e-12).y[:, -1]
    np.testing.assert_allclose(later.x0, ref, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(later.A, van_der_pol_A(*ref, 2.0), rtol=1e-6, atol=1e-7)


def test_linearize_makes_no_fmi_call_of_its_own():
    """ARCHITECTURE: only the FMI layer talks to fmpy and ctypes."""
    source = (Path(__file__).resolve().parents[1] / "pyco" / "linearize.py").read_text()
    assert not re.search(r"^\s*(import|from)\s+(fmpy|ctypes)", source, flags=re.M)


@pytest.mark.parametrize("when", [math.nan, math.inf])
def test_a_time_that_is_not_finite_is_refused(when):
    """nan and inf passed the only check (before the start time?), and the model was linearised at t = 0."""
    with pytest.raises(LinearizeError, match="--at-time must be finite"):
        linearize("fmus/Pendulum.fmu", at_time=when)


# in a package: the exporter's rumoca front end (the flat-model pymoca one drops nominal attributes)
SMALL = """package P
model Small
  "der(y) = -k y^3 + k u^3 / 2 at y = u = 1e-7, both declared of nominal 1e-7"
  parameter Real k = 1e12;
  input Real u(start = 1e-7, nominal = 1e-7);
  output Real y(start = 1e-7, fixed = true, nominal = 1e-7);
equation
  der(y) = -k*y^3 + k*u^3/2;
end Small;
end P;
"""


def test_the_step_follows_the_nominal_of_states_and_inputs(tmp_path):
    """A step of 1e-6 on a variable of 1e-7 differenced the cube's curvature: A was -1.03, B 0.515.

    By hand: A = -3 k y^2 = -0.03, B = 3 k u^2 / 2 = 0.015, C = 1, D = 0. der(y) = -0.5e-9 is y
    shrinking by 0.5 % of itself per second: not an equilibrium, though below 1e-8 absolute.
    """
    pytest.importorskip("rumoca")
    from pyco.export import export_fmu

    (tmp_path / "Small.mo").write_text(SMALL)
    fmu = export_fmu(tmp_path / "Small.mo", tmp_path / "Small.fmu", model="P.Small").path
    assert 'nominal="1e-07"' in zipfile.ZipFile(fmu).read("modelDescription.xml").decode()
    m = linearize(fmu)
    assert m.method == "central differences" and m.states == ("y",) and m.inputs == ("u",)
    np.testing.assert_allclose(m.A, [[-3e12 * 1e-14]], rtol=1e-8)
    np.testing.assert_allclose(m.B, [[1.5e12 * 1e-14]], rtol=1e-8)
    np.testing.assert_allclose(m.C, [[1.0]], rtol=1e-12)
    np.testing.assert_allclose(m.D, [[0.0]], atol=1e-12)
    np.testing.assert_allclose(m.dx0, [-0.5e-9], rtol=1e-12)
    assert not m.equilibrium
    out = pyco("linearize", fmu)
    assert out.returncode == 0 and "equilibrium: no" in out.stdout, out.stderr


def cubic(tmp_path, monkeypatch, fmi_version: int) -> Path:
    """The Reference FMUs' Van der Pol made ``der(x1) = -mu x0^3 - x1`` (x0 = 1e-7, mu = 1e12, no nominal
    declared) with its directional derivatives rewritten to match: -3 mu x0^2 and -1, exact."""
    if shutil.which("gcc") is None:
        pytest.skip("building the Reference FMUs needs gcc")
    sys.path.insert(0, str(Path(__file__).parent / "fmus"))
    import build_reference

    src = build_reference.SOURCES / "VanDerPol"
    root = tmp_path / "sources"
    (root / "Cubic").mkdir(parents=True)
    for sub in ("include", "src"):
        (root / sub).symlink_to(build_reference.SOURCES / sub)
    for name in ("FMI2.xml", "FMI3.xml", "config.h"):
        (root / "Cubic" / name).write_text((src / name).read_text().replace("VanDerPol", "Cubic"))
    code = (src / "model.c").read_text()
    for old, new in (
            ("M(der_x1) = M(mu) * ((1.0 - M(x0) * M(x0)) * M(x1)) - M(x0);",
             "M(der_x1) = -M(mu) * M(x0) * M(x0) * M(x0) - M(x1);"),
            ("*partialDerivative = -2 * M(x0) * M(x1) * M(mu) - 1;",
             "*partialDerivative = -3 * M(mu) * M(x0) * M(x0);"),
            ("*partialDerivative = M(mu) * (1 - M(x0) * M(x0));", "*partialDerivative = -1;")):
        assert code.count(old) == 1, old
        code = code.replace(old, new)
    (root / "Cubic" / "model.c").write_text(code)
    monkeypatch.setattr(build_reference, "SOURCES", root)
    return build_reference.build("Cubic", fmi_version, tmp_path / f"{fmi_version}.0")


@pytest.mark.parametrize("fmi_version", [2, 3])
def test_exact_directional_derivatives_win_over_differences_off_by_truncation(tmp_path, monkeypatch, fmi_version):
    """At x0 = 1e-7 (no nominal: step 1e-6) the differences give d der(x1)/dx0 = -mu (3 x0^2 + d^2) = -1.03;
    the FMU's -3 mu x0^2 = -0.03 is right. pyco kept -1.03 and said the FMU's derivatives disagree:
    now smaller steps show the differences converging on the FMU's value, which is kept. In the same
    FMU the outputs' derivatives are wrong (0 for d x0/d x0, as the Reference FMUs have them): those
    entries come from the differences, which stay at 1 as the step shrinks."""
    fmu = cubic(tmp_path, monkeypatch, fmi_version)
    m = linearize(fmu, parameters={"x0": 1e-7, "x1": 0.0, "mu": 1e12})
    np.testing.assert_allclose(m.A, [[0.0, 1.0], [-3e12 * 1e-14, -1.0]], rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose(m.C, np.eye(2), atol=1e-9)
    assert m.method == ("directional derivatives (central differences instead for 2 entries where the FMU's "
                        "contradict what it evaluates, the differences the same at smaller steps: C[x0, x0] = 0 "
                        "(the FMU's) against 1 (differences, step 1e-06); central differences at pyco's step "
                        "disagree by their truncation error and come to agree at smaller steps: A[der(x1), x0] = "
                        "-0.03 (the FMU's) against -1.03 (differences, step 1e-06))"), m.method
    # the differences alone keep their truncation error: a state needs its nominal declared
    np.testing.assert_allclose(linearize(fmu, parameters={"x0": 1e-7, "mu": 1e12}, method="differences").A[1, 0],
                               -1e12 * (3e-14 + 1e-12), rtol=1e-6)


def test_the_help_names_both_fmi_versions():
    out = pyco("linearize", "--help")
    assert out.returncode == 0 and "FMI 2.0 only" not in out.stdout
    assert "FMI 2.0 or 3.0" in " ".join(out.stdout.split())
