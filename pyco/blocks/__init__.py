"""Python blocks for the co-simulation master: the contract and the standard signal sources."""

from .base import Block, BlockContractError
from .estimator import EstimatorBlock
from .linear import Gain, StateFeedback
from .lqr import LQR
from .pid import PID
from .sources import Constant, Schedule, SineBurst, Step

__all__ = ["Block", "BlockContractError", "EstimatorBlock", "Constant", "Step", "SineBurst", "Schedule", "StateFeedback", "Gain", "PID", "LQR"]
