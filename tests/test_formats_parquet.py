"""Parquet reader (for inspect): columns read row group by row group as they are used."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from pipeline.errors import DataError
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


@pytest.mark.parametrize("unit", ["s", "ms", "us", "ns"])
@pytest.mark.parametrize("kind", ["duration", "timestamp"])
def test_a_time_column_of_durations_or_timestamps_is_in_seconds(
    tmp_path: Path, unit: str, kind: str
) -> None:
    """A duration in ms was read as that many seconds (a run 1000 times too long); a
    timestamp as nanoseconds since 1970."""
    per_s = {"s": 1, "ms": 10**3, "us": 10**6, "ns": 10**9}[unit]
    ticks = np.arange(0, 600) * (per_s // 100 if per_s >= 100 else 1)
    if kind == "timestamp":
        ticks = ticks + 1_767_225_600 * per_s  # 2026-01-01, where float64 seconds lose 0.2 us
    column = pa.array(ticks, pa.duration(unit) if kind == "duration" else pa.timestamp(unit))
    path = tmp_path / "t.parquet"
    pq.write_table(pa.table({"time_s": column, "a": np.ones(600)}), path, row_group_size=250)
    step = 0.01 if per_s >= 100 else 1.0
    with read_recording(path) as rec:  # a timestamp column counts from its first value
        time_s = np.asarray(rec.channel("a").time_s)
        np.testing.assert_allclose(time_s, np.arange(600) * step, rtol=0, atol=1e-12)
        assert rec.channel("a").sample_rate_hz == pytest.approx(1 / step, rel=1e-12)


def test_a_decimal_column_is_read_and_text_columns_are_named_when_asked_for(
    tmp_path: Path,
) -> None:
    from decimal import Decimal

    path = tmp_path / "d.parquet"
    values = [Decimal("0.125"), Decimal("-1.500"), Decimal("2.000")]
    table = pa.table({"a": pa.array(values, pa.decimal128(6, 3)), "label": ["x", "y", "z"]})
    pq.write_table(table, path)
    with read_recording(path) as rec:
        np.testing.assert_array_equal(np.asarray(rec.channel("a").data), [0.125, -1.5, 2.0])
        with pytest.raises(DataError, match=r"'label': no such column \(label: holds string"):
            rec.channel("label")


@pytest.mark.parametrize("document", ["{not json", "[1, 2]", '"text"'])
def test_a_foreign_aptmd_key_that_is_no_document_is_one_error(
    tmp_path: Path, document: str
) -> None:
    """It was a JSONDecodeError or an AttributeError traceback."""
    path = tmp_path / "f.parquet"
    table = pa.table({"time_s": np.arange(5.0), "a": np.ones(5)})
    pq.write_table(table.replace_schema_metadata({"aptmd": document}), path)
    with pytest.raises(DataError, match="metadata key 'aptmd' does not hold an aptmd run"):
        read_recording(path)
