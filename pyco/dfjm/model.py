"""What a controller believes about the plant: its model constants, kept apart from the plant's truth.

A controller that reads the plant's true (and scheduled) m and h has exact model knowledge, so a
study that varies the plant would face no parametric uncertainty at all (``docs/dfjm.md``). The
controllers therefore take a :class:`PlantModel` (Table 1's nominal values unless told otherwise)
and read from the plant only the parameters they are explicitly told are *measured*.

The derived constants N1, N2, N3 are computed with the same expressions, in the same order of
operations, as ``modelica/DFJM.mo`` (Eqs. 10-12), so at nominal values the model's constants are
bit for bit the FMU's (a test checks it) and nominal results do not change.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Mapping

__all__ = ["PlantModel", "NOMINAL", "PRIMARY_PARAMETERS", "parse_model"]


@dataclass(frozen=True)
class PlantModel:
    """Table 1's primary parameters of the DFJM, as a controller believes them.

    Parameters
    ----------
    m, h:
        Link mass (kg) and height of its centre of mass (m).
    g:
        Gravitational acceleration (m/s2; Table 1's sign, -9.81, is the hanging link).
    eta_g, eta_m, R_m, K_g, K_t, K_m:
        Gearbox and motor efficiencies, armature resistance (Ohm), gear ratio, torque and back-EMF
        constants.
    J_l, K_s, B_eq, J_eq:
        Link inertia (kg m2), joint stiffness (N m/rad), equivalent viscous damping (N m s/rad) and
        motor-side inertia (kg m2).
    """

    m: float = 0.403
    h: float = 0.06
    g: float = -9.81
    eta_g: float = 0.9
    eta_m: float = 0.69
    R_m: float = 2.6
    K_g: float = 70.0
    K_t: float = 7.67e-3
    K_m: float = 7.67e-3
    J_l: float = 0.0035
    K_s: float = 1.2485
    B_eq: float = 0.004
    J_eq: float = 0.0026

    @property
    def N1(self) -> float:
        return -self.K_s * (self.J_eq + self.J_l) / (self.J_eq * self.J_l)

    @property
    def N2(self) -> float:
        return (self.eta_m * self.eta_g * self.K_t * self.K_m * self.K_g ** 2 + self.B_eq * self.R_m) / (self.R_m * self.J_eq)

    @property
    def N3(self) -> float:
        return self.eta_m * self.eta_g * self.K_g * self.K_t / (self.R_m * self.J_eq)

    def value(self, name: str) -> float:
        """A primary parameter or one of the derived N1, N2, N3 by name."""
        return float(getattr(self, name))

    def with_values(self, values: Mapping[str, float]) -> "PlantModel":
        """A copy with some primary parameters changed; refuses names that are not Table 1's."""
        unknown = [k for k in values if k not in PRIMARY_PARAMETERS]
        if unknown:
            raise ValueError(f"unknown model parameter(s) {', '.join(unknown)}; the model's are "
                             f"{', '.join(PRIMARY_PARAMETERS)} (N1..N3 follow from them)")
        return replace(self, **{k: float(v) for k, v in values.items()})


PRIMARY_PARAMETERS = tuple(f.name for f in fields(PlantModel))
NOMINAL = PlantModel()


def parse_model(values: Mapping[str, float] | None) -> PlantModel:
    """The nominal model with ``values`` (primary parameters by name) changed."""
    return NOMINAL.with_values(values or {})


def believed_constants(model: PlantModel, names: tuple[str, ...]) -> tuple[float, ...]:
    """The model's values of ``names`` (primary parameters or N1..N3), in that order."""
    return tuple(model.value(n) for n in names)
