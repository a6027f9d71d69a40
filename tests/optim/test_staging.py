"""pyco.optim.staging: results appear at once; only the study's own leftovers go, never through a link."""

from __future__ import annotations

import os

import pytest

from pyco.optim.staging import STAGE, check_stage, publish, published_files, stage_directory
from pyco.outputs import OutputPathError

OWN = ("a.csv", "gone.csv", "seed_*/a.csv")


def _stage(out, files):
    stage = stage_directory(out)
    for rel in files:
        (stage / rel).parent.mkdir(parents=True, exist_ok=True)
        (stage / rel).write_text(f"new {rel}")
    return stage


def test_a_run_replaces_its_files_and_removes_only_its_own_leftovers(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    publish(_stage(out, ["a.csv", "seed_2/a.csv", "seed_3/a.csv", "gone.csv"]), out, OWN)
    (out / "mine.txt").write_text("mine")
    (out / "checkpoint_a.pkl").write_text("ck")
    (out / "seed_3" / "checkpoint.pkl").write_text("ck")
    publish(_stage(out, ["a.csv"]), out, OWN)
    assert (out / "a.csv").read_text() == "new a.csv"
    assert not (out / "gone.csv").exists() and not (out / "seed_2").exists()  # emptied folder removed
    assert (out / "seed_3" / "checkpoint.pkl").exists()  # not a result: kept, and so its folder
    assert (out / "mine.txt").read_text() == "mine" and (out / "checkpoint_a.pkl").exists()
    assert not (out / STAGE).exists()


def test_nothing_is_removed_through_a_link_and_a_linked_result_is_written_through(tmp_path):
    out, keep = tmp_path / "out", tmp_path / "keep"
    out.mkdir()
    keep.mkdir()
    (keep / "a.csv").write_text("the user's")
    os.symlink(keep, out / "seed_2")  # seed_2/a.csv matches OWN, but lives elsewhere
    (tmp_path / "paper.csv").write_text("old")
    os.symlink(tmp_path / "paper.csv", out / "a.csv")
    publish(_stage(out, ["a.csv"]), out, OWN)
    assert (keep / "a.csv").read_text() == "the user's"
    assert (out / "a.csv").is_symlink() and (tmp_path / "paper.csv").read_text() == "new a.csv"


def test_a_folder_of_that_name_that_is_not_a_stage_is_refused_and_kept(tmp_path):
    out = tmp_path / "out"
    (out / STAGE).mkdir(parents=True)
    (out / STAGE / "my.txt").write_text("mine")
    with pytest.raises(OutputPathError, match="is not a pyco staging folder"):
        check_stage(out)
    with pytest.raises(OutputPathError):
        stage_directory(out)
    assert (out / STAGE / "my.txt").read_text() == "mine"


def test_an_earlier_unpublished_stage_is_cleared_and_files_are_listed_relative(tmp_path):
    out = tmp_path / "out"
    stage = stage_directory(out)
    (stage / "half.csv").write_text("from a stopped run")
    stage = stage_directory(out)
    assert published_files(stage) == []
    (stage / "d").mkdir()
    (stage / "d" / "x.csv").write_text("")
    assert published_files(stage) == ["d/x.csv"]
