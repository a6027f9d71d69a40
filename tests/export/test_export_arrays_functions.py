"""Matrix power, colon subscripts, end/size(), for-loop indices and array outputs in functions.

Each model was exported wrong or not at all before: ``A^2`` squared the elements, ``X[:, 1]`` and a
loop index in a function's arithmetic failed, ``x[end]`` was refused as ``size()``. References
are independent of the exporter: the matrix exponential of the hand-typed matrix (scipy), scipy's
``solve_ivp`` on equations typed here, or closed forms.
"""

from __future__ import annotations

import textwrap

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
pytest.importorskip("rumoca")
from scipy.integrate import solve_ivp  # noqa: E402
from scipy.linalg import expm  # noqa: E402

from pyco.export import export_fmu  # noqa: E402

A = np.array([[0.0, 1.0], [-2.0, -3.0]])

MODELS = {
    "MatPow": """
        model MatPow
          parameter Real A[2,2] = [0, 1; -2, -3];
          Real x[2](each fixed = true, start = {1, 0});
          output Real y1, y2;
        equation
          der(x) = A^2*x;
          y1 = x[1]; y2 = x[2];
        end MatPow;""",
    "MatPow0": """
        model MatPow0
          parameter Real A[2,2] = [0, 1; -2, -3];
          Real x[2](each fixed = true, start = {1, 0});
          output Real y1, y2;
        equation
          der(x) = -(A^0)*x;
          y1 = x[1]; y2 = x[2];
        end MatPow0;""",
    "MatPow3": """
        model MatPow3
          parameter Real A[2,2] = [0, 1; -2, -3];
          Real x[2](each fixed = true, start = {1, 0});
          output Real y1, y2;
        equation
          der(x) = 0.1*A^3*x;
          y1 = x[1]; y2 = x[2];
        end MatPow3;""",
    "Mat2": """
        model Mat2
          parameter Real A[2,2] = [-1, 2; 0, -3];
          parameter Real B[2,3] = [1, 2, 3; 4, 5, 6];
          Real X[2,2](start = [1, 2; 3, 4], each fixed = true);
          output Real z[3];
          output Real c2;
        equation
          der(X) = A*X + 0.1*transpose(X) - identity(2)*0.5;
          z = transpose(B)*X[:, 1];
          c2 = sum(X[2, :]);
        end Mat2;""",
    "Loop": """
        model Loop
          function f
            input Real x;
            output Real y;
          algorithm
            y := 0;
            for i in 1:3 loop
              y := y + i*x;
            end for;
          end f;
          Real x(start = 1, fixed = true);
          output Real y1;
        equation
          der(x) = -x;
          y1 = f(x);
        end Loop;""",
    "ArrayOut": """
        model ArrayOut
          function sq
            input Real x;
            output Real y;
          algorithm
            y := x*x;
          end sq;
          function g
            input Real x;
            input Real k = 2*x;
            output Real y[2];
          algorithm
            y[1] := sq(x) + k;
            y[2] := -x;
            y[1] := y[1] + y[2];
          end g;
          Real x(start = 1, fixed = true);
          output Real y1, y2;
        equation
          der(x) = -x;
          {y1, y2} = g(x);
        end ArrayOut;""",
    "EndIdx": """
        model EndIdx
          Real x[3](each fixed = true, start = {1, 2, 3});
          output Real y, n;
        equation
          der(x) = -x;
          y = x[end] + 10*x[size(x, 1) - 1];
          n = size(x, 1);
        end EndIdx;""",
}


class _Built(dict):
    """``fmus[name]``: the model's FMU, exported on first use (a model that fails fails its own tests)."""

    def __init__(self, out):
        super().__init__()
        self.out = out

    def __missing__(self, name):
        mo = self.out / f"{name}.mo"
        mo.write_text(textwrap.dedent(MODELS[name]).lstrip())
        self[name] = export_fmu(mo, self.out / f"{name}.fmu").path
        return self[name]


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return _Built(tmp_path_factory.mktemp("arrays_functions"))


def _simulate(fmu, fmi_type, outputs, stop=1.0):
    return fmpy.simulate_fmu(str(fmu), stop_time=stop, output_interval=0.05, fmi_type=fmi_type, output=outputs)


FMI_TYPES = ["CoSimulation", "ModelExchange"]


@pytest.mark.parametrize("fmi_type", FMI_TYPES)
@pytest.mark.parametrize("model, matrix", [("MatPow", A @ A), ("MatPow0", -np.eye(2)),
                                           ("MatPow3", 0.1 * A @ A @ A)])
def test_matrix_power_is_the_matrix_product_not_elementwise(fmus, fmi_type, model, matrix):
    """A^2 = A*A (was A.^2), A^0 = identity (was all ones): x(t) = expm(M t) x0."""
    res = _simulate(fmus[model], fmi_type, ["y1", "y2"])
    ref = np.array([expm(matrix * t) @ np.array([1.0, 0.0]) for t in res["time"]])
    scale = np.max(np.abs(ref))  # A^2 has eigenvalues 1 and 4: x grows to about 50
    assert np.max(np.abs(res["y1"] - ref[:, 0])) < 1e-7 * scale
    assert np.max(np.abs(res["y2"] - ref[:, 1])) < 1e-7 * scale


@pytest.mark.parametrize("fmi_type", FMI_TYPES)
def test_colon_subscript_takes_the_whole_dimension(fmus, fmi_type):
    """X[:, 1] was 'internal error' (AttributeError), exit 1."""
    Am, B = np.array([[-1.0, 2.0], [0.0, -3.0]]), np.array([[1.0, 2, 3], [4, 5, 6]])

    def rhs(t, y):
        X = y.reshape(2, 2)
        return (Am @ X + 0.1 * X.T - 0.5 * np.eye(2)).ravel()

    res = _simulate(fmus["Mat2"], fmi_type, ["z[1]", "z[2]", "z[3]", "c2"])
    sol = solve_ivp(rhs, (0, 1), [1.0, 2.0, 3.0, 4.0], t_eval=res["time"], rtol=1e-12, atol=1e-12)
    X = sol.y.T.reshape(-1, 2, 2)
    z = np.einsum("ji,nj->ni", B, X[:, :, 0])
    for k in range(3):
        assert np.max(np.abs(res[f"z[{k + 1}]"] - z[:, k])) < 1e-6 * np.max(np.abs(z[:, k]))
    assert np.max(np.abs(res["c2"] - X[:, 1, :].sum(axis=1))) < 1e-6


@pytest.mark.parametrize("fmi_type", FMI_TYPES)
def test_loop_index_in_a_functions_arithmetic(fmus, fmi_type):
    """y := y + i*x for i in 1:3 is 6x (was refused as 'an expression of kind comprehension')."""
    res = _simulate(fmus["Loop"], fmi_type, ["y1"])
    assert np.max(np.abs(res["y1"] - 6 * np.exp(-res["time"]))) < 1e-7


@pytest.mark.parametrize("fmi_type", FMI_TYPES)
def test_function_with_an_array_output(fmus, fmi_type):
    """g(x) = {x^2 + 2x - x, -x}, with the default k = 2x (was refused as 'comprehension')."""
    res = _simulate(fmus["ArrayOut"], fmi_type, ["y1", "y2"])
    x = np.exp(-res["time"])
    assert np.max(np.abs(res["y1"] - (x**2 + x))) < 1e-7
    assert np.max(np.abs(res["y2"] + x)) < 1e-7


def test_end_and_size_index_the_last_elements(fmus):
    """x[end] was refused as 'the built-in size() is not supported'."""
    res = _simulate(fmus["EndIdx"], "CoSimulation", ["y", "n"])
    assert np.max(np.abs(res["y"] - (3 + 20) * np.exp(-res["time"]))) < 1e-7
    assert np.all(res["n"] == 3)
