"""Parquet files, for ``inspect``: a raw run of the store, or any Parquet table of numbers.

A run file's channels carry their field metadata (unit, role, source column...) and the file's
``aptmd`` document; any other Parquet file is read column by column like a CSV export.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pipeline.errors import DataError
from pipeline.formats.base import Recording, SourceChannel, regular_rate_hz

MAGIC = b"PAR1"


def read_parquet(path: Path, **hints: Any) -> Recording:
    """Read a Parquet file into a Recording (float columns; ``time_s`` as the time)."""
    import pyarrow.parquet as pq

    from pipeline.store import TIME_COLUMN, read_run_schema

    path = Path(path)
    meta, fields = read_run_schema(path)
    try:
        table = pq.read_table(path)
    except Exception as exc:  # pyarrow raises several types for a damaged file
        raise DataError(f"{path}: not a readable Parquet file ({exc})") from None
    rec = Recording(path=path, format="parquet", channels=[], properties={"aptmd": meta})
    time_s = None
    if TIME_COLUMN in table.column_names:
        time_s = table.column(TIME_COLUMN).to_numpy().astype(np.float64)
        rec.time_columns[TIME_COLUMN] = time_s
    rate = regular_rate_hz(time_s) if time_s is not None else None
    for name in table.column_names:
        column = table.column(name)
        if name == TIME_COLUMN or not (column.type.num_fields == 0 and _numeric(column.type)):
            continue
        info = fields.get(name, {})
        rec.channels.append(
            SourceChannel(
                name=name,
                data=column.to_numpy().astype(np.float64),
                unit=info.get("unit"),
                sample_rate_hz=rate,
                time_s=time_s,
                time_column=TIME_COLUMN if time_s is not None else None,
                properties=info,
            )
        )
    rec.start_time = meta.get("start_time")
    rec.partial = meta.get("status") == "partial"
    rec.problems.extend(meta.get("warnings", []))
    return rec


def _numeric(dtype: Any) -> bool:
    import pyarrow as pa

    return bool(pa.types.is_floating(dtype) or pa.types.is_integer(dtype))
