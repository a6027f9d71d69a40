"""A block that turns the plant's current (m, h) into controller coefficients with a fitted estimator.

The paper assumes m and h known during operation; the block reads them as plant parameter signals
(so a :class:`~pyco.blocks.Schedule` drives it) and outputs one signal per coefficient. The
estimate is recomputed only when its inputs change, which for piecewise-constant parameters is at
the schedule's change times.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from .base import Block

__all__ = ["EstimatorBlock"]


class EstimatorBlock(Block):
    """Parameters: a fitted estimator (``predict(X) -> (n, len(names))``), the coefficient names it
    predicts (its output signals), and the input signals (default ``("m", "h")``)."""

    def __init__(self, estimator, names: Sequence[str], inputs: Sequence[str] = ("m", "h")):
        self.estimator = estimator
        self.outputs = tuple(names)
        self.recorded = tuple(names)  # every estimate: a controller reads those it needs, the record keeps all
        self.inputs = tuple(inputs)
        self._key = None
        self._cache = None

    def _outputs(self, t, x, u):
        key = tuple(np.asarray(v, float).tobytes() for v in u)
        if key != self._key:
            X = np.column_stack([np.atleast_1d(np.asarray(v, float)) for v in u])
            Y = self.estimator.predict(X)
            scalar = isinstance(u[0], float)
            self._cache = [float(Y[0, j]) if scalar else Y[:, j].copy() for j in range(Y.shape[1])]
            self._key = key
        return self._cache

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_key"], state["_cache"] = None, None  # a cache is not part of what the block is
        return state
