"""Text recordings (CSV, LVM) read as they go: an encoding checked block by block, lines read
from a byte offset, a line searched for block by block, the first and last lines of a byte
range, and a byte range handed to pandas as a file of its own. No text file is held whole.
Lines that end in a carriage return alone (classic Mac OS) can be read as line feeds.
"""

from __future__ import annotations

import codecs
import io
import re
from collections.abc import Iterator
from typing import TYPE_CHECKING, BinaryIO

if TYPE_CHECKING:
    from _typeshed import WriteableBuffer

CHUNK_BYTES = 1 << 20
"""What is read at a time, and how much of a range's start and end is sampled."""


def decodes(fh: BinaryIO, encoding: str) -> bool:
    """Whether the whole open binary file decodes in ``encoding`` (read block by block)."""
    fh.seek(0)
    decoder = codecs.getincrementaldecoder(encoding)()
    try:
        for block in iter(lambda: fh.read(CHUNK_BYTES), b""):
            decoder.decode(block)
        decoder.decode(b"", final=True)
    except UnicodeDecodeError:
        return False
    finally:
        fh.seek(0)
    return True


class TextFile:
    """An open binary file read as text in ``encoding`` (undecodable bytes replaced)."""

    def __init__(self, fh: BinaryIO, encoding: str) -> None:
        self.fh, self.encoding = fh, encoding
        self.size = fh.seek(0, io.SEEK_END)
        fh.seek(0)
        self.head_codec = encoding
        self.tail_codec = encoding.replace("-sig", "")  # a byte-order mark is at the start only
        if encoding == "utf-16":
            self.tail_codec = "utf-16-le" if fh.read(2) == b"\xff\xfe" else "utf-16-be"
            fh.seek(0)

    def lines(self, offset: int) -> Iterator[tuple[int, str, int]]:
        """(offset, text without its line break, offset of the next line) from ``offset``."""
        self.fh.seek(offset)
        while offset < self.size:
            raw = self.fh.readline()
            start, offset = offset, offset + len(raw)
            codec = self.head_codec if start == 0 else self.tail_codec
            yield start, raw.decode(codec, errors="replace").rstrip("\r\n"), offset
            self.fh.seek(offset)

    def find_line(self, pattern: re.Pattern[bytes], offset: int) -> tuple[int, int]:
        """The offset of the first line from ``offset`` that ``pattern`` matches from the line
        break before it (the file's size when none does), and how many lines come before it."""
        lines = 0
        self.fh.seek(offset)
        while offset < self.size:
            block = self.fh.read(CHUNK_BYTES)
            cut = block.rfind(b"\n") + 1 if len(block) == CHUNK_BYTES else len(block)
            block = block[: cut or len(block)]
            match = pattern.search(b"\n" + block)  # the block starts a line
            if match:
                return offset + match.start(), lines + block.count(b"\n", 0, match.start())
            lines += block.count(b"\n")
            offset += len(block)
            self.fh.seek(offset)
        return self.size, lines

    def sample(self, start: int, end: int) -> tuple[list[str], list[str] | None]:
        """The lines of the bytes ``start`` to ``end`` when they are few (and None); else the
        first lines and the last lines, those cut at the sample's edges left out."""
        codec = self.head_codec if start == 0 else self.tail_codec
        self.fh.seek(start)
        if end - start <= 2 * CHUNK_BYTES:
            return self.fh.read(end - start).decode(codec, errors="replace").splitlines(), None
        head = self.fh.read(CHUNK_BYTES).decode(codec, errors="replace").splitlines()[:-1]
        tail_start = end - CHUNK_BYTES
        self.fh.seek(tail_start - tail_start % 2)  # UTF-16 code units are 2 bytes
        tail = self.fh.read(end - tail_start + tail_start % 2)
        return head, tail.decode(self.tail_codec, errors="replace").splitlines()[1:]

    def range(self, start: int, end: int) -> io.BufferedReader:
        """The bytes ``start`` to ``end`` as a binary file of their own (for pandas)."""
        return io.BufferedReader(_Range(self.fh, start, end), CHUNK_BYTES)


class _Range(io.RawIOBase):
    """Bytes ``start`` to ``end`` of an open file."""

    def __init__(self, fh: BinaryIO, start: int, end: int) -> None:
        self.fh, self.pos, self.end = fh, start, end

    def readable(self) -> bool:
        return True

    def readinto(self, buffer: WriteableBuffer) -> int:
        view = memoryview(buffer).cast("B")
        count = min(len(view), self.end - self.pos)
        if count <= 0:
            return 0
        self.fh.seek(self.pos)
        data = self.fh.read(count)
        view[: len(data)] = data
        self.pos += len(data)
        return len(data)


class _CarriageReturns(io.RawIOBase):
    """An open binary file with each carriage return read as a line feed: the same bytes at
    the same offsets otherwise."""

    def __init__(self, fh: BinaryIO) -> None:
        self.fh = fh

    def readable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def seek(self, offset: int, whence: int = io.SEEK_SET) -> int:
        return int(self.fh.seek(offset, whence))

    def tell(self) -> int:
        return int(self.fh.tell())

    def readinto(self, buffer: WriteableBuffer) -> int:
        view = memoryview(buffer).cast("B")
        data = self.fh.read(len(view)).replace(b"\r", b"\n")
        view[: len(data)] = data
        return len(data)


def lines_by_line_feed(fh: BinaryIO) -> BinaryIO:
    """The open binary file as it is, or, when its lines end in a carriage return alone (its
    first megabyte holds carriage returns and no line feed; LabVIEW on classic Mac OS), read
    with line feeds instead, so that lines, offsets and pandas see the usual line breaks.
    UTF-16 files are left as they are (a carriage return byte may belong to a character)."""
    head = fh.read(CHUNK_BYTES)
    fh.seek(0)
    if b"\n" in head or b"\r" not in head or head.startswith((b"\xff\xfe", b"\xfe\xff")):
        return fh
    return io.BufferedReader(_CarriageReturns(fh), CHUNK_BYTES)
