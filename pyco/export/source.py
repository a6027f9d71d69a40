"""Modelica source positions: tokens with line numbers.

pymoca's AST carries no line numbers, so the exporter scans the source text itself wherever it
has to tell the user *where* something is.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

__all__ = ["Token", "tokenize", "equation_lines"]


@dataclass(frozen=True)
class Token:
    text: str
    line: int


_TOKEN = re.compile(
    r'(?P<comment>//[^\n]*|/\*.*?\*/)|(?P<string>"(?:\\.|[^"\\])*")|(?P<name>[A-Za-z_][A-Za-z_0-9]*(?:\.[A-Za-z_][A-Za-z_0-9]*)*)'
    r"|(?P<number>\d+(?:\.\d*)?(?:[eE][+-]?\d+)?)|(?P<op>[^\s])",
    re.S,
)

def tokenize(source: str) -> list[Token]:
    """Split Modelica source into name, number, string and operator tokens with line numbers.

    Comments are dropped; strings are kept as single tokens so words inside descriptions are
    never mistaken for keywords.
    """
    tokens: list[Token] = []
    line = 1
    pos = 0
    for match in _TOKEN.finditer(source):
        line += source.count("\n", pos, match.start())
        pos = match.start()
        if match.lastgroup != "comment":
            tokens.append(Token(match.group(), line))
    return tokens


def equation_lines(source: str, model: str) -> list[int]:
    """Line numbers of the equations of ``model``'s equation sections, in source order."""
    tokens = tokenize(source)
    lines: list[int] = []
    in_model = False
    in_equations = False
    start_line: int | None = None
    depth = 0
    for i, tok in enumerate(tokens):
        prev = tokens[i - 1].text if i else ""
        if tok.text == model and prev in ("model", "class", "block"):
            in_model = True
            continue
        if not in_model:
            continue
        if tok.text == "end" and i + 1 < len(tokens) and tokens[i + 1].text == model:
            break
        if tok.text in ("(", "[", "{"):
            depth += 1
        elif tok.text in (")", "]", "}"):
            depth -= 1
        if depth:
            continue
        if tok.text == "equation":
            in_equations = True
            start_line = None
            continue
        if tok.text in ("public", "protected", "annotation") and in_equations:
            in_equations = False
            continue
        if not in_equations:
            continue
        if start_line is None:
            start_line = tok.line
        if tok.text == ";":
            lines.append(start_line)
            start_line = None
    return lines
