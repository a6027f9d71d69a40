"""The block contract: what a Python block declares, and what the master promises it.

A block is a function of time, its own continuous states and its input signals::

    y_k     = outputs(t_k, x_k, u_k)
    dx/dt   = derivatives(t_k, x_k, u_k)

The **master owns the loop**: at every communication point t_k it reads the plant, evaluates the
blocks in dependency order (so a block sees this step's outputs of the blocks it reads), writes
the plant's inputs, steps the plant over [t_k, t_k + h] with them held, and advances each block's
states by one explicit Euler step ``x_{k+1} = x_k + h * dx/dt``: the block is a sampled
controller, as on real hardware.

Values are plain floats in the scalar master and numpy arrays of shape ``(N,)`` in the batched
master, so write blocks with arithmetic and numpy functions that accept both.  ``x`` and ``u`` are
sequences in the declared order of ``states`` and ``inputs``; return sequences in the declared
order of ``outputs`` and ``states``.

Subclasses implement ``_outputs`` (and ``_derivatives`` when they have states).  A block whose
states must stay in an admissible set (a boundary-layer width kept positive, say) overrides
``_constrain(x)``; the master applies it after every Euler step.  The master
always calls ``_outputs`` and then ``_derivatives`` with the same arguments, so a block may keep
what they share from the first call for the second.  The public :meth:`Block.outputs` and
:meth:`Block.derivatives` check the contract on each call, for use outside the master's loop.
"""

from __future__ import annotations

from typing import Sequence



__all__ = ["Block", "BlockContractError"]


class BlockContractError(ValueError):
    """A block broke its declared contract (wrong number of values)."""


class Block:
    """Base class of every block.

    Class attributes (or instance attributes set in ``__init__``):

    inputs:
        Names of the signals the block reads: plant roles (outputs and parameters) or other
        blocks' outputs.
    outputs:
        Names of the signals it writes: plant input roles, tunable plant parameter roles (a
        parameter schedule), or signals for other blocks.
    states:
        Names of its continuous states, integrated by the master.
    recorded:
        Those of its outputs that are meant for the record only (diagnostics no plant input or block
        reads, such as a sliding surface). Any other output must reach a plant input, a tunable
        plant parameter or another block, or the master refuses it as a probable typo.
    sample_step:
        The communication step (s) the block's law was built for, when it has one (a PID's
        derivative divides by it); the masters refuse a run of another step instead of running a
        law scaled wrong. None (default): any step.
    """

    inputs: Sequence[str] = ()
    outputs: Sequence[str] = ()
    states: Sequence[str] = ()
    recorded: Sequence[str] = ()
    sample_step: float | None = None

    @property
    def name(self) -> str:
        return type(self).__name__

    def initial_state(self) -> Sequence[float]:
        """States at the start of a run; default: zeros."""
        return [0.0] * len(self.states)

    # -- the contract, checked -------------------------------------------------------------------

    def outputs_at(self, t, x, u) -> list:
        """Outputs for time ``t``, states ``x`` and inputs ``u``, checked against the declaration."""
        x, u = self._check("states", x, self.states), self._check("inputs", u, self.inputs)
        return self._check("outputs", self._outputs(t, x, u), self.outputs)

    def derivatives_at(self, t, x, u) -> list:
        """State derivatives, checked against the declaration."""
        x, u = self._check("states", x, self.states), self._check("inputs", u, self.inputs)
        if not self.states:
            return []
        return self._check("state derivatives", self._derivatives(t, x, u), self.states)

    def _check(self, what: str, values, names: Sequence[str]) -> list:
        values = list(values)
        if len(values) != len(names):
            raise BlockContractError(
                f"{self.name}: {len(values)} {what} where it declares {len(names)} ({', '.join(names) or 'none'})"
            )
        return values

    # -- what subclasses implement ---------------------------------------------------------------

    def _outputs(self, t, x, u) -> Sequence:
        raise NotImplementedError(f"{self.name} must implement _outputs(t, x, u)")

    def _derivatives(self, t, x, u) -> Sequence:
        raise NotImplementedError(f"{self.name} declares states and must implement _derivatives(t, x, u)")

    def _constrain(self, x: list) -> list:
        """Project states onto their admissible set after each step (default: no constraint)."""
        return x

    def __repr__(self) -> str:
        return f"{self.name}(inputs={list(self.inputs)}, outputs={list(self.outputs)}, states={list(self.states)})"


