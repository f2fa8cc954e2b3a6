"""Readers of foreign recordings: TDMS, LVM, CSV / delimited text, and Parquet (for inspect).

``read_recording(path, **hints)`` looks at the file's first bytes (and then its suffix) to pick
the reader; each returns a :class:`~pipeline.formats.base.Recording` in file units.
Hints: ``time_column`` (a column holding time, for LVM and CSV).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from pipeline.errors import DataError, UnknownFormatError
from pipeline.formats.base import Recording, SourceChannel, reading, require_regular_file
from pipeline.formats.csv import read_csv
from pipeline.formats.lvm import read_lvm
from pipeline.formats.parquet import read_parquet
from pipeline.formats.tdms import read_tdms

__all__ = ["FORMATS", "Recording", "SourceChannel", "read_recording", "sniff_format"]

FORMATS = ("tdms", "lvm", "csv", "parquet")
TEXT_SUFFIXES = {".csv", ".tsv", ".txt", ".dat", ".asc", ".prn"}


def sniff_format(path: Path) -> str:
    """The format of ``path`` from its content, falling back on its suffix."""
    path = Path(path)
    require_regular_file(path)
    with reading(path), open(path, "rb") as fh:
        head = fh.read(4096)
    if not head.strip():
        raise DataError(f"{path}: the file is empty")
    if not head.strip(b"\x00") and not _any_data(path):
        raise DataError(
            f"{path}: the file holds only zero bytes (preallocated or never written); it holds "
            "no recording"
        )
    if head.startswith(b"TDSm"):
        return "tdms"
    if head.startswith(b"PAR1"):
        return "parquet"
    text = head.lstrip(b"\xef\xbb\xbf")
    if text.startswith(b"LabVIEW Measurement"):
        return "lvm"
    suffix = path.suffix.lower()
    if suffix in (".tdms", ".tdms_index"):
        return "tdms"  # the reader says what is wrong with it
    if suffix == ".lvm":
        return "lvm"
    if suffix in TEXT_SUFFIXES or _looks_like_text(head):
        return "csv"
    raise UnknownFormatError(
        f"{path}: unknown format: not TDMS, LVM, Parquet or delimited text "
        f"(first bytes {head[:8]!r}); convert it to CSV with a time column, or to TDMS"
    )


def _any_data(path: Path) -> bool:
    """Whether a file that starts with zero bytes holds anything else: a sparse file's holes
    are skipped (SEEK_DATA), so a 20 GB empty one is judged at once."""
    import os

    with open(path, "rb") as fh:
        fd = fh.fileno()
        size = os.fstat(fd).st_size
        offset = 0
        while offset < size:
            try:
                offset = os.lseek(fd, offset, getattr(os, "SEEK_DATA", os.SEEK_SET))
            except OSError:  # ENXIO: no data after offset (only holes)
                return False
            block = os.pread(fd, 1 << 20, offset)
            if not block:
                return False
            if block.strip(b"\x00"):
                return True
            offset += len(block)
    return False


def _looks_like_text(head: bytes) -> bool:
    if b"\x00" in head and not head.startswith((b"\xff\xfe", b"\xfe\xff")):
        return False
    try:
        head.decode("utf-8")
    except UnicodeDecodeError as exc:
        return exc.start >= len(head) - 4  # a character cut at the end of the sample
    return True


def _reader(fmt: str) -> Callable[..., Recording]:
    if fmt == "tdms":
        return read_tdms
    if fmt == "lvm":
        return read_lvm
    if fmt == "parquet":
        return read_parquet
    return read_csv


def read_recording(path: str | Path, **hints: str | None) -> Recording:
    """Read any supported recording. Raises UnknownFormatError or DataError naming the file."""
    path = Path(path)
    return _reader(sniff_format(path))(path, **hints)
