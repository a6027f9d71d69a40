"""An LQR state feedback designed on a plant linearised at its operating point.

For the linearisation ``dx/dt = A dx + B du`` at ``(x0, u0)`` (:func:`pyco.linearize.linearize`)
and diagonal weights ``Q = diag(q)``, ``R = r`` on the actuated input, ``control.lqr`` gives the
gain ``K`` of ``du = -K dx``, which minimises ``int dx' Q dx + r du^2 dt`` on the linear model.

The block feeds back measured outputs, not states: with ``dy = C_m dx`` for the measured signals
(a row of C for an output, a unit row for a state), ``C_m`` must be square and invertible, and the
law is ``u = u0 - K C_m^{-1} (y - y_ref)`` with ``y_ref`` the operating point's outputs, or the
reference signal for the referenced output: a :class:`~pyco.blocks.StateFeedback` with those gains,
setpoints and offset.
"""

from __future__ import annotations

import math
from typing import Mapping, Sequence

import numpy as np

from .linear import StateFeedback

__all__ = ["LQR", "lqr_gain"]


def lqr_gain(A: np.ndarray, B: np.ndarray, q: Sequence[float], r: float) -> np.ndarray:
    """The LQR gain row ``K`` (shape ``(n,)``) for one input, by ``control.lqr``.

    Parameters
    ----------
    A, B:
        The linear model (``B`` with one column).
    q:
        Diagonal of Q, one weight per state (> 0).
    r:
        The input weight (> 0).
    """
    import control

    if not (r > 0) or not all(w > 0 for w in q):
        raise ValueError(f"LQR weights must be positive, got q = {list(q)}, r = {r}")
    K, _, _ = control.lqr(np.asarray(A, float), np.asarray(B, float).reshape(len(q), 1), np.diag(q), [[float(r)]])
    return np.asarray(K, float).reshape(-1)


class LQR(StateFeedback):
    """Parameters
    ----------
    model:
        The plant's :class:`~pyco.linearize.LinearModel`.
    measured:
        The measured signals (plant output roles), as many as the model has states.
    measured_variables:
        Their FMU variable names (outputs or states of ``model``).
    output:
        The signal written (the actuated plant input role).
    input_variable:
        Its FMU variable name (an input of ``model``).
    q:
        ``{state: weight}`` for every state of ``model``.
    r:
        Weight of the actuated input.
    references:
        ``{measured: signal}`` read as setpoints instead of the operating point.
    lower, upper:
        Actuator limits.
    """

    def __init__(self, model, measured: Sequence[str], measured_variables: Sequence[str], output: str,
                 input_variable: str, q: Mapping[str, float], r: float, references: Mapping[str, str] | None = None,
                 lower: float = -math.inf, upper: float = math.inf):
        if input_variable not in model.inputs:
            raise ValueError(f"LQR: {input_variable!r} is not an input of the linearisation ({', '.join(model.inputs)})")
        missing = [s for s in model.states if s not in q]
        if missing:
            raise ValueError(f"LQR: no weight for the states {missing}")
        j = model.inputs.index(input_variable)
        K = lqr_gain(model.A, model.B[:, j], [q[s] for s in model.states], r)
        rows, y_op = [], []
        for name in measured_variables:
            if name in model.outputs:
                i = model.outputs.index(name)
                if abs(model.D[i, j]) > 1e-12:
                    raise ValueError(f"LQR: the measured output {name!r} depends directly on the input (D != 0)")
                rows.append(model.C[i])
                y_op.append(float(model.y0[i]))
            elif name in model.states:
                i = model.states.index(name)
                rows.append(np.eye(len(model.states))[i])
                y_op.append(float(model.x0[i]))
            else:
                raise ValueError(f"LQR: {name!r} is neither an output nor a state of the linearisation")
        Cm = np.array(rows, float).reshape(len(rows), len(model.states))
        if Cm.shape[0] != Cm.shape[1] or np.linalg.matrix_rank(Cm) < Cm.shape[1]:
            raise ValueError(
                f"LQR feeds back the state, so the measured outputs must determine it: {len(rows)} measured "
                f"({', '.join(measured_variables)}) for the {len(model.states)} states {', '.join(model.states)}")
        Ky = K @ np.linalg.inv(Cm)
        super().__init__(measured, Ky.tolist(), output=output, offset=float(model.u0[j]), setpoints=y_op,
                         references=references, lower=lower, upper=upper)
