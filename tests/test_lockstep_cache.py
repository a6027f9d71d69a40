"""pyco.lockstep's on-disk cache: a later process loads the compiled loop, with the same results;
only loops whose every kernel can be told from pyco's own files are cached."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

pytest.importorskip("numba")

from pyco.lockstep import _fingerprint  # noqa: E402

# A batch of PID runs on the pendulum (generic blocks: kernels in pyco.blocks.kernels), its data
# saved, and whether the loop came from numba's cache.
_SCRIPT = textwrap.dedent("""
    import sys
    import numpy as np
    from pyco import Plant, RunSettings, SineBurst
    from pyco.blocks import PID
    from pyco.batch import BatchMaster
    import pyco.lockstep as lockstep
    runs = [[PID("r", "phi", "tau", kp=10.0 + k, ki=2.0, kd=0.5, step=1e-3, lower=-1.5, upper=1.5),
             SineBurst("r", amplitude=0.5, start=0.05, half_period=0.2, duration=0.4)] for k in range(3)]
    master = BatchMaster(Plant(sys.argv[1]), runs)
    results = master.run([RunSettings(stop_time=0.5, step=1e-3)] * 3)
    assert master.lockstep_reason == "", master.lockstep_reason
    loop = next(iter(lockstep._LOOPS.values()))
    np.save(sys.argv[2], np.stack([r.data.to_numpy() for r in results]))
    print(sum(loop.stats.cache_hits.values()), sum(loop.stats.cache_misses.values()))
""")


def _run(fmu, out, cache_dir) -> tuple[int, int]:
    env = dict(os.environ, PYCO_CACHE_DIR=str(cache_dir))
    proc = subprocess.run([sys.executable, "-c", _SCRIPT, str(fmu), str(out)], capture_output=True, text=True,
                          env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr
    hits, misses = map(int, proc.stdout.split())
    return hits, misses


def test_a_later_process_loads_the_loop_and_gets_the_same_results(pendulum_fmu, tmp_path):
    first = _run(pendulum_fmu, tmp_path / "a.npy", tmp_path / "cache")
    second = _run(pendulum_fmu, tmp_path / "b.npy", tmp_path / "cache")
    elsewhere = _run(pendulum_fmu, tmp_path / "c.npy", tmp_path / "other")  # compiled afresh
    assert first == (0, 1) and second == (1, 0) and elsewhere == (0, 1)
    a, b, c = (np.load(tmp_path / f"{n}.npy") for n in "abc")
    assert np.array_equal(a, b) and np.array_equal(a, c)
    assert len(list((tmp_path / "cache" / "lockstep").glob("loop_*.py"))) == 1
    for entry in (tmp_path / "cache" / "lockstep" / "__pycache__").glob("*.nbc"):
        entry.write_bytes(entry.read_bytes()[:100])  # a corrupt entry (a full disk, a crash mid-write)
    _run(pendulum_fmu, tmp_path / "d.npy", tmp_path / "cache")  # compiles in memory instead of failing
    assert np.array_equal(a, np.load(tmp_path / "d.npy"))


# Gain(-3) and StateFeedback(phi, K = 5) wire alike (phi in, tau out, no state): the same loop text,
# told apart only by their kernels. Each is checked against its own interpreted run.
_SAME_LAYOUT = textwrap.dedent("""
    import sys
    import numpy as np
    from pyco import Plant, RunSettings, StateFeedback
    from pyco.blocks import Gain
    from pyco.batch import BatchMaster
    import pyco.lockstep as lockstep
    block = Gain("phi", "tau", -3.0) if sys.argv[2] == "gain" else StateFeedback(["phi"], [5.0], output="tau")
    master = BatchMaster(Plant(sys.argv[1]), [[block], [block]])
    settings = [RunSettings(stop_time=0.5, step=1e-3)] * 2
    compiled = master.run(settings)
    assert master.lockstep_reason == "", master.lockstep_reason
    interpreted = master.run(settings, kernels=False)
    np.testing.assert_allclose(compiled[0].data.to_numpy(), interpreted[0].data.to_numpy(), rtol=1e-12, atol=1e-12)
    loop = next(iter(lockstep._LOOPS.values()))
    print(sum(loop.stats.cache_hits.values()))
""")


def test_loops_of_the_same_layout_with_other_kernels_are_not_shared(pendulum_fmu, tmp_path):
    env = dict(os.environ, PYCO_CACHE_DIR=str(tmp_path / "cache"))
    for which, hits in (("gain", "0"), ("feedback", "0"), ("gain", "1")):
        proc = subprocess.run([sys.executable, "-c", _SAME_LAYOUT, str(pendulum_fmu), which], capture_output=True,
                              text=True, env=env, timeout=300)
        assert proc.returncode == 0, proc.stderr
        assert proc.stdout.split() == [hits], (which, proc.stdout)
    assert len(list((tmp_path / "cache" / "lockstep").glob("loop_*.py"))) == 2


def _kernel_factory(tmp_path, body: str = "y[0] = c * u[0]", module: str = "pyco.sample_kernels",
                    signature: str = "t, h, x, u, p, y, dx", **globals_):
    # a kernel factory in a real file, as module ``module``, with module-level globals ``globals_``
    src = tmp_path / "sample_kernels.py"
    src.write_text(f"def make(c):\n    def step({signature}):\n        {body}\n    return step\n")
    namespace = {"__name__": module, **globals_}
    exec(compile(src.read_text(), str(src), "exec"), namespace)
    return namespace["make"], src


def test_a_kernel_is_fingerprinted_by_the_code_this_process_runs_and_its_frozen_values(tmp_path):
    make, src = _kernel_factory(tmp_path)
    one, two = _fingerprint(make(1.0)), _fingerprint(make(2.0))
    assert one is not None and two is not None and one != two  # numba freezes c into the code
    assert _fingerprint(make(1.0)) == one
    kernel = make(1.0)
    src.write_text(src.read_text().replace("c * u[0]", "c * u[0] + 1.0"))  # the file changes after import:
    assert _fingerprint(kernel) == one  # what this process compiles has not
    edited, _ = _kernel_factory(tmp_path, "y[0] = c * u[0] + 1.0")
    assert _fingerprint(edited(1.0)) != one
    scaled, _ = _kernel_factory(tmp_path, "y[0] = K * c * u[0]", K=2.0)  # a global, frozen by value
    other, _ = _kernel_factory(tmp_path, "y[0] = K * c * u[0]", K=3.0)
    assert None not in (_fingerprint(scaled(1.0)), _fingerprint(other(1.0)))
    assert _fingerprint(scaled(1.0)) != _fingerprint(other(1.0))


def test_a_default_argument_is_frozen_like_a_global(tmp_path):
    make, _ = _kernel_factory(tmp_path, "y[0] = k * u[0]", signature="t, h, x, u, p, y, dx, k=c")
    assert None not in (_fingerprint(make(1.0)), _fingerprint(make(2.0)))
    assert _fingerprint(make(1.0)) != _fingerprint(make(2.0))


def test_what_cannot_be_told_from_the_code_is_not_cached(tmp_path):
    import numba

    make, _ = _kernel_factory(tmp_path)
    assert _fingerprint(make(np.array([1.0]))) is None  # an array in the closure: not a plain value
    users, _ = _kernel_factory(tmp_path, module="user_kernels")
    assert _fingerprint(users(1.0)) is None  # not pyco's: its globals may change after numba froze them
    assert _fingerprint(numba.njit(fastmath=True)(make(1.0))) is None  # options that change the code
    import json

    reads_module, _ = _kernel_factory(tmp_path, "y[0] = json.foo * u[0]", json=json)
    assert _fingerprint(reads_module(1.0)) is None  # another module's attribute: no version says what it is


def test_a_cache_directory_of_someone_else_is_neither_used_nor_deleted(tmp_path, monkeypatch):
    from pyco.lockstep import cache_dir

    monkeypatch.setenv("PYCO_CACHE_DIR", str(tmp_path))
    own = cache_dir()
    assert own == tmp_path / "lockstep"
    (own / "theirs").write_text("not ours to delete")
    try:
        os.chown(own, os.getuid() + 1, os.getgid())
    except PermissionError:
        pytest.skip("giving a directory to another user needs root")
    assert cache_dir() is None
    assert (own / "theirs").read_text() == "not ours to delete"
    os.chown(own, os.getuid(), os.getgid())
    os.chmod(own, 0o777)  # ours but open to others: emptied, then used
    assert cache_dir() == own and not (own / "theirs").exists()


def test_the_cache_keeps_the_most_recently_used_loops(tmp_path):
    """Beyond the limit the least recently used loops go, with numba's files for them; loops used
    within the grace period and the one just written stay whatever the count."""
    import time

    from pyco.lockstep import prune_cache

    root = tmp_path / "lockstep"
    (root / "__pycache__").mkdir(parents=True)
    now = time.time()
    ages = {"a": 9000, "b": 8000, "c": 7000, "d": 100, "e": 50}  # seconds since last use
    for name, age in ages.items():
        src = root / f"loop_{name}.py"
        src.write_text("def advance(): pass\n")
        for suffix in (".advance-1.py311.nbi", ".advance-1.py311.1.nbc"):
            (root / "__pycache__" / f"loop_{name}{suffix}").write_bytes(b"x")
        os.utime(src, (now - age, now - 10 * age))  # access time: last use; modification time: written
    (root / "__pycache__" / "loop_ab.advance-1.py311.nbi").write_bytes(b"x")  # another loop's file, a's prefix
    removed = prune_cache(root, keep=root / "loop_a.py", limit=2, grace=3600)
    assert sorted(p.name for p in removed) == ["loop_b.py", "loop_c.py"]
    assert sorted(p.name for p in root.glob("loop_*.py")) == ["loop_a.py", "loop_d.py", "loop_e.py"]
    assert sorted(p.name.split(".")[0] for p in (root / "__pycache__").iterdir()) == \
        ["loop_a", "loop_a", "loop_ab", "loop_d", "loop_d", "loop_e", "loop_e"]
    assert prune_cache(root, limit=10) == []


def test_a_loop_taken_from_the_cache_is_marked_used_without_changing_what_numba_checks(pendulum_fmu, tmp_path):
    cache = tmp_path / "cache"
    _run(pendulum_fmu, tmp_path / "a.npy", cache)
    (src,) = (cache / "lockstep").glob("loop_*.py")
    st = src.stat()
    os.utime(src, (st.st_atime - 86400, st.st_mtime))
    assert _run(pendulum_fmu, tmp_path / "b.npy", cache)[0] > 0  # loaded from the cache: numba saw no change
    after = src.stat()
    assert after.st_mtime == st.st_mtime and after.st_atime > st.st_atime - 3600
