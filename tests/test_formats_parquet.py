"""Parquet reader (for inspect): columns read row group by row group as they are used."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from pipeline.formats import read_recording


@pytest.mark.parametrize("row_group", [1000, 10**6])
def test_columns_are_read_by_row_groups_as_they_are_used(tmp_path: Path, row_group: int) -> None:
    n = 3500
    t = np.arange(n) / 500.0
    a = np.sin(t)
    b = np.arange(n, dtype=np.int32)
    table = pa.table({"time_s": t, "a": a, "b": b, "label": [str(i) for i in range(n)]})
    path = tmp_path / "x.parquet"
    pq.write_table(table, path, row_group_size=row_group)
    with read_recording(path) as rec:
        assert rec.format == "parquet" and [c.name for c in rec.channels] == ["a", "b"]
        np.testing.assert_array_equal(rec.time_columns["time_s"], t)
        ch = rec.channel("a")
        assert ch.samples == n and ch.sample_rate_hz == pytest.approx(500.0)
        np.testing.assert_array_equal(ch.data[900:2100], a[900:2100])  # across row groups
        np.testing.assert_array_equal(ch.data[3400:9999], a[3400:])
        assert ch.data[-1] == a[-1] and ch.data[2000:2000].size == 0
        np.testing.assert_array_equal(np.asarray(rec.channel("b").data), b.astype(float))


def test_inspect_reads_a_long_file_block_by_block_time_column_included(tmp_path: Path) -> None:
    """`aptmd inspect` on a long Parquet file holds no column whole, the time column
    included: its numpy peak stays well below one column (32 MB here)."""
    import tracemalloc

    from pipeline.stages.inspect import inspect_file
    from pipeline.store import ROW_GROUP_ROWS

    n = 4_000_000
    t = np.arange(n) / 12800.0
    path = tmp_path / "long.parquet"
    pq.write_table(
        pa.table({"time_s": t, "a": np.sin(t), "b": np.cos(t)}), path, row_group_size=ROW_GROUP_ROWS
    )
    del t
    tracemalloc.start()
    try:
        summary = inspect_file(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < n * 8 / 2, peak  # one whole column: n * 8
    (time_column,) = summary["time_columns"]
    assert time_column["samples"] == n and time_column["end_s"] == (n - 1) / 12800.0
    a = summary["channels"][0]
    assert a["sample_rate_hz"] == pytest.approx(12800.0) and a["end_s"] == (n - 1) / 12800.0
    assert a["min"] == pytest.approx(-1.0, abs=1e-6) and a["max"] == pytest.approx(1.0, abs=1e-6)
