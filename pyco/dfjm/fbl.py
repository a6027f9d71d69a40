"""Feedback linearisation (Section 3): ``u = (v - alpha(x)) / beta`` with ``v = -sum k_i z_i`` (Eq. 37)."""

from __future__ import annotations

from typing import Sequence

from ..blocks.base import Block
from .lie import PLANT_PARAMETERS, linearise, ops_for

__all__ = ["FBLController", "STATE_ROLES"]

STATE_ROLES = ("theta", "alpha", "theta_dot", "alpha_dot")


class FBLController(Block):
    """Feedback-linearising controller of the DFJM, written against the plant's roles.

    Parameters
    ----------
    k1, k2, k3, k4:
        Gains of Eq. 37 on z1..z4 (the closed loop is ``s^4 + k4 s^3 + k3 s^2 + k2 s + k1``).
    output:
        The plant input role it drives (the armature voltage ``u``).

    Inputs: the four state roles and the plant parameters ``m g h J_l K_s N1 N2 N3`` (so a
    parameter change reaches the controller). Outputs: ``u`` (V) and ``v_cmd = beta * u`` (the
    command in y'''' units, on which the paper's f2 is computed).
    """

    def __init__(self, k1: float, k2: float, k3: float, k4: float, output: str = "u"):
        self.k = (float(k1), float(k2), float(k3), float(k4))
        self.inputs = STATE_ROLES + PLANT_PARAMETERS
        self.outputs = (output, "v_cmd")

    def _outputs(self, t, x, u):
        lin = linearise(*u, ops=ops_for(u[0]))
        k1, k2, k3, k4 = self.k
        v = -(k1 * lin.z1 + k2 * lin.z2 + k3 * lin.z3 + k4 * lin.z4)
        cmd = v - lin.alpha
        return (cmd / lin.beta, cmd)

    @property
    def gains(self) -> Sequence[float]:
        return self.k
