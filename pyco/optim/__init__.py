"""Optimisers and the glue between them and the master's runners."""

from .checkpoint import run_checkpointed
from .problem import ControllerProblem

__all__ = ["ControllerProblem", "run_checkpointed"]
