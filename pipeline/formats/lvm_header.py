"""An LVM file's headers and segments, located in the file (:mod:`pipeline.formats.lvm`
reads their rows into channels): the encoding, the separator, the file header up to
``***End_of_Header***``, then each segment's channel header, its line of column names and the
byte range of its data rows, found by the next line that starts a segment header and sampled,
not read."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

from pipeline.errors import DataError
from pipeline.formats.textfile import TextFile, decodes

MAGIC = "LabVIEW Measurement"
END = "***End_of_Header***"
SEGMENT_KEYS = {
    "Channels",
    "Samples",
    "Date",
    "Time",
    "Y_Unit_Label",
    "X_Dimension",
    "X0",
    "Delta_X",
    "Notes",
    "Test_Name",
    "Test_Numbers",
    "Test_Series",
    "UUT_Name",
    "UUT_M/N",
    "UUT_S/N",
}


@dataclass
class Segment:
    header: dict[str, list[str]] = field(default_factory=dict)
    names: list[str] | None = None
    rows: tuple[int, int] | None = None  # the data rows' byte range in the file
    first_line: int = 0
    sample: list[str] = field(default_factory=list)  # the first and last rows, as text


def encoding(fh: BinaryIO) -> str:
    """UTF-8 (with or without a byte-order mark) when every byte decodes as such, else
    Windows-1252, else Latin-1 (which decodes anything)."""
    return next((e for e in ("utf-8-sig", "cp1252") if decodes(fh, e)), "latin-1")


def separator(lines: list[str]) -> str:
    for line in lines[:40]:
        match = re.match(r"Separator[\t,](\w+)", line)
        if match:
            return "," if match.group(1).lower() == "comma" else "\t"
    return "\t" if any("\t" in line for line in lines[:40]) else ","


def file_header(path: Path, file: TextFile, sep: str) -> tuple[dict[str, str], int, int]:
    """The file header's keys, and the byte offset and line number where it ends."""
    header: dict[str, str] = {}
    for line_no, (_, line, after) in enumerate(file.lines(0), start=1):
        fields = line.split(sep)
        if fields[0].strip() == END:
            return header, after, line_no
        if len(fields) > 1:
            header[fields[0].strip()] = fields[1].strip()
    raise DataError(f"{path}: LVM file header never ends (no {END} line): the file is truncated")


def _key_lines(sep: str) -> re.Pattern[bytes]:
    """A line whose first field is a segment-header key: the end of a segment's data rows."""
    keys = b"|".join(re.escape(k.encode()) for k in sorted([*SEGMENT_KEYS, MAGIC]))
    lead = rb"[ ]*" if sep == "\t" else rb"[ \t]*"  # a leading tab is a field of its own
    # matched from the line break before the line: a pattern that starts with a literal is
    # searched for about 4 times faster than one anchored with ^
    return re.compile(rb"\n" + lead + rb"(?:" + keys + rb")[ \t]*(?:" + re.escape(sep.encode())
                      + rb"|\r?$)", re.MULTILINE)  # fmt: skip


def read_segments(path: Path, file: TextFile, start: int, line_no: int, sep: str) -> list[Segment]:
    """The segments after the file header (which ends at byte ``start``, line ``line_no``):
    headers read line by line, data rows located (up to the next line that starts a segment
    header) and sampled, not read."""
    segments: list[Segment] = []
    current: Segment | None = None
    in_header = False
    key_lines = _key_lines(sep)
    offset = start
    while offset < file.size:
        for at, line, _ in file.lines(offset):
            line_no += 1
            fields = line.split(sep)
            key = fields[0].strip()
            if not line.strip(sep + " \r"):
                continue
            if key == END:
                in_header = False
                continue
            if key == MAGIC:  # LabVIEW starts a file with it, once
                raise DataError(
                    f"{path}: line {line_no} starts a second LVM file header ({MAGIC!r}): two "
                    "recordings joined into one file? Its rows would be read as one run; split "
                    "the file at that line and ingest each part into a run of its own"
                )
            if (key in SEGMENT_KEYS or in_header) and not numeric(key) and key != "X_Value":
                if not in_header:
                    current = Segment(first_line=line_no)
                    segments.append(current)
                    in_header = True
                assert current is not None  # a header line follows its segment's first
                current.header[key] = [f.strip() for f in fields[1:]]
                continue
            if current is None or current.rows is not None:  # data without a channel header
                current = Segment(first_line=line_no)
                segments.append(current)
            in_header = False
            if current.names is None and _is_names_line(fields):
                current.names = [f.strip() for f in fields]
                continue
            offset, count = file.find_line(key_lines, at)
            current.rows = (at, offset)
            head, tail = file.sample(at, offset)
            current.sample = [r for r in head + (tail or []) if r.strip(sep + " \r")]
            line_no += count - 1
            break
        else:
            break
    return segments


def _is_names_line(fields: list[str]) -> bool:
    cells = [f.strip() for f in fields if f.strip()]
    return bool(cells) and (cells[0] == "X_Value" or not any(numeric(f) for f in cells))


def numeric(text: str) -> bool:
    try:
        float(text.replace(",", "."))
    except ValueError:
        return False
    return True
