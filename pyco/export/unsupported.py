"""Refuse Modelica constructs the exporter cannot translate, naming the construct and its line.

The exporter handles flat, event-free ODE models of Real variables; everything that would need
events, discrete state, clocked or algorithmic semantics, or the Modelica Standard Library is
refused up front, before pymoca sees the file, rather than translated wrongly.
"""

from __future__ import annotations

from .source import tokenize

__all__ = ["UnsupportedModelError", "check_supported"]


class UnsupportedModelError(ValueError):
    """The Modelica model uses something the exporter does not translate."""


# keyword -> why it is refused
_REFUSED_WORDS = {
    "when": "a when-clause (events)",
    "elsewhen": "a when-clause (events)",
    "reinit": "reinit() (events)",
    "pre": "pre() (discrete state)",
    "edge": "edge() (events)",
    "change": "change() (events)",
    "sample": "sample() (clocked events)",
    "initial": "initial() or an initial equation/algorithm section (write start values with fixed=true)",
    "terminal": "terminal() (events)",
    "delay": "delay() (delay differential equations)",
    "algorithm": "an algorithm section",
    "if": "an if-expression or if-equation (events)",
    "discrete": "a discrete variable",
    "Integer": "an Integer variable (only Real variables are supported)",
    "Boolean": "a Boolean variable (only Real variables are supported)",
    "String": "a String variable (only Real variables are supported)",
    "connect": "connect() (write the flat equations)",
    "noEvent": "noEvent() (its argument would still need events to be handled)",
    "smooth": "smooth()",
    "homotopy": "homotopy()",
    "function": "a user function",
}


def check_supported(source: str) -> None:
    """Raise :class:`UnsupportedModelError` naming the first unsupported construct and its line.

    Parameters
    ----------
    source:
        The Modelica source text of the file being exported.
    """
    tokens = tokenize(source)
    inside_annotation = 0
    depth = 0
    for i, tok in enumerate(tokens):
        if tok.text in "([{":
            depth += 1
        elif tok.text in ")]}":
            depth -= 1
            if inside_annotation and depth < inside_annotation:
                inside_annotation = 0
        if inside_annotation:
            continue
        if tok.text == "annotation":
            inside_annotation = depth + 1
            continue
        if tok.text.startswith('"'):
            continue
        if tok.text == "Modelica" or tok.text.startswith("Modelica."):
            raise UnsupportedModelError(
                f"line {tok.line}: reference to the Modelica Standard Library ({tok.text}) is not "
                "supported: the library is not available to the exporter; write plain Real "
                "declarations and constants instead"
            )
        what = _REFUSED_WORDS.get(tok.text)
        if what is not None:
            raise UnsupportedModelError(f"line {tok.line}: {what} is not supported by pyco.export")
        if tok.text in ("extends", "import") and i + 1 < len(tokens):
            raise UnsupportedModelError(
                f"line {tok.line}: '{tok.text} {tokens[i + 1].text}' is not supported: "
                "pyco.export translates one flat model"
            )
