"""Checks of delimited text rows that no parser makes: a row with a field too many (its values
shift into the wrong columns) and a last line cut by a truncated file (its last number is a
prefix of the true one). CSV files and LVM segments use them."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Protocol

import numpy as np

from pipeline.errors import DataError
from pipeline.formats.base import Columns, Recording
from pipeline.formats.textfile import TextFile

Split = Callable[[str], list[str]]


class Segment(Protocol):
    """What the row checks read of an LVM segment."""

    names: list[str] | None  # its line of column names
    rows: tuple[int, int] | None  # its data rows' byte range in the file
    first_line: int
    sample: list[str]  # its first and last rows, as text


def refuse_extra_fields(
    path: Path, table: Columns, width: int, encoding: str, skip: int, what: str
) -> None:
    """Refuse a data row with more fields than ``width`` (the header's columns), naming its
    line: the values after a stray separator or a decimal comma would land in the wrong
    column. Empty cells (a trailing separator) and text beyond ``width`` shift no number."""
    first = None
    for c in range(width, len(table.values)):
        filled = np.flatnonzero(~np.isnan(table.values[c]))
        if filled.size and (first is None or filled[0] < first):
            first = int(filled[0])
    if first is None:
        return
    number, line = _data_line(path, encoding, skip, first)
    raise DataError(
        f"{path}: line {number} has more fields than the {width} columns of {what} "
        f"({line.strip()[:80]!r}); a stray separator or a decimal comma would shift the values "
        "after it into the wrong columns: fix that line"
    )


def _data_line(path: Path, encoding: str, skip: int, row: int) -> tuple[int, str]:
    """The line number and text of data row ``row`` (blank lines are no rows)."""
    with open(path, encoding=encoding, errors="replace", newline=None) as fh:
        seen = -1
        for number, line in enumerate(fh, start=1):
            if number <= skip or not line.strip():
                continue
            seen += 1
            if seen == row:
                return number, line
    return skip + row + 1, ""


def cut_last_line(path: Path, last_lines: list[str], split: Split) -> str | None:
    """When the file ends inside its last line (no line break after it) and that line is
    evidently cut (fewer fields than the lines before it, an unfinished number, or fewer
    decimals than that column has on every other sampled line), the reason; else None."""
    if ends_with_line_break(path):
        return None
    lines = [line for line in last_lines if line.strip()]
    if len(lines) < 2:
        return None
    cells = split(lines[-1])
    others = [split(line) for line in lines[-200:-1]]
    width = min(len(c) for c in others)
    if len(cells) < width:
        return f"it has {len(cells)} fields where the lines before it have {width}"
    cell = cells[-1]
    if not cell or cell[-1] in "+-.eE":
        return f"its last number {cell!r} is unfinished"
    decimals = [_decimals(c[len(cells) - 1]) for c in others if len(c) >= len(cells)]
    if decimals and _decimals(cell) < min(decimals):
        return (
            f"its last number {cell!r} has {_decimals(cell)} decimals where every other line "
            f"has at least {min(decimals)}"
        )
    return None


def _decimals(cell: str) -> int:
    mantissa = cell.lower().split("e")[0]
    for mark in (".", ","):
        if mark in mantissa:
            return len(mantissa.split(mark)[-1])
    return 0


def ends_with_line_break(path: Path) -> bool:
    """Whether the file's last byte ends a line (a file cut at a random byte seldom does)."""
    with open(path, "rb") as fh:
        fh.seek(0, 2)
        size = fh.tell()
        fh.seek(max(0, size - 4))
        end = fh.read().rstrip(b"\x00")  # UTF-16: "\n\x00"
    return size == 0 or end.endswith((b"\n", b"\r"))


def drop_last_row(table: Columns) -> Columns:
    """The rows but the last (the cut one)."""
    rows = table.rows
    return Columns([v[: rows - 1] for v in table.values], table.text)


def check_segment_rows(
    path: Path,
    file: TextFile,
    segments: Sequence[Segment],
    tables: list[list[np.ndarray]],
    sep: str,
    rec: Recording,
) -> None:
    """Refuse a row of an LVM segment with more fields than its names line (a decimal comma in
    a comma-separated file shifts the columns after it); drop a last line the file ends inside
    (the run is partial)."""
    for seg, table in zip(segments, tables, strict=True):
        width = len(seg.names or ())
        if seg.names and seg.names[-1].strip() == "Comment":
            width -= 1  # LabVIEW's comment column holds text, never a number
        if seg.names and len(table) > width:
            columns = Columns(table, [0] * len(table))
            where = f"the names line of the segment at line {seg.first_line}"
            assert seg.rows is not None  # segments without data rows are dropped (lvm._read)
            skip = lines_before(path, seg.rows[0])
            refuse_extra_fields(path, columns, width, file.tail_codec, skip, where)
    cut = cut_last_line(path, segments[-1].sample, lambda line: line.split(sep))
    if cut is not None and tables[-1] and tables[-1][0].size:
        tables[-1][:] = drop_last_row(Columns(tables[-1], [0] * len(tables[-1]))).values
        rec.partial = True
        rec.problems.append(f"the file ends inside its last line ({cut}): that row is dropped")


def lines_before(path: Path, offset: int) -> int:
    with open(path, "rb") as fh:
        head = fh.read(offset)
    return head.count(b"\n") or head.count(b"\r")


def field_count(file: TextFile, seg: Segment, sep: str) -> int:
    """The most fields any of the segment's rows holds (the whole range read block by block)."""
    separator = sep.encode()
    assert seg.rows is not None  # segments without data rows are dropped (lvm._read)
    return max((line.count(separator) for line in file.range(*seg.rows)), default=0) + 1
