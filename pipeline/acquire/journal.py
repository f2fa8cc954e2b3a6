"""The acquisition journal: every chunk read is on disk before the next read starts.

A run that is recording lives in ``raw/<campaign>/.journal/<run>/``:

``manifest.json``
    What the run is (campaign, run, channels, their metadata, the raw metadata document, the
    rates) and its state: ``acquiring`` while it records, then ``complete`` or ``partial``.
    Written atomically (temporary file, fsync, rename), so it is always whole.
``journal.bin``
    A 16-byte file header (``APTMDJNL``, format version, channel count), then one record per
    chunk: a 24-byte header (``CHNK``, channel count, sample count, overload bit mask, CRC-32 of
    the payload) and the payload, channels x samples float64 in C order (m/s^2). Each record is
    written, flushed and fsynced before the next read. A record cut short by a crash or a power
    cut fails its length or CRC check and is dropped on reading: it had not been fsynced, so
    nothing that was acknowledged is lost.
"""

from __future__ import annotations

import collections
import contextlib
import json
import os
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.atomic import fsync_dir, write_json_atomic
from pipeline.errors import DataError, StageError

LOCK_NAME = "lock"
MANIFEST_NAME = "manifest.json"
JOURNAL_NAME = "journal.bin"
FILE_MAGIC = b"APTMDJNL"
FORMAT_VERSION = 1
FILE_HEADER = struct.Struct("<8sII")
RECORD_MAGIC = b"CHNK"
RECORD_HEADER = struct.Struct("<4sIIQI")
STATES = ("acquiring", "complete", "partial")
MAX_CHANNELS = 64  # the overload mask is a 64-bit word


class DamagedJournalError(DataError):
    """A journal damaged in its middle: intact records follow a damaged one."""


@contextlib.contextmanager
def journal_lock(folder: Path) -> Iterator[None]:
    """Hold the journal folder's lock: the recording process holds it from the manifest to the
    finished Parquet file, a recovery while it finalises. The operating system releases it when
    the holder dies (even by SIGKILL), so a leftover journal is never locked. (Where ``fcntl``
    does not exist, on Windows, this lock is skipped.)"""
    try:
        import fcntl
    except ImportError:
        yield
        return
    fd = os.open(Path(folder) / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise StageError(
                f"{folder}: another aptmd process is recording or finalising this run; "
                "wait for it to finish"
            ) from None
        yield
    finally:
        os.close(fd)


def journal_is_live(folder: Path) -> bool:
    """Whether a process holds the journal's lock: a recording (or a finalisation) in progress,
    as opposed to a journal left by an interrupted one. False where locks do not exist."""
    try:
        import fcntl
    except ImportError:
        return False
    try:
        fd = os.open(Path(folder) / LOCK_NAME, os.O_RDONLY)
    except OSError:  # no lock file yet (the recording is starting) or no folder
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)  # closing releases a lock taken here
    return False


def write_manifest(folder: Path, manifest: dict[str, Any]) -> None:
    """Write ``manifest.json`` atomically (a reader sees the old or the new one, never half)."""
    if manifest.get("state") not in STATES:
        raise ValueError(f"journal state must be one of {STATES}, not {manifest.get('state')!r}")
    write_json_atomic(folder / MANIFEST_NAME, manifest)


def read_manifest(folder: Path) -> dict[str, Any]:
    """Read a journal's manifest; a missing or damaged one is a DataError naming the file."""
    path = folder / MANIFEST_NAME
    try:
        manifest = json.loads(path.read_text())
    except FileNotFoundError:
        raise DataError(f"{path}: no journal manifest; this folder holds no recording") from None
    except (OSError, ValueError) as exc:
        raise DataError(f"{path}: unreadable journal manifest ({exc})") from None
    if not isinstance(manifest, dict) or manifest.get("state") not in STATES:
        raise DataError(f"{path}: not a journal manifest (no valid 'state')")
    return manifest


class JournalWriter:
    """Append chunks to ``journal.bin``, each one fsynced before ``append`` returns."""

    def __init__(self, folder: Path, n_channels: int) -> None:
        if not 1 <= n_channels <= MAX_CHANNELS:
            raise ValueError(f"a journal holds 1 to {MAX_CHANNELS} channels, not {n_channels}")
        self.folder = Path(folder)
        self.path = self.folder / JOURNAL_NAME
        self.n_channels = n_channels
        self.samples = 0
        self.folder.mkdir(parents=True, exist_ok=True)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_APPEND, 0o644)
        try:
            self._write_all(FILE_HEADER.pack(FILE_MAGIC, FORMAT_VERSION, n_channels))
            os.fsync(self._fd)
            fsync_dir(self.folder)
        except BaseException:
            os.close(self._fd)
            raise

    def _write_all(self, data: bytes | memoryview) -> None:
        view = memoryview(data).cast("B")
        while view:
            written = os.write(self._fd, view)
            view = view[written:]

    def append(self, data: np.ndarray, overload_mask: int = 0) -> None:
        """Journal one chunk (channels x samples, float64) durably.

        Raises ``OSError`` (a full disk: ``errno.ENOSPC``) when the chunk cannot be stored; what
        was appended before stays readable.
        """
        block = np.ascontiguousarray(data, dtype=np.float64)
        if block.ndim != 2 or block.shape[0] != self.n_channels:
            raise ValueError(
                f"a chunk must be {self.n_channels} channels x samples, not shape {block.shape}"
            )
        payload = block.data.cast("B")
        header = RECORD_HEADER.pack(
            RECORD_MAGIC, self.n_channels, block.shape[1], overload_mask, zlib.crc32(payload)
        )
        self._write_all(header)
        self._write_all(payload)
        os.fsync(self._fd)
        self.samples += block.shape[1]

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1

    def __enter__(self) -> JournalWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass
class JournalContents:
    """What a scan of ``journal.bin`` found: record count, samples and any damaged tail."""

    n_channels: int
    records: int = 0
    samples: int = 0
    dropped_bytes: int = 0
    overload_chunks: list[int] = field(default_factory=list)
    overload_first_sample: list[int | None] = field(default_factory=list)


def open_journal(folder: Path) -> tuple[Any, int]:
    """Open ``journal.bin`` and check its file header; return (file, channel count)."""
    path = Path(folder) / JOURNAL_NAME
    try:
        fh = open(path, "rb")  # the caller closes it
    except FileNotFoundError:
        raise DataError(f"{path}: no journal file; nothing was recorded") from None
    head = fh.read(FILE_HEADER.size)
    if len(head) < FILE_HEADER.size:
        fh.close()
        raise DataError(f"{path}: the journal header is incomplete; nothing was recorded")
    magic, version, n_channels = FILE_HEADER.unpack(head)
    if magic != FILE_MAGIC or version != FORMAT_VERSION or not 1 <= n_channels <= MAX_CHANNELS:
        fh.close()
        raise DataError(
            f"{path}: not an aptmd journal (magic {magic!r}, version {version}); "
            f"expected {FILE_MAGIC!r} version {FORMAT_VERSION}"
        )
    return fh, n_channels


def iter_journal(folder: Path, contents: JournalContents | None = None) -> Iterator[np.ndarray]:
    """Yield each intact chunk (channels x samples float64) of a journal, in order.

    Reading stops at the first record that is short or fails its CRC (a torn final write);
    ``contents`` (if given) is filled in with the counts, the overloads and the bytes dropped.

    Raises
    ------
    DataError
        When an intact record follows the one that fails: the journal is damaged in its middle
        (a crash only ever cuts its end), and dropping the rest would lose confirmed samples.
    """
    fh, n_channels = open_journal(folder)
    info = contents if contents is not None else JournalContents(n_channels)
    info.n_channels = n_channels
    info.overload_chunks = [0] * n_channels
    info.overload_first_sample = [None] * n_channels
    with fh:
        size = os.fstat(fh.fileno()).st_size
        position = FILE_HEADER.size
        while position < size:
            chunk = _read_record(fh, n_channels)
            if chunk is None:
                _refuse_damaged_middle(Path(folder) / JOURNAL_NAME, position, info, n_channels)
                info.dropped_bytes = size - position
                return
            data, mask = chunk
            for i in range(n_channels):
                if mask >> i & 1:
                    info.overload_chunks[i] += 1
                    if info.overload_first_sample[i] is None:
                        info.overload_first_sample[i] = info.samples
            info.records += 1
            info.samples += data.shape[1]
            position = fh.tell()
            yield data


def _read_record(fh: Any, n_channels: int) -> tuple[np.ndarray, int] | None:
    head = fh.read(RECORD_HEADER.size)
    if len(head) < RECORD_HEADER.size:
        return None
    magic, channels, samples, mask, crc = RECORD_HEADER.unpack(head)
    if magic != RECORD_MAGIC or channels != n_channels:
        return None
    payload = fh.read(channels * samples * 8)
    if len(payload) < channels * samples * 8 or zlib.crc32(payload) != crc:
        return None
    data = np.frombuffer(payload, dtype=np.float64).reshape(channels, samples)
    return data, mask


def _refuse_damaged_middle(
    path: Path, position: int, info: JournalContents, n_channels: int
) -> None:
    """Raise when an intact record lies after the failing one at ``position``."""
    import mmap

    with open(path, "rb") as fh, mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as view:
        at = view.find(RECORD_MAGIC, position + 1)
        while at >= 0:
            fh.seek(at)
            if _read_record(fh, n_channels) is not None:
                raise DamagedJournalError(
                    f"{path}: record {info.records + 1} (at byte {position}) is damaged and "
                    f"intact records follow it (from byte {at}): the journal is damaged in its "
                    f"middle, not cut by a crash, so it is kept as it is ({info.samples} "
                    "samples per channel before the damage); copy its folder somewhere safe "
                    "before anything else"
                )
            at = view.find(RECORD_MAGIC, at + 1)


def scan_journal(folder: Path) -> JournalContents:
    """Count what a journal holds without keeping the data (reads it once)."""
    fh, n_channels = open_journal(folder)
    fh.close()
    info = JournalContents(n_channels)
    collections.deque(iter_journal(folder, info), maxlen=0)  # consume, keeping nothing
    return info
