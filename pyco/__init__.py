"""pyco: co-simulation of FMI 2.0 / 3.0 plant FMUs (Co-Simulation or Model Exchange) with Python blocks, and controller tuning studies.

The public API, re-exported::

    from pyco import Plant, Master, RunSettings, run_many, RunSpec, BatchMaster
"""

from .blocks import LQR, PID, Block, BlockContractError, Constant, Gain, Schedule, SineBurst, StateFeedback, Step
from .fmi import FMUError, FMUFormatError, FMUTerminated, UnknownVariableError
from .variables import VariableValueError
from .master import AlgebraicLoopError, Master, RunSettings, SettingsError, WiringError
from .plant import Plant, PlantConfigError, PlantRoles
from .result import Result, Status, plot_results
from .batch import BatchMaster  # noqa: E402  (after the master it builds on)
from .runners import ProcessRunner, RunSpec, SerialRunner, run_many  # noqa: E402

__all__ = [
    "Block", "BlockContractError", "Constant", "Gain", "Schedule", "SineBurst", "StateFeedback", "Step", "PID", "LQR",
    "FMUError", "FMUFormatError", "FMUTerminated", "UnknownVariableError", "VariableValueError",
    "AlgebraicLoopError", "Master", "RunSettings", "SettingsError", "WiringError",
    "Plant", "PlantConfigError", "PlantRoles",
    "Result", "Status", "plot_results",
    "BatchMaster", "RunSpec", "SerialRunner", "ProcessRunner", "run_many",
]
