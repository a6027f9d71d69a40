"""Refuse Modelica constructs the exporter cannot translate, naming the construct and its line.

Two lists, one per front-end (see :mod:`.front_end`): :func:`check_supported` is the pymoca
route's (one flat, event-free model of Real variables; a file it refuses goes to rumoca), and
:func:`check_component_model` is the rumoca route's, run before anything is flattened: what
neither the flattening nor the generated FMU handles is refused rather than translated wrongly.
"""

from __future__ import annotations

from .source import tokenize

__all__ = ["UnsupportedModelError", "check_supported", "check_component_model", "OMC_HINT"]

OMC_HINT = "rewrite it, or build the FMU with OpenModelica (`make fmu-omc`)"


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
                "declarations and constants instead, or build the FMU with OpenModelica (`make fmu-omc`)"
            )
        what = _REFUSED_WORDS.get(tok.text)
        if what is not None:
            raise UnsupportedModelError(f"line {tok.line}: {what} is not supported by pyco.export; {OMC_HINT}")
        if tok.text in ("extends", "import") and i + 1 < len(tokens):
            raise UnsupportedModelError(
                f"line {tok.line}: '{tok.text} {tokens[i + 1].text}' is not supported: "
                "pyco.export translates one flat model"
            )


# Refused on the rumoca route (models from components): what neither the flattening nor the
# generated FMU handles.  Everything structural (types, connectors, extends, arrays, functions)
# is left to rumoca; so are when/reinit/pre, which the DAE reader accepts in their simple forms.
_REFUSED_IN_COMPONENTS = {
    "elsewhen": "elsewhen (write separate when-clauses)",
    "edge": "edge() (events)",
    "change": "change() (events)",
    "sample": "sample() (clocked events)",
    "initial": "initial() or an initial equation/algorithm section (write start values with fixed=true)",
    "terminal": "terminal() (events)",
    "delay": "delay() (delay differential equations)",
    "discrete": "a discrete variable",
    "String": "a String variable (only Real variables are supported)",
    "homotopy": "homotopy()",
    "external": "an external function",
    "stream": "a stream connector",
    "expandable": "an expandable connector",
    "inner": "inner/outer components",
    "outer": "inner/outer components",
    "Clock": "a clock (synchronous features)",
}


def check_component_model(source: str) -> None:
    """Refuse, with its line, what the rumoca route cannot export, before anything is flattened.

    Parameters
    ----------
    source:
        The Modelica source text of the file being exported.

    An ``algorithm`` section is accepted inside a ``function`` only; ``Integer`` only for
    parameters (array sizes, loop bounds).
    """
    tokens = tokenize(source)
    inside_annotation = 0
    depth = 0
    classes: list[str] = []  # the kind of each enclosing class definition
    in_when = 0
    for i, tok in enumerate(tokens):
        prev = tokens[i - 1].text if i else ""
        if tok.text == "when":
            in_when += -1 if prev == "end" else 1
        if tok.text == "pre" and not in_when:
            raise UnsupportedModelError(
                f"line {tok.line}: pre() outside a when-clause is not supported by pyco.export; {OMC_HINT}")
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
        if tok.text in ("model", "class", "block", "package", "type", "connector", "record", "function"):
            if prev == "end":
                if classes:
                    classes.pop()
            elif not (i + 2 < len(tokens) and tokens[i + 2].text == "="):  # short definitions have no end
                classes.append(tok.text)
            continue
        if prev == "end" and tok.text not in ("if", "for", "when", "while"):
            if classes:  # `end Name;`
                classes.pop()
            continue
        if tok.text == "Modelica" or tok.text.startswith("Modelica."):
            raise UnsupportedModelError(
                f"line {tok.line}: reference to the Modelica Standard Library ({tok.text}) is not "
                "supported: the library is not available to the exporter; write the components in "
                "your file (see docs/export.md), or build the FMU with OpenModelica (`make fmu-omc`)"
            )
        if tok.text == "algorithm" and (not classes or classes[-1] != "function"):
            raise UnsupportedModelError(
                f"line {tok.line}: an algorithm section outside a function is not supported by pyco.export; "
                f"move it into a function, or {OMC_HINT}")
        if tok.text in ("while", "break", "return") and classes and classes[-1] == "function":
            raise UnsupportedModelError(
                f"line {tok.line}: '{tok.text}' in a function is not supported by pyco.export "
                f"(assignments, if- and for-statements are); {OMC_HINT}")
        if tok.text in ("Integer", "Boolean") and prev not in ("parameter", "constant") \
                and not (classes and classes[-1] == "function"):
            raise UnsupportedModelError(
                f"line {tok.line}: an {tok.text} variable is not supported by pyco.export "
                f"(only {tok.text} parameters, evaluated at export); {OMC_HINT}")
        what = _REFUSED_IN_COMPONENTS.get(tok.text)
        if what is not None and not (tok.text == "initial" and prev == "end"):
            raise UnsupportedModelError(f"line {tok.line}: {what} is not supported by pyco.export; {OMC_HINT}")
