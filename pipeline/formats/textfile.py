"""Text recordings (CSV, LVM) read as they go: an encoding checked block by block, lines read
from a byte offset, a line searched for block by block, the first and last lines of a byte
range, and a byte range handed to pandas as a file of its own. No text file is held whole.
"""

from __future__ import annotations

import codecs
import io
import re
from collections.abc import Iterator
from typing import Any

CHUNK_BYTES = 1 << 20
"""What is read at a time, and how much of a range's start and end is sampled."""


def decodes(fh: Any, encoding: str) -> bool:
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

    def __init__(self, fh: Any, encoding: str) -> None:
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

    def __init__(self, fh: Any, start: int, end: int) -> None:
        self.fh, self.pos, self.end = fh, start, end

    def readable(self) -> bool:
        return True

    def readinto(self, buffer: Any) -> int:
        count = min(len(buffer), self.end - self.pos)
        if count <= 0:
            return 0
        self.fh.seek(self.pos)
        data = self.fh.read(count)
        buffer[: len(data)] = data
        self.pos += len(data)
        return len(data)
