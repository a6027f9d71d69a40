"""pyco.optim.checkpoint: checkpoints continue only the study they belong to (one study per directory),
and checkpointed pymoo runs give the same result as pymoo's own ``minimize``, interrupted or not."""

from __future__ import annotations

import argparse
import fcntl
import os
import pathlib
import pickle
import stat

import numpy as np
import pytest
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.core.problem import Problem
from pymoo.optimize import minimize

from pyco.optim import run_checkpointed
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
    assert "(population 12 there, 100 here; seed 1 there, 2 here)" in text and "study" not in text


def test_the_plant_is_part_of_the_identity(tmp_path, dfjm_fmu, pendulum_fmu):
    a, b = plant_identity(dfjm_fmu), plant_identity(pendulum_fmu)
    assert a["plant_guid"] != b["plant_guid"] and a["plant_sha256"] != b["plant_sha256"]
    copy = tmp_path / "DFJM.fmu"
    copy.write_bytes(dfjm_fmu.read_bytes())
    assert plant_identity(copy)["plant_sha256"] != a["plant_sha256"]  # same FMU without its roles file


@pytest.mark.parametrize("content", [b"", b"\x80\x04garbage", pickle.dumps({"algorithm": 1, "generations_done": 2}),
                                     pickle.dumps({"format": "another", "identity": {}, "state": 1}),
                                     pickle.dumps(["identity"])])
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


def test_the_refusal_names_the_holder_exactly(tmp_path):
    # the holder's pid and name come from the lock file it wrote; a missing directory is created
    where = tmp_path / "a" / "b"
    with DirectoryLock(where, "Table 2 study"):
        with pytest.raises(DirectoryLocked) as err:
            with DirectoryLock(where):
                pass
    assert str(err.value) == (f"another Table 2 study (pid {os.getpid()}) is writing to {where}: wait for it to "
                              "finish or choose another output directory")


def test_the_lock_file_holds_only_the_holders_pid_and_name(tmp_path):
    with DirectoryLock(tmp_path / "fresh"):  # the lock creates its file: readable by all, written by us
        assert stat.S_IMODE((tmp_path / "fresh" / ".pyco.lock").stat().st_mode) == 0o644 & ~_umask()
    lock = tmp_path / ".pyco.lock"
    lock.write_text("99999999 an older and much longer holder's line\n")  # left by a study that ended
    with DirectoryLock(tmp_path):  # the default name
        assert lock.read_text() == f"{os.getpid()} study\n"


def test_a_holder_that_wrote_nothing_is_named_generically(tmp_path):
    # another process holding the flock before writing its line: pid and name unknown
    fd = os.open(tmp_path / ".pyco.lock", os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        with pytest.raises(DirectoryLocked) as err:
            with DirectoryLock(tmp_path):
                pass
    finally:
        os.close(fd)
    assert str(err.value).startswith("another study (pid unknown) is writing to ")


def test_leaving_a_lock_twice_or_unentered_is_harmless(tmp_path):
    lock = DirectoryLock(tmp_path)
    lock.__exit__(None, None, None)  # never entered
    with lock:
        pass
    lock.__exit__(None, None, None)  # already left
    with DirectoryLock(tmp_path):  # and the directory is free again
        pass


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_a_mismatch_shortens_long_values_to_60_characters(tmp_path):
    # json.dumps adds the quotes: 82, exactly 60 and 61 characters
    long_theirs, exact, one_over = "x" * 80, "y" * 58, "w" * 59
    save_checkpoint(tmp_path / "c.pkl", identity(a=long_theirs, b=exact, c=one_over), "state")
    with pytest.raises(CheckpointMismatch) as err:
        load_checkpoint(tmp_path / "c.pkl", identity(a="short", b="z", c="z"))
    text = str(err.value)
    assert f'a "{"x" * 56}... there, "short" here' in text  # 57 characters kept, then "..."
    assert f'b "{exact}" there, "z" here' in text  # 60 characters: kept whole
    assert f'c "{"w" * 56}... there, "z" here' in text  # 61: shortened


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


class Quadratics(Problem):
    """Two paraboloids (a convex front); ``runner`` stands for what a study re-attaches on resume."""

    def __init__(self, runner="runner"):
        super().__init__(n_var=2, n_obj=2, xl=[-2.0, -2.0], xu=[2.0, 2.0])
        self.runner = runner

    def _evaluate(self, X, out, *args, **kwargs):
        out["F"] = np.column_stack([(X ** 2).sum(axis=1), ((X - 1) ** 2).sum(axis=1)])


class Stop(Exception):
    pass


def test_uninterrupted_run_is_pymoos_minimize(tmp_path, capsys):
    seen = []
    algo = run_checkpointed(NSGA2(pop_size=8), Quadratics(), 4, tmp_path / "sub" / "dir" / "ck.pkl", seed=3,
                            on_generation=lambda a, done: seen.append((done, a.n_gen)))
    assert capsys.readouterr().out == ""  # quiet: a study prints its own progress
    ref = minimize(Quadratics(), NSGA2(pop_size=8), ("n_gen", 4), seed=3, verbose=False)
    np.testing.assert_array_equal(algo.pop.get("X"), ref.pop.get("X"))
    np.testing.assert_array_equal(algo.pop.get("F"), ref.pop.get("F"))
    assert seen == [(1, 2), (2, 3), (3, 4), (4, 5)]  # pymoo's n_gen runs one ahead of the generations done
    with open(tmp_path / "sub" / "dir" / "ck.pkl", "rb") as f:
        state = pickle.load(f)["state"]  # beside its identity (pyco.optim.checkpoint)
    assert state["generations_done"] == 4
    np.testing.assert_array_equal(state["algorithm"].pop.get("X"), ref.pop.get("X"))
    assert [p.name for p in (tmp_path / "sub" / "dir").iterdir()] == ["ck.pkl"]  # no temporary file left


def test_checkpoints_are_written_at_most_every_so_often_and_at_the_end(tmp_path):
    """every=1e9: no write between generations (the file does not exist during the callbacks),
    one at the end; every=0: a write after each generation, before its callback."""
    path = tmp_path / "ck.pkl"
    seen = []
    run_checkpointed(NSGA2(pop_size=8), Quadratics(), 4, path, seed=3, every=1e9,
                     on_generation=lambda a, done: seen.append(path.exists()))
    assert seen == [False, False, False, True]
    with open(path, "rb") as f:
        assert pickle.load(f)["state"]["generations_done"] == 4
    each = tmp_path / "each.pkl"
    done_in_file = []

    def read(a, done):
        with open(each, "rb") as f:
            done_in_file.append(pickle.load(f)["state"]["generations_done"])

    run_checkpointed(NSGA2(pop_size=8), Quadratics(), 3, each, seed=3, every=0.0, on_generation=read)
    assert done_in_file == [1, 2, 3]


@pytest.mark.parametrize("stop", [Stop, KeyboardInterrupt])
def test_interrupted_run_resumes_to_the_same_result(tmp_path, stop):
    """A stop or Ctrl-C between generations keeps that generation, whatever the write interval."""
    path = tmp_path / "ck.pkl"

    def interrupt(algorithm, done):
        if done == 2:
            raise stop

    with pytest.raises(stop):
        run_checkpointed(NSGA2(pop_size=8), Quadratics(), 5, path, seed=11, on_generation=interrupt, every=1e9)
    with open(path, "rb") as f:
        assert pickle.load(f)["state"]["generations_done"] == 2
    done, at = [], []
    resumed = run_checkpointed(NSGA2(pop_size=8), Quadratics(runner="fresh"), 5, path, seed=11, resume=True,
                               on_generation=lambda a, d: done.append(d),
                               on_resume=lambda a, d: at.append((d, len(a.pop), a.problem.runner)))
    assert at == [(2, 8, "fresh")]  # the checkpoint's algorithm, told before its first new generation
    assert done == [3, 4, 5]  # only the generations left
    assert resumed.problem.runner == "fresh"  # the new runner, not the pickled one
    ref = minimize(Quadratics(), NSGA2(pop_size=8), ("n_gen", 5), seed=11, verbose=False)
    np.testing.assert_array_equal(resumed.pop.get("X"), ref.pop.get("X"))
    # resume without a checkpoint starts afresh; without resume an existing checkpoint is ignored
    fresh = run_checkpointed(NSGA2(pop_size=8), Quadratics(), 5, tmp_path / "none.pkl", seed=11, resume=True)
    np.testing.assert_array_equal(fresh.pop.get("X"), ref.pop.get("X"))
    again = run_checkpointed(NSGA2(pop_size=8), Quadratics(), 2, path, seed=11)
    ref2 = minimize(Quadratics(), NSGA2(pop_size=8), ("n_gen", 2), seed=11, verbose=False)
    np.testing.assert_array_equal(again.pop.get("X"), ref2.pop.get("X"))


def test_the_identity_carries_pycos_version_and_plain_values():
    from importlib.metadata import version

    ident = identity(x=np.float64(1.5), n=np.int64(3), path=pathlib.PurePosixPath("a/b"), pair=(1, 2))
    assert ident == {"x": 1.5, "n": 3, "path": "a/b", "pair": [1, 2], "pyco_version": version("pyco")}
    assert type(ident["x"]) is float and type(ident["n"]) is int


def test_resuming_with_more_generations_continues_as_a_fresh_run_of_them(tmp_path):
    """A finished search resumed with more generations runs only the new ones and ends where a fresh
    run of that many ends (the algorithm never sees the count); fewer than it has done is refused,
    and other settings still are."""
    path = tmp_path / "ck.pkl"
    run_checkpointed(NSGA2(pop_size=8), Quadratics(), 2, path, seed=3)
    done = []
    longer = run_checkpointed(NSGA2(pop_size=8), Quadratics(), 4, path, seed=3, resume=True,
                              on_generation=lambda a, d: done.append(d))
    assert done == [3, 4]
    ref = minimize(Quadratics(), NSGA2(pop_size=8), ("n_gen", 4), seed=3, verbose=False)
    np.testing.assert_array_equal(longer.pop.get("X"), ref.pop.get("X"))
    np.testing.assert_array_equal(longer.pop.get("F"), ref.pop.get("F"))
    with pytest.raises(CheckpointMismatch, match="has 4 generations done, more than the 3 asked for: resume with at "
                                                 "least 4 generations"):
        run_checkpointed(NSGA2(pop_size=8), Quadratics(), 3, path, seed=3, resume=True)
    with pytest.raises(CheckpointMismatch, match="seed 3 there, 4 here"):
        run_checkpointed(NSGA2(pop_size=8), Quadratics(), 5, path, seed=4, resume=True)


def test_a_fresh_study_removes_only_its_own_checkpoints(tmp_path):
    """Table 2 in a directory that also holds Table 4's checkpoint (checkpoint_*.pkl matched it,
    so the fresh Table 2 study deleted Table 4's resumable work)."""
    for name in ("checkpoint_fbl.pkl", "checkpoint_arsmc-fbl-gradient.pkl", "checkpoint_samples.pkl"):
        (tmp_path / name).write_text("old")
    (tmp_path / "seed_2").mkdir()
    (tmp_path / "seed_2" / "checkpoint_fbl.pkl").write_text("old")
    own = ("checkpoint_arsmc-fbl*.pkl", "checkpoint_fbl.pkl", "seed_*/checkpoint_arsmc-fbl*.pkl", "seed_*/checkpoint_fbl.pkl")
    with study_directory(tmp_path, "study", resume=False, checkpoints=own):
        left = sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*.pkl"))
    assert left == ["checkpoint_samples.pkl"]


def test_a_mismatch_names_the_innermost_key_and_a_key_one_side_lacks():
    from pyco.optim.checkpoint import _differences

    assert _differences({"s": {"g": None, "m": 1}}, {"s": {"m": 2}}) == [("s.g", None, _absent()), ("s.m", 1, 2)]


def _absent():
    from pyco.optim.checkpoint import _ABSENT

    return _ABSENT
