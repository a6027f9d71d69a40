"""Checkpoints continue only the study they belong to; one study per directory."""

from __future__ import annotations

import argparse
import pickle

import pytest

from pyco.optim.checkpoint import (CheckpointError, CheckpointMismatch, DirectoryLock, DirectoryLocked, identity,
                                   load_checkpoint, plant_identity, save_checkpoint)
from pyco.optim.session import positive, resume_command, study_directory


def test_a_matching_checkpoint_comes_back(tmp_path):
    ident = identity(study="s", population=12, bounds={"k": (0.0, 1.0)})
    save_checkpoint(tmp_path / "c.pkl", ident, {"x": [1, 2]})
    assert load_checkpoint(tmp_path / "c.pkl", identity(study="s", population=12, bounds={"k": [0.0, 1.0]})) == {"x": [1, 2]}
    assert load_checkpoint(tmp_path / "missing.pkl", ident) is None


def test_a_mismatch_names_every_differing_field(tmp_path):
    save_checkpoint(tmp_path / "c.pkl", identity(study="s", population=12, seed=1), "state")
    with pytest.raises(CheckpointMismatch) as err:
        load_checkpoint(tmp_path / "c.pkl", identity(study="s", population=100, seed=2))
    text = str(err.value)
    assert "population 12 there, 100 here" in text and "seed 1 there, 2 here" in text and "study" not in text


def test_the_plant_is_part_of_the_identity(tmp_path, dfjm_fmu, pendulum_fmu):
    a, b = plant_identity(dfjm_fmu), plant_identity(pendulum_fmu)
    assert a["plant_guid"] != b["plant_guid"] and a["plant_sha256"] != b["plant_sha256"]
    copy = tmp_path / "DFJM.fmu"
    copy.write_bytes(dfjm_fmu.read_bytes())
    assert plant_identity(copy)["plant_sha256"] != a["plant_sha256"]  # same FMU without its roles file


@pytest.mark.parametrize("content", [b"", b"\x80\x04garbage", pickle.dumps({"algorithm": 1, "generations_done": 2})])
def test_unreadable_or_old_checkpoints_are_refused(tmp_path, content):
    (tmp_path / "c.pkl").write_bytes(content)
    with pytest.raises(CheckpointError, match="c.pkl"):
        load_checkpoint(tmp_path / "c.pkl", identity())


class Interrupting:
    def __reduce__(self):
        raise KeyboardInterrupt


def test_an_interrupted_write_keeps_the_old_checkpoint_and_leaves_no_temporary(tmp_path):
    save_checkpoint(tmp_path / "c.pkl", identity(), "old")
    with pytest.raises(KeyboardInterrupt):
        save_checkpoint(tmp_path / "c.pkl", identity(), Interrupting())
    assert load_checkpoint(tmp_path / "c.pkl", identity()) == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.pkl"]


def test_one_study_per_directory(tmp_path):
    with DirectoryLock(tmp_path, "Table 2 study"):
        with pytest.raises(DirectoryLocked, match="another Table 2 study"):
            with DirectoryLock(tmp_path):
                pass
    with DirectoryLock(tmp_path):  # released
        pass


def test_a_fresh_study_clears_stale_checkpoints_a_resumed_one_keeps_them(tmp_path):
    (tmp_path / "checkpoint_a.pkl").write_text("old")
    with study_directory(tmp_path, "study", resume=True, checkpoints="checkpoint_*.pkl"):
        assert (tmp_path / "checkpoint_a.pkl").exists()
    with study_directory(tmp_path, "study", resume=False, checkpoints="checkpoint_*.pkl"):
        assert not (tmp_path / "checkpoint_a.pkl").exists()


def test_positive_and_resume_command():
    assert positive("3") == 3
    for bad in ("0", "-1", "x"):
        with pytest.raises(argparse.ArgumentTypeError):
            positive(bad)
    assert resume_command("studies/t.py", ["--budget", "smoke", "--stop-after", "2", "--seed=3"]) == \
        "python studies/t.py --budget smoke --seed=3 --resume"
