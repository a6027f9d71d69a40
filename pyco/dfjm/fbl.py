"""Feedback linearisation (Section 3): ``u = (v - alpha(x)) / beta`` with ``v = -sum k_i z_i`` (Eq. 37)."""

from __future__ import annotations

from typing import Sequence

from ..blocks.base import Block
from .lie import PLANT_PARAMETERS, linearise, ops_for
from .model import NOMINAL, PlantModel, believed_constants

__all__ = ["FBLController", "STATE_ROLES", "ModelKnowledge"]

STATE_ROLES = ("theta", "alpha", "theta_dot", "alpha_dot")


class ModelKnowledge:
    """The plant constants a DFJM controller uses: its own model, except the ones it measures.

    ``model`` gives every constant of :data:`~pyco.dfjm.lie.PLANT_PARAMETERS`; each name in
    ``measured`` is instead read each step as an input signal right after the four state roles
    (the plant's parameter role of that name, or a measurement block's output): ``("m", "h")`` is
    the paper's assumption that m and h are measured.
    """

    def _init_model(self, model: PlantModel | None, measured: Sequence[str]) -> None:
        self.model = NOMINAL if model is None else model
        if not isinstance(self.model, PlantModel):
            raise TypeError(f"model must be a PlantModel, got {type(self.model).__name__}")
        bad = [n for n in measured if n not in PLANT_PARAMETERS]
        if bad:
            raise ValueError(f"cannot measure {', '.join(bad)}: a controller measures some of "
                             f"{', '.join(PLANT_PARAMETERS)}")
        self.measured = tuple(measured)
        # scratch (underscore): equal across a batch because model and measured are
        self._constants = believed_constants(self.model, PLANT_PARAMETERS)
        # a dict, not a tuple of ints: stacking turns numeric tuples into arrays
        self._measured_at = {PLANT_PARAMETERS.index(n): 4 + j for j, n in enumerate(self.measured)}

    def _believed(self, u) -> tuple:
        """The 8 constants for this step: the model's, the measured ones from ``u[4:]``."""
        if not self._measured_at:
            return self._constants
        vals = list(self._constants)
        for i, j in self._measured_at.items():
            vals[i] = u[j]
        return tuple(vals)


class FBLController(ModelKnowledge, Block):
    """Feedback-linearising controller of the DFJM, written against the plant's roles.

    Parameters
    ----------
    k1, k2, k3, k4:
        Gains of Eq. 37 on z1..z4 (the closed loop is ``s^4 + k4 s^3 + k3 s^2 + k2 s + k1``).
    output:
        The plant input role it drives (the armature voltage ``u``).
    model:
        What the controller believes about the plant (:class:`~pyco.dfjm.model.PlantModel`;
        default Table 1's nominal values), independent of the plant's true parameters.
    measured:
        Names among ``m g h J_l K_s N1 N2 N3`` read from the plant each step instead of taken
        from ``model`` (see :class:`ModelKnowledge`).

    Inputs: the four state roles, then the measured parameters. Outputs: ``u`` (V) and
    ``v_cmd = beta * u`` (the command in y'''' units, on which the paper's f2 is computed).
    """

    def __init__(self, k1: float, k2: float, k3: float, k4: float, output: str = "u",
                 model: PlantModel | None = None, measured: Sequence[str] = ()):
        self.k = (float(k1), float(k2), float(k3), float(k4))
        self._init_model(model, measured)
        self.inputs = STATE_ROLES + self.measured
        self.outputs = (output, "v_cmd")
        self.recorded = self.outputs[1:]  # the command in y'''' units and the diagnostics: read by no plant input

    def _outputs(self, t, x, u):
        lin = linearise(*u[:4], *self._believed(u), ops=ops_for(u[0]))
        k1, k2, k3, k4 = self.k
        v = -(k1 * lin.z1 + k2 * lin.z2 + k3 * lin.z3 + k4 * lin.z4)
        cmd = v - lin.alpha
        return (cmd / lin.beta, cmd)

    @property
    def gains(self) -> Sequence[float]:
        return self.k
