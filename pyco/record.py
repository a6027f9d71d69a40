"""A batch's record: each run's own array, filled a block of rows at a time through a staging buffer.

The batch master records one row (time and the recorded signals) per run at every recorded step.
Written straight into one ``(runs, rows, columns)`` array, a step's rows land in N places megabytes
apart, and each result must then either copy its slice out (time, and twice the memory at the end
of a batch) or view it and keep the whole batch's array alive as long as it lives.

Here each run owns its ``(rows, columns)`` array, and its result's DataFrame views it: no copy, and
a kept result keeps only its own run's record. A step's rows go first to a staging buffer of ``B``
rows per run (``B`` chosen so that the buffer is about a megabyte and stays in cache); every ``B``
rows the buffer is flushed, one contiguous copy per run. The compiled lockstep loop
(:mod:`pyco.lockstep`) writes the same staging buffer and flushes it with ``memmove`` through the
addresses of :attr:`BatchRecord.addresses`; the interpreted loop with :meth:`BatchRecord.write`.
Either way ``staged`` says how many of the buffer's rows are not flushed yet.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

__all__ = ["BatchRecord", "STAGE_BYTES"]

STAGE_BYTES = 1 << 20  # the staging buffer's size: about the part of a core's L2 cache it can have


class BatchRecord:
    """The record of ``runs`` runs of ``rows`` rows and ``columns`` columns (time first).

    Parameters
    ----------
    runs:
        Number of runs (instances of the batch).
    rows:
        Rows each run can have (the recorded communication points).
    columns:
        Columns of a row: time, then the recorded signals.
    dtype:
        ``float``, or ``object`` when a recorded signal is text (then only :meth:`write` fills it).
    stage_bytes:
        Size the staging buffer aims at (default :data:`STAGE_BYTES`); it holds at least one row
        per run, at most ``rows``.
    """

    def __init__(self, runs: int, rows: int, columns: int, dtype=float, stage_bytes: int | None = None):
        from .master import record_size_error

        try:
            self.runs = [np.empty((rows, columns), dtype=dtype) for _ in range(runs)]
        except (MemoryError, ValueError) as exc:
            raise record_size_error(rows, columns, runs, exc) from None
        stage_bytes = STAGE_BYTES if stage_bytes is None else stage_bytes
        width = columns * np.dtype(dtype).itemsize
        self.block = max(1, min(rows, stage_bytes // max(1, runs * width)))
        self.stage = np.empty((runs, self.block, columns), dtype=dtype)
        self.staged = 0  # rows in the stage not flushed yet: rows ``r - staged .. r - 1`` of every run
        self.addresses = np.array([a.ctypes.data for a in self.runs], dtype=np.int64)
        self.row_bytes = width

    def write(self, row: int, t: float, values: Sequence[np.ndarray]) -> None:
        """Record ``row`` of every run: time ``t`` and one array (one value per run) per signal."""
        q = self.staged
        self.stage[:, q, 0] = t
        for c, v in enumerate(values):
            self.stage[:, q, 1 + c] = v
        self.staged = q + 1
        if self.staged == self.block:
            self.flush(row + 1)

    def flush(self, rows: int) -> None:
        """Copy the staged rows (the last before row ``rows``) into each run's array."""
        q = self.staged
        if q:
            for i, a in enumerate(self.runs):
                a[rows - q: rows] = self.stage[i, :q]
            self.staged = 0

    def run(self, i: int, rows: int) -> np.ndarray:
        """Run ``i``'s first ``rows`` rows (a view of its array; flush first)."""
        return self.runs[i][:rows]
