"""What the exporter refuses: before any code is generated, with the line and what to do."""

from __future__ import annotations

import textwrap

import pytest

pytest.importorskip("rumoca")

from pyco.export import UnsupportedModelError, export_fmu  # noqa: E402
from pyco.export.__main__ import main  # noqa: E402

# A model from components (a local type), so the rumoca route reads it.
HEAD = """\
model M
  type Length = Real(unit = "m");
  parameter Real k = 2;
  Length x(start = 1, fixed = true);
"""


def _write(tmp_path, body: str, decl: str = "") -> object:
    path = tmp_path / "M.mo"
    path.write_text(HEAD + decl + "equation\n" + textwrap.indent(body, "  ") + "\nend M;\n")
    return path


@pytest.mark.parametrize(
    "decl, body, words, line",
    [
        ("  Real y(start = 0);\n", "der(x) = -k*x;\nwhen x < 0.5 then\n  y = 1;\nend when;",
         "only reinit() is supported", 9),
        ("", "der(x) = -k*x;\nwhen x < 0.5 and time > 0.1 then\n  reinit(x, 1);\nend when;",
         "a when-condition other than one relation", 8),
        ("", "der(x) = if x > 0.5 then -k*x else -x;\nwhen sample(0, 0.1) then\n  reinit(x, 1);\nend when;",
         "sample()", 7),
        ("  Real y;\n", "der(x) = -k*x;\ny = delay(x, 0.1);", "delay()", 8),
        ("  Real y;\n", "der(x) = -k*x;\ny = Modelica.Math.sin(x);", "Modelica Standard Library", 8),
        ("  Integer j;\n", "der(x) = -k*x;\nj = 1;", "Integer variable", 5),
        ("  Real y;\n", "der(x) = -k*x;\ny^3 + y = x;", "non-linear in y", 8),
        # a parameter without a value: was exported as 0 without a word
        ("  parameter Real p2;\n", "der(x) = -k*p2*x;", "parameter p2 has no value (it would be 0)", 5),
        ("  parameter Real p2(fixed = false);\n", "der(x) = -k*p2*x;", "parameter p2 has fixed = false", 5),
        # integer quotients with events: refused by name (was: 'internal error', IndexError, exit 1)
        ("  Real y;\n", "der(x) = -k*x;\ny = mod(x, 0.3);", "the built-in mod() (mod, rem and div)", 8),
        ("  Real y;\n", "der(x) = -k*x;\ny = rem(x, 0.3);", "the built-in rem()", 8),
        ("  Real y;\n", "der(x) = -k*x;\ny = div(x, 0.3);", "the built-in div()", 8),
        ("  Real y;\n  Real z;\n", "der(x) = -k*x;\ny*z = 1;\ny - z = x;", "non-linear algebraic loop", 9),
        ("  Real y;\n", "der(x) = -k*x;", "unbalanced model: 1 equations, 2 unknowns", None),
        # x2 = x ties two states: x2's fixed start must agree with x's
        ("  Real x2(start = 2, fixed = true);\n  Real f;\n", "der(x) = -x + f;\nder(x2) = -2*x2 - f;\nx2 = x;",
         "x2 has start = 2 with fixed = true, but the equations fix it to 1", 5),
    ],
)
def test_refused_with_line_and_what_to_do(tmp_path, decl, body, words, line):
    path = _write(tmp_path, body, decl)
    with pytest.raises(UnsupportedModelError) as err:
        export_fmu(path, tmp_path / "M.fmu")
    msg = str(err.value)
    assert words in msg
    if line is not None:
        assert f"line {line}" in msg
    assert not (tmp_path / "M.fmu").exists()


def test_event_refusals_point_to_openmodelica(tmp_path):
    path = _write(tmp_path, "der(x) = -k*x;\nwhen x < 0.5 then\n  reinit(x, 1);\nelsewhen x > 2 then\n  reinit(x, 0);\nend when;")
    with pytest.raises(UnsupportedModelError, match=r"make fmu-omc"):
        export_fmu(path, tmp_path / "M.fmu")


def test_algorithm_outside_a_function_is_refused_inside_one_accepted(tmp_path):
    path = tmp_path / "M.mo"
    path.write_text(HEAD + "  Real y;\nequation\n  der(x) = -k*x;\nalgorithm\n  y := 2*x;\nend M;\n")
    with pytest.raises(UnsupportedModelError, match="line 8: an algorithm section outside a function"):
        export_fmu(path, tmp_path / "M.fmu")


@pytest.mark.parametrize(
    "text",
    [
        "",
        "model M\n  Real x(start = 1\nequation\n  der(x) = -x;\nend M;\n",  # syntax error
        "model Other\n  Real x;\nequation\n  der(x) = -x;\nend Other;\n",  # no model M
        "model M\n  Real x;\nequation\n  der(x) = -y;\nend M;\n",  # unknown name
        "package M\nend M;\n",
        "\x00\x01binary\xff",
    ],
    ids=["empty", "syntax", "no-such-model", "unknown-name", "package", "binary"],
)
def test_cli_says_one_line_and_exits_2_for_bad_input(tmp_path, capsys, text):
    path = tmp_path / "M.mo"
    path.write_bytes(text.encode("latin-1"))
    assert main([str(path), "-o", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and "Traceback" not in err
    assert not list(tmp_path.glob("*.fmu"))


def test_only_the_given_file_is_read(tmp_path):
    """rumoca reads sibling .mo files; the exporter must not: the FMU ships only this source."""
    (tmp_path / "Other.mo").write_text("model Other\n  Real x(start = 1, fixed = true);\nequation\n  der(x) = -x;\nend Other;\n")
    (tmp_path / "Use.mo").write_text("model Use\n  type T = Real(unit = \"s\");\n  Other o;\nend Use;\n")
    with pytest.raises(UnsupportedModelError, match="Other"):
        export_fmu(tmp_path / "Use.mo", tmp_path / "Use.fmu")
    # a namesake next to the model does not break it
    (tmp_path / "M2.mo").write_text(HEAD + "equation\n  der(x) = -x;\nend M;\n")
    (tmp_path / "M.mo").write_text(HEAD + "equation\n  der(x) = -k*x;\nend M;\n")
    assert export_fmu(tmp_path / "M.mo", tmp_path / "M.fmu").path.exists()


def test_syntax_error_names_its_line(tmp_path):
    path = tmp_path / "M.mo"
    path.write_text(HEAD.replace("fixed = true);", "fixed = true") + "equation\n  der(x) = -x;\nend M;\n")
    with pytest.raises(UnsupportedModelError, match=r"line 5: unexpected `equation`"):
        export_fmu(path, tmp_path / "M.fmu")


def test_assert_is_refused_not_dropped(tmp_path):
    path = _write(tmp_path, "der(x) = -k*x;\nassert(x > 0, \"x must stay positive\");")
    with pytest.raises(UnsupportedModelError, match=r"line 7: assert\(\) is not supported"):
        export_fmu(path, tmp_path / "M.fmu")


def test_a_call_of_a_function_with_two_outputs_is_refused_by_name(tmp_path):
    """(a, b) = two(x): was 'internal error' (KeyError), exit 1."""
    path = tmp_path / "F.mo"
    path.write_text(textwrap.dedent("""\
        package F
          function two
            input Real x;
            output Real a;
            output Real b;
          algorithm
            a := 2*x;
            b := 3*x;
          end two;
          model Two
            Real x(start = 1, fixed = true);
            Real a;
            Real b;
          equation
            der(x) = -x;
            (a, b) = two(x);
          end Two;
        end F;
        """))
    with pytest.raises(UnsupportedModelError, match="line 16: a function call with several outputs is not supported"):
        export_fmu(path, tmp_path / "F.fmu", model="F.Two")
    assert not (tmp_path / "F.fmu").exists()
    # its first output alone, a = two(x), is an ordinary call and builds
    path.write_text(path.read_text().replace("    (a, b) = two(x);", "    a = two(x);\n    b = 0;"))
    assert export_fmu(path, tmp_path / "F.fmu", model="F.Two").path.exists()


def test_a_parameter_whose_start_is_written_or_typed_still_builds(tmp_path):
    """Only rumoca's made-up start (0, pointing at the declaration) counts as no value."""
    for decl in ("  parameter Real p2(start = 0);\n", "  type T = Real(start = 3);\n  parameter T p2;\n"):
        path = _write(tmp_path, "der(x) = -k*p2*x;", decl)
        assert export_fmu(path, tmp_path / "M.fmu").path.exists()


def _cli_refusal(tmp_path, capsys, name: str, text: str) -> str:
    """The CLI's one line for ``text`` (exit status 2, no FMU)."""
    path = tmp_path / f"{name}.mo"
    path.write_text(textwrap.dedent(text).lstrip())
    assert main([str(path), "-o", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and "Traceback" not in err
    assert not list(tmp_path.glob("*.fmu"))
    return err


# fixed = true on a variable that is not a state: the FMU started the state at 0, without a word
_NOT_A_STATE = {
    "Thermal": ("""
        model Thermal
          parameter Real C = 10;
          parameter Real Q = 5;
          Real T(start = 300, fixed = true);
          Real U "internal energy";
          output Real To;
        equation
          U = C*T;
          der(U) = Q;
          To = T;
        end Thermal;""", "line 4: T has start = 300 with fixed = true, but T is not a state", "U"),
    "ThermalP": ("""
        model ThermalP
          parameter Real C = 10;
          parameter Real T0 = 300;
          type Energy = Real(unit = "J");
          Real T(start = T0, fixed = true);
          Energy U;
        equation
          U = C*T;
          der(U) = 5;
        end ThermalP;""", "line 5: T has start = 300 with fixed = true, but T is not a state", "U"),
    "DerAlg": ("""
        model DerAlg
          Real x(start = 1, fixed = true);
          Real y;
          output Real xo, yo;
        equation
          y = 2*x;
          der(y) = -y;
          xo = x; yo = y;
        end DerAlg;""", "line 2: x has start = 1 with fixed = true, but x is not a state", "y"),
    "SS2": ("""
        model SS2
          Real x;
          Real y(start = 3, fixed = true, stateSelect = StateSelect.always);
        equation
          der(x) = -x;
          y = 3*x;
        end SS2;""", "line 3: y has start = 3 with fixed = true, but y is not a state", "x"),
}


@pytest.mark.parametrize("name", sorted(_NOT_A_STATE))
def test_fixed_start_of_a_variable_that_is_not_a_state_is_refused(tmp_path, capsys, name):
    text, words, state = _NOT_A_STATE[name]
    err = _cli_refusal(tmp_path, capsys, name, text)
    assert words in err
    assert f"(the equations compute it from the state {state})" in err
    assert f"give the state {state} the start value" in err


def test_fixed_start_of_a_non_state_is_kept_only_where_it_changes_nothing(tmp_path, capsys):
    """y = 2*x with x(start = p) fixed: y(start = 2*p, fixed = true) agrees for every p, and builds;
    y(start = 3) contradicts the state's start, and y(start = 2) agrees only at p = 1."""
    ok = textwrap.dedent("""\
        model Ok
          parameter Real p = 1;
          Real x(start = p, fixed = true);
          Real y(start = 2*p, fixed = true);
        equation
          der(x) = -x;
          y = 2*x;
        end Ok;
        """)
    (tmp_path / "ok").mkdir()
    (tmp_path / "ok" / "Ok.mo").write_text(ok)
    assert export_fmu(tmp_path / "ok" / "Ok.mo", tmp_path / "ok" / "Ok.fmu").path.exists()
    err = _cli_refusal(tmp_path, capsys, "Ok", ok.replace("start = 2*p", "start = 3"))
    assert "line 4: y has start = 3 with fixed = true, but y is not a state and the equations fix it to 2 " \
           "from the start values of x" in err
    err = _cli_refusal(tmp_path, capsys, "Ok", ok.replace("start = 2*p", "start = 2"))
    assert "fix it differently at other parameter values" in err


_MODEL_WITH = """
    model {name}
      parameter Real A[2,2] = [0, 1; -2, -3];
      parameter Integer n = 2;
      parameter Real B[2,3] = [1, 2, 3; 4, 5, 6];
      Real x[2](each fixed = true, start = {{1, 0}});
      output Real y;
    equation
      der(x) = -x;
      y = {expr};
    end {name};"""


@pytest.mark.parametrize(
    "expr, words",
    [
        ("sum(A^n*x)", "line 9: the matrix power A^k with an exponent that is not a literal non-negative Integer"),
        ("sum(A^(-1)*x)", "line 9: the matrix power A^k with an exponent that is not a literal non-negative Integer"),
        # rumoca's own refusal: its message named the temporary copy's path instead of the line
        ("sum(B^2)", "line 9: rumoca could not flatten M: typecheck failed: M failed in Typecheck: matrix power "
                     "base must be a square matrix, got dimensions [2, 3] (MLS §10.6.8)"),
        ("sum(x[2:2])", "line 9: a range subscript such as x[2:n] (a slice; a whole dimension x[:, 1] and single "
                        "indices are supported) is not supported"),
    ],
    ids=["integer-parameter", "negative", "not-square", "range-slice"],
)
def test_matrix_power_and_slices_beyond_what_is_read_are_refused(tmp_path, capsys, expr, words):
    err = _cli_refusal(tmp_path, capsys, "M", _MODEL_WITH.format(name="M", expr=expr))
    assert words in err
    assert "/tmp" not in err.split(": ", 2)[2]


def test_a_recursive_function_is_refused_in_one_line(tmp_path, capsys):
    """fact(n) calling fact(n - 1) was 'internal error' (RecursionError), exit 1."""
    err = _cli_refusal(tmp_path, capsys, "Fact", """
        model Fact
          function fact
            input Real n;
            output Real y;
          algorithm
            y := if n <= 1 then 1 else n*fact(n - 1);
          end fact;
          Real x(start = 1, fixed = true);
          output Real y;
        equation
          der(x) = -x;
          y = fact(3)*x;
        end Fact;""")
    assert "line 6: a recursive function (Fact.fact -> Fact.fact; pyco.export inlines functions, so a function " \
           "may not call itself) is not supported" in err


def test_an_enumeration_parameter_is_refused_by_name(tmp_path, capsys):
    """Was refused as 'pyco.export exports Real variables'."""
    err = _cli_refusal(tmp_path, capsys, "Enum", """
        model Enum
          type Mode = enumeration(off, slow, fast);
          parameter Mode mode = Mode.fast;
          Real x(start = 1, fixed = true);
        equation
          der(x) = if mode == Mode.fast then -3*x else -x;
        end Enum;""")
    assert "line 3: parameter mode has an enumeration type, which is not supported by pyco.export (only Real " \
           "variables and Integer or Boolean parameters are); use an Integer parameter instead" in err


def test_a_parse_error_keeps_rumocas_whole_message(tmp_path, capsys):
    """rumoca wraps the message over two lines; only the first was kept ('require explicit')."""
    err = _cli_refusal(tmp_path, capsys, "PE", """
        model PE
          Real x(start = 1, fixed = true);
          output Real y;
        equation
          der(x) = -x;
          y = x^2^3;
        end PE;""")
    assert "parse error: multiple exponentiation operators require explicit parentheses" in err
