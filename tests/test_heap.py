"""pyco.heap: with freed memory retained, a batch's record reuses the previous batch's pages."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

# Three batches of 100 DFJM runs of 15 s (a study's batch: records of 0.8 MB each): the page faults
# of the third batch, with and without retain_freed_memory(), each in a fresh process so that
# neither inherits the other's allocator settings.
_SCRIPT = textwrap.dedent("""
    import resource, sys
    from pyco import Constant, Plant, RunSettings
    from pyco.batch import BatchMaster
    from pyco.heap import retain_freed_memory
    if sys.argv[2] == "retain" and not retain_freed_memory():
        print("unsupported"); sys.exit(0)
    master = BatchMaster(Plant(sys.argv[1]), [[Constant("u", 0.0)] for _ in range(100)])
    def batch():  # the results are dropped on return, as a study's worker drops them once reduced
        before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
        results = master.run([RunSettings(stop_time=15.0, step=1e-3)] * 100)
        assert all(r.ok for r in results), results[0].message
        return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before, results[0].data.shape
    for _ in range(3):
        faults, shape = batch()
    print(faults, *shape)
""")


def _faults(fmu, mode: str) -> list[str]:
    out = subprocess.run([sys.executable, "-c", _SCRIPT, str(fmu), mode], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    return out.stdout.split()


def test_a_batch_reuses_the_last_batchs_pages(dfjm_fmu):
    retained = _faults(dfjm_fmu, "retain")
    if retained == ["unsupported"]:
        pytest.skip("this C library has no mallopt (not glibc)")
    plain = _faults(dfjm_fmu, "plain")
    rows, columns = int(plain[1]), int(plain[2])
    assert rows == 15001
    pages = 100 * rows * columns * 8 // 4096  # the records' pages: what a batch touches afresh without retention
    if int(plain[0]) <= pages // 2:  # another allocator, or huge pages: nothing here to measure
        pytest.skip(f"without retention the third batch took only {plain[0]} page faults of {pages}")
    assert int(retained[0]) < pages // 20, f"with retention the third batch still took {retained[0]} page faults"
