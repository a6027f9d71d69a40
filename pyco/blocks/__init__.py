"""Python blocks for the co-simulation master: the contract and the standard signal sources."""

from .base import Block, BlockContractError
from .linear import Gain, StateFeedback
from .sources import Constant, Schedule, SineBurst, Step

__all__ = ["Block", "BlockContractError", "Constant", "Step", "SineBurst", "Schedule", "StateFeedback", "Gain"]
