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
