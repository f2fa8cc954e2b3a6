"""Delimited text (CSV, TSV, whitespace-separated .txt/.dat exports).

The reader sniffs the delimiter (``,`` ``;`` tab ``|`` or runs of spaces), the decimal comma,
a header line (and a units line under it) and removes a byte-order mark. Column headings keep
their text as the address (``"Acceleration (m/s^2)"``); a recognised unit suffix, ``(...)`` or
``[...]``, is the column's unit and the bare name is an alias. Duplicated headings become
``x``, ``x.1``...; blank columns are dropped; ragged columns end where their data ends.
Headerless files name their columns ``"1"``, ``"2"``... (counting from 1).

Columns named like time (``Time``, ``t [s]``, ``Timed``...) are time columns, and each data
column takes the nearest time column on its left (several runs side by side in one file keep
their own time); the ``time_column`` hint overrides that. Irregular time columns are kept as
they are and reported.

The reader looks at the file's first and last megabyte only (header, delimiter, decimal mark,
column count); pandas parses the data rows from the file itself, a chunk of rows at a time
(``base.parse_columns``), so no text is held whole and the file costs its numbers.
"""

from __future__ import annotations

import csv
import re
from pathlib import Path
from typing import BinaryIO

import numpy as np

from pipeline.errors import DataError
from pipeline.formats.base import (
    Columns,
    Recording,
    SourceChannel,
    looks_like_time,
    parse_columns,
    ragged_end,
    reading,
    regular_rate_hz,
    rows_at_most,
    time_steps,
    unique_names,
)
from pipeline.formats.text_checks import cut_last_line, drop_last_row, refuse_extra_fields
from pipeline.formats.textfile import TextFile, decodes
from pipeline.units import parse_unit, split_unit_suffix

DELIMITERS = (",", ";", "\t", "|")
_NUMBER = re.compile(r"^[+-]?(\d+([.,]\d*)?|[.,]\d+)([eE][+-]?\d+)?$|^[+-]?(nan|inf)$", re.I)
_DECIMAL_COMMA = re.compile(r"^[+-]?\d*,\d+([eE][+-]?\d+)?$")


def _encoding(fh: BinaryIO, notes: list[str]) -> str:
    """The file's text encoding: a byte-order mark's, else UTF-8 when every byte decodes as
    UTF-8, else Windows-1252."""
    head = fh.read(3)
    if head.startswith((b"\xff\xfe", b"\xfe\xff")):
        notes.append("UTF-16 byte-order mark: decoded as UTF-16")
        return "utf-16"
    if head.startswith(b"\xef\xbb\xbf"):
        notes.append("UTF-8 byte-order mark removed")
        return "utf-8-sig"
    if decodes(fh, "utf-8"):
        return "utf-8"
    notes.append("not UTF-8: decoded as Windows-1252")
    return "cp1252"


def _sniff_delimiter(lines: list[str]) -> str:
    sample = lines[:50]
    best, best_score = r"\s+", 0
    for delim in DELIMITERS:
        counts = [line.count(delim) for line in sample]
        mode = max(set(counts), key=counts.count)
        if mode == 0:
            continue
        score = counts.count(mode) * 10 + mode
        if score > best_score:
            best, best_score = delim, score
    return best


def _split(line: str, delim: str) -> list[str]:
    if delim == r"\s+":
        cells = line.strip().split()
    else:  # quoted cells may hold the delimiter: "Accel, x (g)"
        cells = next(csv.reader([line], delimiter=delim), [])
    return [c.strip().strip('"').strip() for c in cells]


def _is_number(cell: str) -> bool:
    return bool(_NUMBER.match(cell))


def _header_rows(lines: list[str], delim: str) -> tuple[list[str] | None, list[str] | None]:
    """The heading line and a units line under it, when the file has them."""
    first = _split(lines[0], delim)
    if delim == r"\s+":  # "acc [g]" split at its space: join the unit back to its name
        merged: list[str] = []
        for cell in first:
            if merged and cell[:1] in "([" and cell[-1:] in ")]":
                merged[-1] = f"{merged[-1]} {cell}"
            else:
                merged.append(cell)
        first = merged
    if all(_is_number(c) for c in first if c):
        return None, None
    if len(lines) > 1:
        second = _split(lines[1], delim)
        cells = [c for c in second if c]
        if cells and not any(_is_number(c) for c in cells):
            if any(parse_unit(c.strip("()[]")) for c in cells):
                return first, second
    return first, None


def _decimal(lines: list[str], delim: str) -> str:
    if delim == ",":
        return "."
    cells = [c for line in lines[:50] for c in _split(line, delim) if c]
    comma = sum(bool(_DECIMAL_COMMA.match(c)) for c in cells)
    return "," if comma and comma >= sum("." in c for c in cells) else "."


def _table(
    path: Path,
    encoding: str,
    skip: int,
    body: list[str],
    tail: list[str] | None,
    delim: str,
    decimal: str,
) -> Columns:
    """The data rows, parsed by pandas from the file after its first ``skip`` lines (``body``
    and ``tail`` are the sampled lines of those rows: their first and last)."""
    last = body if tail is None else tail
    if not any(line.strip() for line in body + last):
        raise DataError(f"{path}: the file holds a header but no data rows")
    ncols = max(len(_split(line, delim)) for line in body[:1000] + last[-1000:])
    rows = rows_at_most(path.stat().st_size, body + last)
    try:
        with reading(path):
            return parse_columns(
                path, sep=delim, ncols=ncols, decimal=decimal, encoding=encoding, skip=skip,
                rows_hint=rows,
            )  # fmt: skip
    except ValueError as exc:  # pandas's ParserError is one
        raise DataError(f"{path}: the data rows cannot be parsed ({exc})") from None


def read_csv(path: Path, **hints: str | None) -> Recording:
    """Read delimited text into a Recording (data in file units).

    ``time_column`` (hint) names the column holding time for every channel.
    """
    path = Path(path)
    rec = Recording(path=path, format="csv", channels=[])
    with reading(path), open(path, "rb") as fh:
        encoding = _encoding(fh, rec.notes)
        lines, tail = TextFile(fh, encoding).sample(0, path.stat().st_size)
    lead = 0  # blank and comment lines above the header
    while lead < len(lines) and (not lines[lead].strip() or lines[lead].lstrip()[:1] == "#"):
        lead += 1
    lines = lines[lead:]
    if not lines:
        raise DataError(f"{path}: the file is empty")
    delim = _sniff_delimiter(lines)
    heading, units_row = _header_rows(lines, delim)
    decimal = _decimal(lines[1 if heading else 0 :], delim)
    if decimal == ",":
        rec.notes.append("decimal commas")
    skip = (heading is not None) + (units_row is not None)
    table = _table(path, encoding, lead + skip, lines[skip:], tail, delim, decimal)
    body = [line for line in lines[skip:] if line.strip()]
    width = len(heading) if heading else len(_split(body[0], delim)) if body else 0
    refuse_extra_fields(
        path, table, width, encoding, lead + skip, "the header" if heading else "the first row"
    )
    cut = cut_last_line(path, tail or lines[skip:], lambda line: _split(line, delim))
    if cut is not None and table.rows:
        table = drop_last_row(table)
        rec.partial = True
        rec.problems.append(f"the file ends inside its last line ({cut}): that row is dropped")
    rec.properties = {"delimiter": "whitespace" if delim == r"\s+" else delim, "decimal": decimal}
    _columns(rec, table, heading, units_row, hints.get("time_column"))
    if not any(ch.data.size for ch in rec.channels):
        text = [n for n in rec.notes if n.endswith("holds text, not numbers: left out")]
        said = f" ({'; '.join(text)}; numbers are read as 1.5, -2e-3 or 1,5)" if text else ""
        raise DataError(f"{path}: no numeric column with data{said}")
    return rec


def _names(heading: list[str] | None, ncols: int, rec: Recording) -> list[str]:
    if heading is None:
        rec.notes.append("no header line: columns are named by position, '1', '2', ...")
        return [str(i + 1) for i in range(ncols)]
    names = [*heading, *[""] * (ncols - len(heading))][:ncols]
    filled = [n if n else f"column {i + 1}" for i, n in enumerate(names)]
    filled, notes = unique_names(filled)
    rec.notes.extend(notes)
    return [f if names[i] else "" for i, f in enumerate(filled)]


def _columns(
    rec: Recording,
    table: Columns,
    heading: list[str] | None,
    units_row: list[str] | None,
    time_hint: str | None,
) -> None:
    ncols = len(table.values)
    names = _names(heading, ncols, rec)
    parsed: list[tuple[str, str, str | None, np.ndarray]] = []
    for c in range(ncols):
        values, bad = ragged_end(table.values[c]), table.text[c]
        name = names[c] or f"column {c + 1}"
        if not names[c] and not values.size:
            rec.notes.append(f"blank column {c + 1} dropped")
            continue
        base, unit = split_unit_suffix(name)
        if units_row and c < len(units_row) and units_row[c]:
            below = units_row[c].strip("()[]")
            if unit and parse_unit(unit) != parse_unit(below):  # which one holds is unknown
                raise DataError(
                    f"{rec.path}: column {name!r}: its heading gives the unit {unit!r}, the "
                    f"units line under it {below!r}; fix the one that is wrong in the file"
                )
            unit = below
        if bad and not np.isfinite(values).any():
            rec.notes.append(f"column {name!r} holds text, not numbers: left out")
            continue
        if bad:
            rec.problems.append(f"{name}: {bad} cells are not numbers (read as empty)")
        parsed.append((name, base, unit, values))
    _bind_time(rec, parsed, time_hint)


def _is_time(name: str, base: str, unit: str | None, hint: str | None) -> bool:
    if hint:
        return hint in (name, base)
    parsed = parse_unit(unit)
    return (
        looks_like_time(base)
        or looks_like_time(name)
        or (parsed is not None and parsed.quantity == "time")
    )


def _bind_time(
    rec: Recording, parsed: list[tuple[str, str, str | None, np.ndarray]], hint: str | None
) -> None:
    times: list[tuple[int, str]] = []
    for i, (name, base, unit, values) in enumerate(parsed):
        if _is_time(name, base, unit, hint):
            time_unit = parse_unit(unit)
            factor = time_unit.factor if time_unit else 1.0
            rec.time_columns[name] = values * factor if factor != 1.0 else values
            times.append((i, name))
    if hint and not times:
        known = ", ".join(repr(p[0]) for p in parsed)
        raise DataError(f"{rec.path}: time column {hint!r} not found; the file holds: {known}")
    for i, (name, base, unit, values) in enumerate(parsed):
        if name in rec.time_columns:
            continue
        ch = SourceChannel(name=name, data=values, unit=unit, aliases=(base,) if base else ())
        left = [t for t in times if t[0] < i]
        own = None
        if times:
            own = times[0] if hint or not left else left[-1]
        if own is not None:
            ch.time_column = own[1]
            ch.time_s = rec.time_columns[own[1]]
            _check_time(rec, ch)
        if not values.size:
            rec.problems.append(f"{name}: the column is empty")
        elif np.isnan(values).any():
            gaps = int(np.isnan(values).sum())
            rec.problems.append(f"{name}: {gaps} empty cells inside the data")
        rec.channels.append(ch)


def _check_time(rec: Recording, ch: SourceChannel) -> None:
    assert ch.time_s is not None  # set by the caller (_bind_time)
    time_s = ch.time_s[: ch.data.size]
    steps = time_steps(time_s)
    if np.isnan(time_s).any() or steps.first_non_increasing is not None:
        return  # the ingest refuses it, naming the sample
    ch.sample_rate_hz = regular_rate_hz(time_s, steps)
    if ch.sample_rate_hz is None and time_s.size >= 3:
        rec.problems.append(
            f"{ch.name}: irregular sampling (steps {steps.low:.6g} to {steps.high:.6g} s, "
            f"mean rate {(time_s.size - 1) / (time_s[-1] - time_s[0]):.6g} Hz); the real "
            f"time column {ch.time_column!r} is kept, nothing is resampled"
        )
