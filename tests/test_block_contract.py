"""The block contract's checks and defaults, word for word (the messages are what a user sees)."""

from __future__ import annotations

import pytest

from pyco import Block, BlockContractError, Gain


class Affine(Block):
    inputs = ("a", "b")
    outputs = ("c",)
    states = ("z", "w")

    def _outputs(self, t, x, u):
        return (t + 10 * x[0] + 100 * x[1] + 1000 * u[0] + 10000 * u[1],)

    def _derivatives(self, t, x, u):
        return (t - x[0], u[1] - u[0] * x[1])


def test_outputs_and_derivatives_see_t_x_and_u_in_order():
    blk = Affine()
    assert blk.outputs_at(1.0, [2.0, 3.0], [4.0, 5.0]) == [1 + 20 + 300 + 4000 + 50000]
    assert blk.derivatives_at(7.0, (2.0, 3.0), (4.0, 5.0)) == [5.0, 5.0 - 12.0]
    assert blk.initial_state() == [0.0, 0.0]  # the default: zeros, one per state
    assert repr(blk) == "Affine(inputs=['a', 'b'], outputs=['c'], states=['z', 'w'])"


@pytest.mark.parametrize("call, args, message", [
    ("outputs_at", ([1.0], [1.0, 2.0]), "Affine: 1 states where it declares 2 (z, w)"),
    ("outputs_at", ([1.0, 2.0], [1.0]), "Affine: 1 inputs where it declares 2 (a, b)"),
    ("derivatives_at", ([1.0], [1.0, 2.0]), "Affine: 1 states where it declares 2 (z, w)"),
    ("derivatives_at", ([1.0, 2.0], [1.0, 2.0, 3.0]), "Affine: 3 inputs where it declares 2 (a, b)"),
])
def test_wrong_counts_are_named(call, args, message):
    with pytest.raises(BlockContractError) as info:
        getattr(Affine(), call)(0.0, *args)
    assert str(info.value) == message


def test_wrong_output_counts_are_named():
    class Bad(Affine):
        def _outputs(self, t, x, u):
            return (1.0, 2.0)

        def _derivatives(self, t, x, u):
            return (1.0,)

    with pytest.raises(BlockContractError) as info:
        Bad().outputs_at(0.0, [0, 0], [0, 0])
    assert str(info.value) == "Bad: 2 outputs where it declares 1 (c)"
    with pytest.raises(BlockContractError) as info:
        Bad().derivatives_at(0.0, [0, 0], [0, 0])
    assert str(info.value) == "Bad: 1 state derivatives where it declares 2 (z, w)"


def test_a_block_without_states_has_no_derivatives_and_unimplemented_parts_say_so():
    class Source(Block):
        outputs = ("s",)

    assert Source().derivatives_at(0.0, [], []) == []
    with pytest.raises(NotImplementedError, match=r"^Source must implement _outputs\(t, x, u\)$"):
        Source().outputs_at(0.0, [], [])

    class Stateful(Block):
        outputs, states = ("s",), ("z",)

    with pytest.raises(NotImplementedError, match=r"^Stateful declares states and must implement _derivatives"):
        Stateful().derivatives_at(0.0, [0.0], [])
    assert Stateful()._constrain([3.0]) == [3.0]  # no constraint by default


def test_gain_is_k_times_its_input():
    g = Gain("theta", "u", -2.5)
    assert (g.inputs, g.outputs, g.k) == (("theta",), ("u",), -2.5)
    assert g.outputs_at(0.0, [], [0.4]) == [-1.0]


class _Later(Block):
    """One output as declared until t = 0.02, then none."""

    inputs, outputs = ("phi",), ("tau",)

    def _outputs(self, t, x, u):
        return (0.1 + 0 * u[0],) if t < 0.02 else ()


class _Long(Block):
    inputs, outputs = ("phi",), ("tau",)

    def _outputs(self, t, x, u):
        return (0.1 + 0 * u[0], 0.7)


class _ShortD(Block):
    inputs, outputs, states = ("phi",), ("tau",), ("z", "w")

    def _outputs(self, t, x, u):
        return (x[0] + x[1] + 0 * u[0],)

    def _derivatives(self, t, x, u):
        return (1.0 + 0 * u[0],)


class _LongD(Block):
    inputs, outputs, states = ("phi",), ("tau",), ("z",)

    def _outputs(self, t, x, u):
        return (x[0] + 0 * u[0],)

    def _derivatives(self, t, x, u):
        return (1.0 + 0 * u[0], 2.0)


@pytest.mark.parametrize("block, message", [
    (_Later, "_Later: 0 outputs where it declares 1 (tau)"),
    (_Long, "_Long: 2 outputs where it declares 1 (tau)"),
    (_ShortD, "_ShortD: 1 state derivatives where it declares 2 (z, w)"),
    (_LongD, "_LongD: 2 state derivatives where it declares 1 (z)"),
])
def test_the_masters_hold_every_call_to_the_declared_counts(pendulum_fmu, block, message):
    """The scalar master checked the outputs at the first step only and the batch never: a block
    whose output went missing later left tau at its last value, an extra one was dropped, a missing
    derivative left its state still, an extra one ended in an IndexError."""
    from pyco import Master, Plant, RunSettings
    from pyco.batch import BatchMaster

    settings = RunSettings(stop_time=0.1, step=0.01)
    with Plant(pendulum_fmu) as plant:
        for run in (lambda: Master(plant, [block()]).run(settings),
                    lambda: BatchMaster(plant, [[block()], [block()]]).run([settings] * 2)):
            with pytest.raises(BlockContractError) as info:
                run()
            assert str(info.value) == message
