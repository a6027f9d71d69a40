"""What a run the FMU ended itself says, scalar and batched (the Reference FMUs' Stair, FMI 2.0)."""

from __future__ import annotations

from pyco import Plant, RunSettings, Status
from pyco.batch import BatchMaster
from pyco.master import Master


def test_the_scalar_and_batched_messages_name_the_time_and_the_call(reference_fmus):
    with Plant(reference_fmus("Stair", 2), fmu_names=True) as plant:
        scalar = Master(plant).run(RunSettings(stop_time=10.2, step=0.3))
        batch = BatchMaster(plant, [[], []]).run([RunSettings(stop_time=10.2, step=0.3)] * 2)
    assert scalar.status is Status.TERMINATED
    assert scalar.message.startswith("the FMU ended the simulation at t = 9 (fmi2DoStep returned Discard and "
                                     "fmi2Terminated)")
    for res in batch:
        assert res.status is Status.TERMINATED
        assert res.message.startswith("the FMU ended the simulation at t = 9 (fmi2DoStep)")


def test_the_message_adds_the_fmus_last_log_lines_only_when_there_are_some():
    from pyco.fmi import FMUTerminated

    assert str(FMUTerminated("fmi2DoStep", 2.5)) == "the FMU ended the simulation at t = 2.5 (fmi2DoStep)"
    assert str(FMUTerminated("fmi2DoStep", 2.5, ["a", "b", "c", "d"])) == \
        "the FMU ended the simulation at t = 2.5 (fmi2DoStep); FMU log: b | c | d"
