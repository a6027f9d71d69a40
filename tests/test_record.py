"""pyco.record: each run's record, written through the staging buffer, is exactly what was written."""

from __future__ import annotations

import numpy as np
import pytest

from pyco.master import SettingsError
from pyco.record import BatchRecord


@pytest.mark.parametrize("stage_bytes", [1, 3 * 4 * 3 * 8, 7 * 4 * 3 * 8, 1 << 20])
def test_rows_reach_each_runs_array_in_order_whatever_the_stage(stage_bytes):
    # 4 runs, 23 rows of 3 columns; stages of 1, 3, 7 and all rows (23 is no multiple of 3 or 7)
    rng = np.random.default_rng(0)
    expected = rng.standard_normal((4, 23, 3))
    rec = BatchRecord(4, 23, 3, stage_bytes=stage_bytes)
    assert rec.block == {1: 1, 3 * 4 * 3 * 8: 3, 7 * 4 * 3 * 8: 7, 1 << 20: 23}[stage_bytes]
    for r in range(23):
        rec.write(r, expected[0, r, 0], [expected[:, r, 1], expected[:, r, 2]])
        expected[:, r, 0] = expected[0, r, 0]  # time is one value for every run
    rec.flush(23)
    for i in range(4):
        assert np.array_equal(rec.run(i, 23), expected[i])
        assert rec.run(i, 23).base is rec.runs[i]  # a view of the run's own array, no other run's
    assert rec.staged == 0


def test_a_partial_flush_lands_at_the_rows_it_belongs_to():
    rec = BatchRecord(2, 10, 2, stage_bytes=4 * 2 * 2 * 8)  # 4 rows per flush
    for r in range(6):  # rows 0-3 flushed by write, 4-5 staged
        rec.write(r, float(r), [np.array([10.0 * r, 20.0 * r])])
    assert rec.staged == 2
    rec.flush(6)
    assert np.array_equal(rec.run(1, 6), np.column_stack([np.arange(6.0), 20.0 * np.arange(6)]))


def test_text_signals_are_kept_as_objects():
    rec = BatchRecord(2, 3, 2, dtype=object, stage_bytes=1)
    for r in range(3):
        rec.write(r, 0.5 * r, [np.array([f"a{r}", f"b{r}"], dtype=object)])
    rec.flush(3)
    assert list(rec.run(1, 3)[:, 1]) == ["b0", "b1", "b2"]


def test_a_record_too_large_is_a_settings_error_naming_its_size():
    with pytest.raises(SettingsError, match=r"for 10 runs needs 8e\+04 GB"):
        BatchRecord(10, 10**9, 10**3)
