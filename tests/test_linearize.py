"""pyco linearize against the pendulum's Jacobian typed by hand (modelica/Pendulum.mo)."""

from __future__ import annotations

import json
import math
import re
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
    assert m.method.startswith("central differences (the FMU's directional derivatives disagree")
    assert "C[x0, x0] = 0 against 1" in m.method
    np.testing.assert_allclose(m.C, np.eye(2), atol=1e-9)  # the outputs are the states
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
