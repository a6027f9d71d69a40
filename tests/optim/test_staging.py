"""pyco.optim.staging: results appear at once; only the same study's listed leftovers go."""

from __future__ import annotations

import json

from pyco.optim.staging import STAGE, publish, published_files, stage_directory


def _stage(out, study, files):
    stage = stage_directory(out)
    for rel in files:
        (stage / rel).parent.mkdir(parents=True, exist_ok=True)
        (stage / rel).write_text(f"new {rel}")
    (stage / "manifest.json").write_text(json.dumps({"study": study, "files": sorted({*files, "manifest.json"})}))
    return stage


def test_a_run_replaces_its_files_and_removes_only_its_own_leftovers(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    publish(_stage(out, "t", ["a.csv", "seed_2/a.csv", "gone.csv"]), out)
    (out / "mine.txt").write_text("mine")
    (out / "seed_2" / "checkpoint.pkl").write_text("ck")
    publish(_stage(out, "t", ["a.csv"]), out)
    assert (out / "a.csv").read_text() == "new a.csv"
    assert not (out / "gone.csv").exists() and not (out / "seed_2" / "a.csv").exists()
    assert (out / "seed_2" / "checkpoint.pkl").exists()  # not listed: kept, and so its folder
    assert (out / "mine.txt").read_text() == "mine" and not (out / STAGE).exists()


def test_another_studys_files_and_paths_outside_are_never_removed(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (tmp_path / "outside.txt").write_text("x")
    (out / "b.csv").write_text("other study's")
    (out / "manifest.json").write_text(json.dumps({"study": "other", "files": ["b.csv"]}))
    publish(_stage(out, "t", ["a.csv"]), out)
    assert (out / "b.csv").exists()
    (out / "manifest.json").write_text(json.dumps({"study": "t", "files": ["../outside.txt", "a.csv"]}))
    publish(_stage(out, "t", ["a.csv"]), out)
    assert (tmp_path / "outside.txt").exists()


def test_an_earlier_unpublished_stage_is_cleared_and_files_are_listed_relative(tmp_path):
    out = tmp_path / "out"
    stage = stage_directory(out)
    (stage / "half.csv").write_text("from a stopped run")
    stage = stage_directory(out)
    assert published_files(stage) == []
    (stage / "d").mkdir()
    (stage / "d" / "x.csv").write_text("")
    assert published_files(stage) == ["d/x.csv"]
