"""Inspect: what a recording holds, for every format aptmd reads (like ``tdmsinfo``).

``inspect_file`` returns a plain, JSON-ready summary: the file (format, size, sha256, start
time), its time columns, and per channel the group, unit (and the SI unit an ingest would
store), sample count, rate, time span and range, plus the problems and notes the reader met
and those an ingest would meet: a channel longer than its time column, a time unit on a data
channel.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.formats import read_recording
from pipeline.formats.base import Recording, Samples, SourceChannel, blocks
from pipeline.stages.ingest_source import sha256_file
from pipeline.store import ROW_GROUP_ROWS
from pipeline.units import parse_unit


def inspect_file(path: str | Path, time_column: str | None = None) -> dict[str, Any]:
    """Summarise a recording (TDMS, LVM, CSV or Parquet) without writing anything."""
    path = Path(path)
    with read_recording(path, time_column=time_column) as rec:
        return _summary(path, rec)


def _summary(path: Path, rec: Recording) -> dict[str, Any]:
    times = rec.time_columns
    spans = {name: _finite_range(values) for name, values in times.items()}  # one pass each
    return {
        "file": str(path),
        "format": rec.format,
        "size_bytes": path.stat().st_size,
        "sha256": sha256_file(path),
        "start_time": rec.start_time,
        "local_start_time": rec.properties.get("local_start_time"),
        "partial": rec.partial,
        "time_columns": [_time_summary(name, t, spans[name]) for name, t in times.items()],
        "channels": [_channel_summary(ch, times, spans) for ch in rec.channels],
        "problems": [*rec.problems, *_ingest_problems(rec)],
        "notes": list(rec.notes),
        "properties": _properties(rec),
    }


def _ingest_problems(rec: Recording) -> list[str]:
    """What an ingest of these channels would meet that the reader does not say, one line per
    kind of problem (the channels it concerns named together)."""
    longer: dict[tuple[int, str, int], list[str]] = {}
    timed: dict[str, list[str]] = {}
    for ch in rec.channels:
        if ch.time_s is not None and ch.data.size > ch.time_s.size:
            key = (ch.data.size, ch.time_column or "time", ch.time_s.size)
            longer.setdefault(key, []).append(ch.name)
        unit = parse_unit(ch.unit)
        if ch.unit and unit is not None and unit.quantity == "time":
            timed.setdefault(ch.unit, []).append(ch.name)
    out = [
        f"{', '.join(names)}: {n:,} samples but the time column {column!r} holds {m:,}: an "
        f"ingest keeps the first {m:,}"
        for (n, column, m), names in longer.items()
    ]
    out += [
        f"{', '.join(names)}: unit {text!r} is a time unit on a data channel and cannot be an "
        'acceleration; when you map one, give its unit (the run\'s units = { frame = "g" }, or '
        "--unit frame=g)"
        for text, names in timed.items()
    ]
    return out


def _finite_range(values: Samples, count: int | None = None) -> tuple[float | None, float | None]:
    """The least and greatest finite value (of the first ``count``), read block by block (a
    TDMS channel or a Parquet column is read from the file as it goes)."""
    low, high = np.inf, -np.inf
    for start, stop in blocks(values.size if count is None else count, ROW_GROUP_ROWS):
        block = np.asarray(values[start:stop])
        finite = block[np.isfinite(block)]
        if finite.size:
            low, high = min(low, float(finite.min())), max(high, float(finite.max()))
    return (None, None) if low > high else (low, high)


def _time_summary(name: str, time_s: Samples, span: tuple[Any, Any]) -> dict[str, Any]:
    return {"name": name, "samples": int(time_s.size), "start_s": span[0], "end_s": span[1]}


def _channel_summary(
    ch: SourceChannel, time_columns: Mapping[str, Samples], spans: dict[str, tuple[Any, Any]]
) -> dict[str, Any]:
    low, high = _finite_range(ch.data)
    start_s = end_s = None
    if ch.time_s is not None and ch.data.size:
        start_s, end_s = _time_span(ch, time_columns, spans)
    elif ch.sample_rate_hz and ch.data.size:
        start_s, end_s = 0.0, (ch.data.size - 1) / ch.sample_rate_hz
    unit = parse_unit(ch.unit)
    return {
        "name": ch.name,
        "group": ch.group,
        "unit": ch.unit,
        "si_unit": None if unit is None else unit.si,
        "samples": ch.samples,
        "sample_rate_hz": ch.sample_rate_hz,
        "time_column": ch.time_column,
        "start_s": start_s,
        "end_s": end_s,
        "start_time": ch.start_time,
        "min": low,
        "max": high,
    }


def _time_span(
    ch: SourceChannel, time_columns: Mapping[str, Samples], spans: dict[str, tuple[Any, Any]]
) -> tuple[Any, Any]:
    """A channel's first and last time: its time column's span when the channel covers the
    column, else that of the channel's samples."""
    assert ch.time_s is not None  # a channel with a time base (the caller's test)
    name = ch.time_column or ""
    if time_columns.get(name) is ch.time_s and ch.data.size >= ch.time_s.size:
        return spans[name]
    return _finite_range(ch.time_s, min(ch.data.size, ch.time_s.size))


def _properties(rec: Recording) -> dict[str, Any]:
    """File-level properties that are plain values (the raw run document stays whole)."""
    out = {}
    for key, value in rec.properties.items():
        if key == "local_start_time":
            continue
        if isinstance(value, str | int | float | bool | dict) or value is None:
            out[key] = value
    return out
