"""Keep a worker's freed memory for its next batch instead of handing it back to the kernel.

A batch records every run into arrays of its own (:mod:`pyco.record`), megabytes per run; a study
reduces the results and frees them, and the next batch allocates as much again. glibc's malloc
gives large freed blocks back to the kernel (``munmap``, or trimming the heap's top), so every batch
then takes a page fault on each 4 KiB page of its record the first time it writes it: measured
at 8,400 faults per ``batched_100`` of 5000 steps, and 35 % of the master's own time in the kernel
(``perf``: ``exc_page_fault``, ``clear_page_erms``, the memory cgroup's accounting, under
``memmove``). With the thresholds raised (``mallopt``), freed blocks stay in the heap and the next
batch reuses them: no faults after the first batch. The price is that the process keeps its
largest batch's memory until it exits, which is what a worker that runs the same batch shape again
wants.

This changes the whole process's allocator, so pyco calls it only in processes it owns (the
:class:`~pyco.runners.ProcessRunner` workers and ``make bench``), never on import, and not in Dask
workers: Dask's nanny sets a *low* trim threshold on purpose, so that a worker's memory as the OS
sees it follows what it really holds, which its memory limits act on. Call it yourself in a process
of yours that runs many batches.
"""

from __future__ import annotations

import ctypes

__all__ = ["retain_freed_memory"]

# glibc's malloc.h
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
# 32 MiB, the largest threshold glibc's own dynamic adjustment uses on 64-bit: a run's record up
# to that comes from the heap and is reused; a larger one is still mapped and unmapped on its own
_MMAP_MAX = 32 << 20
_TRIM = 1 << 30  # keep up to 1 GiB of free heap top


def retain_freed_memory() -> bool:
    """Make this process's malloc keep freed blocks for reuse (glibc); True if applied.

    Returns False where the C library has no ``mallopt`` (musl, macOS) or refuses a value (then
    the one it took, if any, stays): there batches keep paying the page faults. An allocator
    preloaded in glibc's place (tcmalloc, jemalloc) may accept the call and ignore it.
    """
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    # mallopt returns 1 on success
    return mallopt(_M_MMAP_THRESHOLD, _MMAP_MAX) == 1 and mallopt(_M_TRIM_THRESHOLD, _TRIM) == 1
