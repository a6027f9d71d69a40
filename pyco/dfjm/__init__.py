"""The paper's case: the double flexible joint manipulator (DFJM) as one user of pyco.

Everything here is about that one plant and paper: its linearising (Lie) coordinates, the FBL and
ARSMC-FBL controllers, the objectives f1/f2/f3, the closed-loop scenario, the coefficient
estimators of Table 4 and their sample searches. It imports the generic toolchain; nothing in the
toolchain imports it.
"""

from .arsmc import DESIGN_VARIABLES, ONLINE_COEFFICIENTS, READINGS, ARSMCController
from .fbl import STATE_ROLES, FBLController
from .lie import PLANT_PARAMETERS, linearise
from .model import NOMINAL, PlantModel
from . import kernels as _kernels  # noqa: F401  (the controllers' lockstep kernels, pyco.lockstep)

__all__ = ["FBLController", "ARSMCController", "READINGS", "DESIGN_VARIABLES", "ONLINE_COEFFICIENTS", "STATE_ROLES",
           "PLANT_PARAMETERS", "linearise", "PlantModel", "NOMINAL"]
