"""LabVIEW measurement files (.lvm), read from the format's own description.

An LVM file is text: a file header (``LabVIEW Measurement``, ``Separator``, ``Decimal_Separator``,
``X_Columns``, ``Date``, ``Time``... up to ``***End_of_Header***``), then one or more segments,
each with a channel header (``Channels``, ``Samples``, ``Y_Unit_Label``, ``X0``, ``Delta_X``...,
one value per channel, ending with ``***End_of_Header***``), an optional line of column names
(``X_Value``, the channel names, ``Comment``) and the data rows. Header column *c* describes
data column *c*; data column 0 is the shared time (``X_Columns = One``), or empty (``No``: time
is ``X0 + i * Delta_X``); with ``Multi`` every channel's own time column precedes it.

Real files disagree with themselves: ``Samples`` and ``Delta_X`` may not match the data, columns
may be ragged or empty, segments may restart their time. The data's own time column is trusted
and every disagreement is reported. Dates and times are local (LVM stores no time zone): they
are kept as ``local_start_time``, not as a UTC start time.

The file is read as it goes, never whole: the headers line by line, and each segment's data
rows (found by the next line that starts a segment header) parsed by pandas straight from the
file, so the memory needed is the parsed numbers, not the text.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.errors import DataError
from pipeline.formats.base import (
    Recording,
    Samples,
    SourceChannel,
    first_non_increasing,
    looks_like_time,
    parse_columns,
    ragged_end,
    reading,
    regular_rate_hz,
    rows_at_most,
    time_steps,
)
from pipeline.formats.lvm_header import (
    MAGIC,
    Segment,
    encoding,
    file_header,
    read_segments,
    separator,
)
from pipeline.formats.text_checks import check_segment_rows, ends_with_line_break, field_count
from pipeline.formats.textfile import TextFile, lines_by_line_feed

RATE_DISAGREEMENT = 0.01


def _parse_rows(
    path: Path, file: TextFile, seg: Segment, sep: str, decimal: str
) -> list[np.ndarray]:
    """The segment's data as float columns (empty cells NaN); a line of separators only is
    no row."""

    assert seg.rows is not None  # segments without data rows are dropped (_read)
    span = seg.rows

    def parse(ncols: int) -> list[np.ndarray]:
        try:
            return parse_columns(file.range(*span), sep=sep, ncols=ncols, decimal=decimal,
                                 encoding=file.tail_codec, rows_hint=rows,
                                 drop_blank_rows=True).values  # fmt: skip
        except ValueError as exc:  # pandas's ParserError is one
            message = f"{path}: LVM data from line {seg.first_line} unreadable ({exc})"
            raise DataError(message) from None

    ncols = max(line.count(sep) for line in seg.sample) + 1
    rows = rows_at_most(span[1] - span[0], seg.sample)
    try:
        return parse(ncols)
    except DataError:  # a row in the middle may have more fields than the first and last
        wider = field_count(file, seg, sep)
        if wider <= ncols:
            raise
        return parse(wider)


def _local_time(date: str | None, time: str | None) -> str | None:
    if not date or not time:
        return None
    match = re.match(r"(\d{4})/(\d{1,2})/(\d{1,2})$", date.strip())
    clock = re.match(r"(\d{1,2}):(\d{2}):(\d{2})(?:[.,](\d+))?$", time.strip())
    if not match or not clock:
        return None
    y, mo, d = (int(g) for g in match.groups())
    h, mi, s = (int(g) for g in clock.groups()[:3])
    frac = (clock.group(4) or "")[:6].ljust(6, "0")
    return f"{y:04d}-{mo:02d}-{d:02d}T{h:02d}:{mi:02d}:{s:02d}.{frac}"


def _header_value(seg: Segment, key: str, col: int) -> str | None:
    values = seg.header.get(key, [])
    idx = col - 1
    return values[idx] if 0 <= idx < len(values) and values[idx] != "" else None


def _float(text: str | None, decimal: str) -> float | None:
    if text is None:
        return None
    try:
        return float(text.replace(decimal, ".") if decimal != "." else text)
    except ValueError:
        return None


def _channel_columns(seg: Segment, x_columns: str, ncols: int) -> list[int]:
    count = _float(_header_value(seg, "Channels", 1), ".")
    if x_columns == "multi":
        cols = list(range(1, ncols, 2))
    else:
        cols = list(range(1, ncols))
    if count is not None and int(count) < len(cols):
        cols = cols[: int(count)]
    return cols


def _segment_columns(
    seg: Segment, table: list[np.ndarray], x_columns: str, names: list[str] | None
) -> list[tuple[int, str, np.ndarray, np.ndarray | None]]:
    """(column, name, values, own time or None) of each channel column in one segment."""
    out = []
    for c in _channel_columns(seg, x_columns, len(table)):
        name = names[c].strip() if names and c < len(names) else ""
        if name == "Comment":
            continue
        values = ragged_end(table[c])
        if not name and not values.size:
            continue  # the empty field after a trailing separator
        time = None
        if x_columns == "one":
            time = table[0][: values.size]
        elif x_columns == "multi":
            time = table[c - 1][: values.size]
        out.append((c, name or f"column {c}", values, time))
    return out


def _join_time(parts: list[np.ndarray], problems: list[str], name: str) -> np.ndarray:
    """Join segment time columns; a segment that restarts its time continues the previous."""
    out = [parts[0]]
    for k, part in enumerate(parts[1:], start=2):
        prev = out[-1]
        if part.size and prev.size and part[0] <= prev[-1]:
            step = float(np.median(np.diff(prev))) if prev.size > 1 else 0.0
            part = part - part[0] + prev[-1] + step
            problems.append(
                f"{name}: segment {k} restarts its time; appended after segment {k - 1}"
            )
        out.append(part)
    return _joined(out)


def _joined(parts: list[np.ndarray]) -> np.ndarray:
    """Segments' samples end to end (a single segment's as they are, not copied)."""
    return parts[0] if len(parts) == 1 else np.concatenate(parts)


def _build_channels(
    rec: Recording,
    segments: list[Segment],
    tables: list[list[np.ndarray]],
    x_columns: str,
    decimal: str,
) -> None:
    names = next((s.names for s in segments if s.names), None)
    joined: dict[int, dict[str, Any]] = {}
    for seg, table in zip(segments, tables, strict=True):
        if x_columns == "no" and table and np.isfinite(table[0]).any():
            raise DataError(
                f"{rec.path}: X_Columns = No, but the first field of the data rows of the "
                f"segment at line {seg.first_line} holds numbers, where LabVIEW leaves it empty: "
                "the header's columns would not line up with the data's; put an empty field "
                "(a separator) at the start of each row, or set X_Columns to One when that "
                "column is time"
            )
        for c, name, values, time in _segment_columns(seg, table, x_columns, seg.names or names):
            if c in joined:
                _same_channel(rec.path, segments[0], seg, c, joined[c]["name"], name, x_columns)
            entry = joined.setdefault(c, {"name": name, "data": [], "time": [], "samples": 0})
            entry["data"].append(values)
            entry["time"].append(time)
            entry["samples"] += int(_float(_header_value(seg, "Samples", c), ".") or 0)
    first = segments[0]
    for c, entry in joined.items():
        name = entry["name"]
        data = _joined(entry["data"])
        delta_x = _float(_header_value(first, "Delta_X", c), decimal)
        declared = 1.0 / delta_x if delta_x and delta_x > 0 else None
        time = None
        if all(t is not None for t in entry["time"]):
            time = _join_time(entry["time"], rec.problems, name)
            if np.isnan(time).any():
                rec.problems.append(f"{name}: its time column has empty cells; time ignored")
                time = None
        ch = SourceChannel(
            name=name,
            data=data,
            unit=_header_value(first, "Y_Unit_Label", c),
            sample_rate_hz=declared,
            time_s=time,
            time_column=None if time is None else "X_Value",
            properties={"declared_rate_hz": declared, "declared_samples": entry["samples"]},
        )
        ch.properties["local_start_time"] = _local_time(
            _header_value(first, "Date", c), _header_value(first, "Time", c)
        )
        _check_channel(rec, ch, entry["samples"])
        rec.channels.append(ch)
        if time is not None and x_columns == "one":
            rec.time_columns.setdefault("X_Value", time)


def _same_channel(
    path: Path, first: Segment, seg: Segment, c: int, name: str, seg_name: str, x_columns: str
) -> None:
    """A later segment's column ``c`` is joined to the first segment's only when it is the
    same channel in the same unit (and, without time columns, at the same Delta_X): joined
    otherwise, its samples would be read as another channel, in the first segment's unit or
    at its rate."""
    said: list[tuple[str, str | None, str | None]] = [("name", name, seg_name)]
    for key in ("Y_Unit_Label", "Delta_X") if x_columns == "no" else ("Y_Unit_Label",):
        said.append((key, _header_value(first, key, c), _header_value(seg, key, c)))
    for key, before, now in said:
        if (
            before is not None
            and now is not None
            and before != now
            and not _same_number(before, now)
        ):
            raise DataError(
                f"{path}: the segment at line {seg.first_line} gives column {c} the {key} "
                f"{now!r}, the segment at line {first.first_line} {before!r}: its samples "
                "cannot be joined to the first segment's as one channel; split the file at "
                f"line {seg.first_line} and ingest each part into a run of its own"
            )


def _same_number(a: str, b: str) -> bool:
    x, y = _float(a, ","), _float(b, ",")
    return x is not None and x == y


def _check_channel(rec: Recording, ch: SourceChannel, declared_samples: int) -> None:
    if not ch.data.size:
        rec.problems.append(f"{ch.name}: the channel is empty")
        return
    if declared_samples and declared_samples > ch.data.size and not ends_with_line_break(rec.path):
        rec.partial = True  # the file was cut short, inside a line
        rec.problems.append(
            f"{ch.name}: the header says Samples = {declared_samples} but the data holds only "
            f"{ch.data.size} samples: the file is cut short, the run is partial"
        )
    elif declared_samples and declared_samples != ch.data.size:
        rec.problems.append(
            f"{ch.name}: the header says Samples = {declared_samples} but the data holds "
            f"{ch.data.size} samples; the data is trusted"
        )
    gaps = int(np.isnan(ch.data).sum())
    if gaps:
        rec.problems.append(f"{ch.name}: {gaps} empty or non-numeric cells inside the data")
    if ch.time_s is not None:
        _check_rate(rec, ch, ch.time_s)


def _check_rate(rec: Recording, ch: SourceChannel, time_s: Samples) -> None:
    """Compare a header's Delta_X with the time column; the time column wins."""
    declared = ch.properties.get("declared_rate_hz")
    steps = time_steps(time_s)
    if steps.first_non_increasing is not None:
        return  # the ingest refuses it, naming the sample
    measured = regular_rate_hz(time_s, steps)
    ch.sample_rate_hz = measured
    if measured is None:
        rec.problems.append(f"{ch.name}: irregular sampling; the real time column is kept")
    elif declared and abs(measured - declared) > RATE_DISAGREEMENT * declared:
        rec.problems.append(
            f"{ch.name}: the header's Delta_X gives {declared:.6g} Hz but the time column "
            f"steps at {measured:.6g} Hz; the time column is trusted"
        )


def _adopt_time_column(rec: Recording, hint: str | None) -> None:
    """Without X columns, a channel named like time (or the one asked for) becomes the time."""
    if any(ch.time_s is not None for ch in rec.channels):
        return
    for ch in list(rec.channels):
        wanted = ch.name == hint if hint else looks_like_time(ch.name)
        if not wanted or ch.data.size < 2 or first_non_increasing(ch.data) is not None:
            continue
        rec.channels.remove(ch)
        rec.time_columns[ch.name] = ch.data
        rec.notes.append(f"column {ch.name!r} holds time: it is the other channels' time column")
        for other in rec.channels:
            if other.data.size:
                other.time_s, other.time_column = ch.data, ch.name
                _check_rate(rec, other, ch.data[: other.data.size])
        return


def read_lvm(path: Path, **hints: str | None) -> Recording:
    """Read an LVM file into a Recording (data in file units).

    ``time_column`` (hint) names a channel holding time when the file has no X column.
    """
    path = Path(path)
    with reading(path), open(path, "rb") as raw:
        fh = lines_by_line_feed(raw)
        return _read(path, TextFile(fh, encoding(fh)), hints)


def _read(path: Path, file: TextFile, hints: dict[str, str | None]) -> Recording:
    head = [line for _, (_, line, _) in zip(range(40), file.lines(0), strict=False)]
    if not any(line.strip() for line in head):
        raise DataError(f"{path}: the file is empty")
    if not head[0].startswith(MAGIC):
        raise DataError(f"{path}: not an LVM file (the first line is not {MAGIC!r})")
    sep = separator(head)
    header, start, line_no = file_header(path, file, sep)
    decimal = "," if header.get("Decimal_Separator", ".") == "," else "."
    x_columns = header.get("X_Columns", "One").strip().lower()
    segments = [s for s in read_segments(path, file, start, line_no, sep) if s.rows]
    if not segments:
        raise DataError(f"{path}: the LVM file holds a header but no data rows")
    tables = [_parse_rows(path, file, seg, sep, decimal) for seg in segments]
    rec = Recording(path=path, format="lvm", channels=[])
    check_segment_rows(path, file, segments, tables, sep, rec)
    rec.properties = {k: v for k, v in header.items() if k != "Separator"}
    rec.properties["local_start_time"] = _local_time(header.get("Date"), header.get("Time"))
    if len(segments) > 1:
        rec.notes.append(f"{len(segments)} segments: their channels are joined end to end")
    _build_channels(rec, segments, tables, x_columns, decimal)
    _adopt_time_column(rec, hints.get("time_column"))
    if not any(ch.data.size for ch in rec.channels):
        sep_name = {"\t": "Tab", ",": "Comma"}.get(sep, repr(sep))
        raise DataError(
            f"{path}: the LVM file holds no channel with data (read with the separator "
            f"{sep_name} and the decimal mark {decimal!r}, as its header says: a header "
            "that does not match the rows gives no numbers)"
        )
    return rec
