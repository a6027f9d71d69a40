"""Each study script uses the pyco of its own checkout: nothing of pyco is imported before the
script puts its checkout first on ``sys.path`` (else an installed pyco of another tree would run
the study, without a word)."""

from __future__ import annotations

import ast

import pytest

from conftest import ROOT

SCRIPTS = sorted((ROOT / "studies").glob("*.py"))


@pytest.mark.parametrize("script", SCRIPTS, ids=[s.name for s in SCRIPTS])
def test_pyco_is_imported_only_after_the_checkout_is_on_the_path(script):
    tree = ast.parse(script.read_text())
    path_set = None
    for node in tree.body:
        text = ast.unparse(node)
        if path_set is None and text.startswith("sys.path.insert(0, str(ROOT"):
            path_set = node.lineno
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            names = [node.module or ""] if isinstance(node, ast.ImportFrom) else [a.name for a in node.names]
            if any(n == "pyco" or n.startswith("pyco.") for n in names):
                assert path_set is not None and node.lineno > path_set, (
                    f"{script.name}:{node.lineno} imports pyco before sys.path.insert")
