"""Parquet files, for ``inspect``: a raw run of the store, or any Parquet table of numbers.

A run file's channels carry their field metadata (unit, role, source column...) and the file's
``aptmd`` document; any other Parquet file is read column by column like a CSV export. The
channels and the time column are read row group by row group as they are used, so an hour-long
run is never held whole.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pipeline.errors import DataError
from pipeline.formats.base import (
    Recording,
    SampleSource,
    SourceChannel,
    regular_rate_hz,
)
from pipeline.integrity import (
    FORMAT_FIELD,
    RUN_FILE_FORMAT,
    RewrittenFileError,
    stored_content_hash,
    verify_run_file,
)
from pipeline.store import TIME_COLUMN, read_run_schema

if TYPE_CHECKING:
    import pyarrow as pa
    import pyarrow.parquet as pq

MAGIC = b"PAR1"


def read_parquet(path: Path, **hints: str | None) -> Recording:
    """Open a Parquet file as a Recording (float columns, and ``time_s`` as the time, read row
    group by row group as they are used). Close the recording when done."""
    import pyarrow.parquet as pq

    path = Path(path)
    meta, fields = read_run_schema(path)
    rewritten = None
    marked = meta.get(FORMAT_FIELD) == RUN_FILE_FORMAT  # says aptmd wrote it, with its hashes
    if (
        marked or stored_content_hash(path) is not None
    ):  # an aptmd run file: it must hold what it held
        try:
            verify_run_file(
                path, what="Parquet run file", fix="ingest an undamaged copy (from a backup)"
            )
        except RewrittenFileError:  # saved again by another program, its content intact
            rewritten = (
                "a copy of an aptmd run file saved again by another program: its bytes differ "
                "from those aptmd wrote, its values and metadata match its content hash"
            )
    try:
        pf = pq.ParquetFile(path)
    except Exception as exc:  # pyarrow raises several types for a damaged file
        raise DataError(f"{path}: not a readable Parquet file ({exc})") from None
    rec = Recording(path=path, format="parquet", channels=[], properties={"aptmd": meta})
    if rewritten:
        rec.problems.append(rewritten)
    rec.closers.append(pf.close)
    time_s = _column(pf, TIME_COLUMN, path) if TIME_COLUMN in pf.schema_arrow.names else None
    try:
        rate = regular_rate_hz(time_s) if time_s is not None else None
    except DataError:
        rec.close()
        raise
    if time_s is not None:
        rec.time_columns[TIME_COLUMN] = time_s
    for field in pf.schema_arrow:
        if field.name == TIME_COLUMN:
            continue
        if not (field.type.num_fields == 0 and _numeric(field.type)):
            rec.problems.append(f"{field.name}: holds {field.type} values, not numbers; left out")
            continue
        info = fields.get(field.name, {})
        rec.channels.append(
            SourceChannel(
                name=field.name,
                data=_column(pf, field.name, path),
                unit=info.get("unit"),
                sample_rate_hz=rate,
                time_s=time_s,
                time_column=TIME_COLUMN if time_s is not None else None,
                properties=info,
            )
        )
    rec.start_time = meta.get("start_time")
    source = meta.get("source")
    local = source.get("local_start_time") if isinstance(source, dict) else None
    if not rec.start_time and isinstance(local, str):  # a foreign file's clock, no zone
        rec.properties["local_start_time"] = local
    rec.partial = meta.get("status") == "partial"
    warnings = meta.get("warnings", [])
    if isinstance(warnings, list):
        rec.problems.extend(str(w) for w in warnings)
    return rec


def _column(pf: pq.ParquetFile, name: str, path: Path) -> SampleSource:
    """A column as float64, read by the row groups a block spans (the last one decoded kept,
    so that a file written in a few large row groups is still read once)."""
    sizes = [pf.metadata.row_group(i).num_rows for i in range(pf.num_row_groups)]
    starts = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    kept: dict[int, np.ndarray] = {}
    origin: list[int] = []  # a timestamp column's first tick, once read

    def group(i: int) -> np.ndarray:
        if i not in kept:
            kept.clear()
            try:
                column = pf.read_row_group(i, columns=[name]).column(0)
                if not origin and i and _is_timestamp(column):
                    _seconds_or_float(pf.read_row_group(0, columns=[name]).column(0), origin)
                kept[i] = _seconds_or_float(column, origin)
            except Exception as exc:  # pyarrow raises several types for a damaged file
                raise DataError(f"{path}: column {name!r} cannot be read ({exc})") from None
        return kept[i]

    def read(offset: int, count: int) -> np.ndarray:
        stop = min(offset + count, int(starts[-1]))
        first = int(np.searchsorted(starts, offset, side="right")) - 1
        parts = []
        for i in range(max(first, 0), len(sizes)):
            if starts[i] >= stop:
                break
            lo, hi = max(offset, int(starts[i])), min(stop, int(starts[i + 1]))
            parts.append(group(i)[lo - starts[i] : hi - starts[i]])
        return np.concatenate(parts) if parts else np.empty(0)

    return SampleSource(int(starts[-1]), read)


def _seconds_or_float(column: pa.ChunkedArray, origin: list[int]) -> np.ndarray:
    """A column's values as float64: durations in seconds, timestamps in seconds after the
    column's first one (``origin``, set from the first row group: whole ticks subtracted
    before the division keep the precision that seconds since 1970 in a float64 lose), not
    in their unit's ticks (a duration in ms was read as seconds: 1000 times too long);
    decimals as floats."""
    import pyarrow as pa

    kind = column.type
    if pa.types.is_duration(kind) or pa.types.is_timestamp(kind):
        ticks: np.ndarray = column.cast(pa.int64()).to_numpy()
        if pa.types.is_timestamp(kind):
            if not origin:
                origin.append(int(ticks[0]) if ticks.size else 0)
            ticks = ticks - origin[0]
        per_s = {"s": 1.0, "ms": 1e3, "us": 1e6, "ns": 1e9}[kind.unit]
        return np.asarray(ticks, dtype=np.float64) / per_s
    return np.asarray(column.to_numpy(), dtype=np.float64)


def _is_timestamp(column: pa.ChunkedArray) -> bool:
    import pyarrow as pa

    return bool(pa.types.is_timestamp(column.type))


def _numeric(dtype: pa.DataType) -> bool:
    import pyarrow as pa

    return bool(
        pa.types.is_floating(dtype) or pa.types.is_integer(dtype) or pa.types.is_decimal(dtype)
    )
