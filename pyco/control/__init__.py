"""Controllers of the DFJM as master blocks: feedback linearisation and ARSMC-FBL."""

from .arsmc import DESIGN_VARIABLES, ONLINE_COEFFICIENTS, READINGS, ARSMCController
from .fbl import STATE_ROLES, FBLController
from .lie import PLANT_PARAMETERS, linearise

__all__ = ["FBLController", "ARSMCController", "READINGS", "DESIGN_VARIABLES", "ONLINE_COEFFICIENTS", "STATE_ROLES", "PLANT_PARAMETERS",
           "linearise"]
