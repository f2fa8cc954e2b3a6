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
