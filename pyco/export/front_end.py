"""Which Modelica front-end reads a file: pymoca for one flat model, rumoca for everything else.

Measured (docs/export.md): rumoca flattens every construct plant models are written with
(types, connectors with ``flow``, ``extends``, arrays, ``for``, functions) and keeps all their
attributes; pymoca 0.12 drops the ``output``/``input`` prefix of variables whose type is declared
locally (silently: an FMU without outputs), drops units from types and crashes on arrays.  On a
single flat model of built-in ``Real`` declarations both are right, and pymoca's route is what
built the committed FMUs, which must stay byte-identical: so that route is kept for exactly that
subset, and rumoca's flattening is cross-checked against it (every variable's causality, unit,
``min``, ``max``, ``nominal`` and, for states, ``initial``) so a disagreement is refused rather than
exported. A flat file that pymoca itself cannot read (an error raised inside pymoca), and one with
a state whose start is a number (settable before initialization, which only the rumoca route's
``fmu_hybrid.c`` implements), go to rumoca's route alone.
"""

from __future__ import annotations

import os
import traceback
from pathlib import Path

import casadi as ca

from .source import tokenize
from .translate import FlatModel
from .unsupported import UnsupportedModelError, check_supported

__all__ = ["choose", "translate_with"]

_CLASS_WORDS = {"model", "class", "block", "package", "type", "connector", "record", "function", "operator"}


def choose(source: str) -> str:
    """``"pymoca"`` for a file holding one flat model that the pymoca route translates, else ``"rumoca"``.

    Parameters
    ----------
    source:
        The text of the ``.mo`` file.
    """
    tokens = tokenize(source)
    classes = sum(1 for i, t in enumerate(tokens) if t.text in _CLASS_WORDS and (i == 0 or tokens[i - 1].text != "end"))
    if classes != 1 or any(t.text in ("[", "flow", "stream", "final", "each", "redeclare", "replaceable") for t in tokens):
        return "rumoca"
    try:
        check_supported(source)
    except UnsupportedModelError:
        return "rumoca"
    return "pymoca"


def _pymoca_route(path: Path, model: str | None) -> FlatModel | None:
    from .flatten import flatten
    from .translate import translate

    dae = flatten(path, model or path.stem)  # rumoca first: its errors name the problem clearly
    if any(v.kind == "algebraic" and v.fixed for v in dae.variables):
        # fixed = true on a variable that is not a state: pymoca's route would drop its start without
        # a word; the rumoca route checks it (solve.py) and refuses it unless it changes nothing
        return None
    try:
        flat = translate(path, model)
    except UnsupportedModelError:
        return None  # beyond pymoca's route (an algebraic loop, say): the rumoca route decides
    except Exception as exc:  # noqa: BLE001
        # pymoca's own limits (atan2, semiLinear, sum of an array literal are 'Unknown function' or a
        # KeyError inside pymoca): rumoca read the model above, so its route builds it, without the
        # cross-check below. An error of pyco's own translate.py is a bug of pyco's, not a limit: raised
        frames = traceback.extract_tb(exc.__traceback__)
        if frames and f"{os.sep}pymoca{os.sep}" in frames[-1].filename:
            return None
        raise
    if any(v.initial in ("exact", "approx") for v in flat.states):
        # a literal state start is settable before initialization (initial="exact"/"approx"),
        # which only fmu_hybrid.c implements; fmu.c, the pymoca route's wrapper, stays as the
        # committed FMUs ship it (their states start from parameters): the rumoca route builds it
        return None
    theirs = {v.name: v for v in dae.variables if not v.structural}
    state_names = {v.name for v in flat.states}
    for v in flat.states + flat.inputs + flat.algebraics + flat.parameters + flat.derived:
        other = theirs.get(v.name)
        mine = "output" if v.causality == "output" else ("input" if v.causality == "input" else None)
        their = None if other is None else (other.causality if other.causality in ("input", "output") else None)
        if other is None or mine != their or (v.unit or None) != (other.unit or None):
            raise UnsupportedModelError(
                f"{flat.name}: pymoca and rumoca read variable {v.name} differently "
                f"(causality {mine or 'local'} vs {their or 'local'}, unit {v.unit} vs {other and other.unit}); "
                "this is a bug in pyco.export: please report it with the model")
        differ = [f"{a} {getattr(v, a)} vs {getattr(other, a)}" for a in ("min", "max", "nominal")
                  if getattr(v, a) != getattr(other, a)]
        if v.name in state_names:
            # solve.py: a start that is a number (or absent) is "exact"/"approx", one bound to parameters "calculated"
            literal = other.start is None or ca.SX(other.start).is_constant()
            their_initial = ("exact" if other.fixed else "approx") if literal else None
            if v.initial != their_initial:
                differ.append(f"initial {v.initial or 'calculated'} vs {their_initial or 'calculated'}")
        if differ:
            raise UnsupportedModelError(
                f"{flat.name}: pymoca and rumoca read variable {v.name} differently ({', '.join(differ)}); "
                "this is a bug in pyco.export: please report it with the model")
    return flat


def translate_with(front_end: str, path: Path, model: str | None) -> FlatModel:
    """The explicit ODE of ``model`` in ``path``, read by ``front_end`` (see :func:`choose`).

    Parameters
    ----------
    front_end:
        ``"pymoca"`` or ``"rumoca"``.
    path:
        The ``.mo`` file.
    model:
        The model's name (``Package.Model`` inside a package); default: the file's stem.
    """
    if front_end == "pymoca":
        flat = _pymoca_route(path, model)
        if flat is not None:
            return flat
    from .flatten import flatten
    from .solve import solve
    from .unsupported import check_component_model

    check_component_model(path.read_text())
    dae = flatten(path, model or path.stem)
    return solve(dae, path.read_text())
