"""Turn N blocks of the same kind into one block whose numbers are arrays of shape (N,).

The batched master evaluates one stacked block per position instead of N scalar ones, so a
population of controllers costs a handful of numpy operations per step.  Stacking is generic:
numeric attributes (and tuples of numbers) become arrays, everything else must be the same across
the batch (underscore attributes are scratch and ignored); :func:`batch_signature` says which
blocks can share a batch. What a block *is* comes from its ``__getstate__`` (what pickling keeps):
a block that clears a cache there stacks the same whether it has run before or not.
"""

from __future__ import annotations

import copy
import numbers
import pickle
from typing import Sequence

import numpy as np

from .base import Block

__all__ = ["StackError", "stack_blocks", "batch_signature"]


class StackError(ValueError):
    """The blocks differ in something that cannot become an array."""


def _numeric(v) -> bool:
    t = type(v)
    if t is float or t is int:  # the common case, without the abstract class's slower check
        return True
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def _numeric_seq(v) -> bool:
    return isinstance(v, (tuple, list)) and len(v) > 0 and all(_numeric(e) for e in v)


def batch_signature(block: Block) -> bytes:
    """What must be equal for blocks to be stacked: class, signals, and every non-numeric attribute."""
    # underscore attributes are per-run scratch (caches), not configuration
    fixed = {k: v for k, v in vars(block).items()
             if not (_numeric(v) or _numeric_seq(v) or k.startswith("_"))}
    return pickle.dumps((type(block).__module__, type(block).__qualname__, tuple(block.inputs), tuple(block.outputs),
                         tuple(block.states), sorted(fixed.items())))


def _state(block: Block) -> dict:
    # what the block is, without its scratch: the state pickling keeps (EstimatorBlock clears its
    # cache there), which is also what copy.copy gives the stacked block
    state = block.__getstate__()
    return state if isinstance(state, dict) else vars(block)


def stack_blocks(blocks: Sequence[Block]) -> Block:
    """One block computing all of ``blocks`` at once (numbers as arrays, one entry per block)."""
    first = blocks[0]
    sig = batch_signature(first)
    for b in blocks[1:]:
        if batch_signature(b) != sig:
            raise StackError(f"{type(b).__name__} differs from {type(first).__name__} in a non-numeric attribute "
                             "or its signals; run them in separate batches")
    stacked = copy.copy(first)
    states = [_state(b) for b in blocks]
    for name, value in states[0].items():
        values = [st[name] for st in states]
        if _numeric(value):
            setattr(stacked, name, np.array(values, dtype=float))
        elif _numeric_seq(value):
            setattr(stacked, name, type(value)(np.array(col, dtype=float) for col in zip(*values)))
    return stacked
