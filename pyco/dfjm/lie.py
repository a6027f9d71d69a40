"""The DFJM's feedback-linearising coordinates (Section 3, with ``ERRATA.md``'s corrections).

For the plant of Eq. 9 and the output ``y = x1 + x2`` (relative degree 4), with
``A = (m g h / J_l) cos(x1 + x2)`` and ``B = (m g h / J_l) sin(x1 + x2)``::

    z1 = x1 + x2                    z2 = x3 + x4
    z3 = B - (K_s/J_l) x2           z4 = A z2 - (K_s/J_l) x4
    alpha = L_f^4 h = A B - B z2^2 - (K_s/J_l)(A + N1) x2 - (K_s/J_l) N2 x3 - (K_s/J_l) B
    beta  = L_G L_f^3 h = K_s N3 / J_l

so that ``y'''' = alpha + beta u``.  The functions take scalars or numpy arrays (a batch); ``ops``
supplies ``sin``/``cos``/``clip`` of the matching kind.  A test re-derives all of this with sympy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

__all__ = ["PLANT_PARAMETERS", "Ops", "SCALAR", "ARRAY", "ops_for", "Linearised", "linearise"]

# the plant parameter roles the controllers read
PLANT_PARAMETERS = ("m", "g", "h", "J_l", "K_s", "N1", "N2", "N3")


@dataclass(frozen=True)
class Ops:
    sin: object
    cos: object
    clip: object


def _clip_scalar(v, lo, hi):
    return lo if v < lo else hi if v > hi else v


SCALAR = Ops(math.sin, math.cos, _clip_scalar)
ARRAY = Ops(np.sin, np.cos, np.clip)


def ops_for(value) -> Ops:
    """Math functions for plain floats (fast) or numpy arrays (batched)."""
    return SCALAR if isinstance(value, float) else ARRAY


class Linearised(NamedTuple):
    z1: object
    z2: object
    z3: object
    z4: object
    alpha: object
    beta: object


def linearise(x1, x2, x3, x4, m, g, h, J_l, K_s, N1, N2, N3, ops: Ops = SCALAR) -> Linearised:
    """The coordinates z1..z4 and the terms alpha(x), beta of ``y'''' = alpha + beta u``."""
    c = m * g * h / J_l
    q = x1 + x2
    a = c * ops.cos(q)
    b = c * ops.sin(q)
    ks = K_s / J_l
    z1 = q
    z2 = x3 + x4
    z3 = b - ks * x2
    z4 = a * z2 - ks * x4
    alpha = a * b - b * z2 * z2 - ks * (a + N1) * x2 - ks * N2 * x3 - ks * b
    return Linearised(z1, z2, z3, z4, alpha, ks * N3)
