"""The hashes a run file carries, and the check that a run file still holds what was written.

Both live inside the file they describe, in the Parquet footer's key-value metadata (added when
the writer closes, after the last value):

``FILE_HASH_KEY``
    The sha256 of the file's bytes, taken with the 64 characters of this very value replaced by
    ``FILE_HASH_PLACEHOLDER`` (the writer closes the file with the placeholder, hashes it and
    puts the digest in its place). Every byte is covered: data pages, statistics, schema and
    metadata. Checking it is one read of the file and one sha256 of its bytes, with no decoding.
``CONTENT_HASH_KEY``
    The sha256 of a version tag, the ``aptmd`` schema document, each column's name, type and
    field metadata, and one sha256 per column of its values' bytes in row order: what the file
    says. It is checked for a file without a file hash (written before there was one), by
    decoding every value.

The ``aptmd`` document itself says which writer made the file: ``FORMAT_FIELD`` =
``RUN_FILE_FORMAT`` in every run file written since files carry both hashes. The document
survives a rewrite by another program (pyarrow keeps it in the serialised Arrow schema) where
the hash keys do not, so a file that names this format but lacks a hash was rewritten, and is
refused. A file without the marker and without hashes (written before aptmd stored them, or a
program's rewrite of one) cannot be checked: it is accepted, and :func:`unhashed_warning` says
so in the run's warnings.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.errors import DataError

META_KEY = b"aptmd"
CONTENT_HASH_KEY = b"aptmd.content_sha256"
CONTENT_HASH_VERSION = b"aptmd-content-sha256-v1"
FILE_HASH_KEY = b"aptmd.file_sha256"
FILE_HASH_PLACEHOLDER = b"aptmd.file_sha256 placeholder: the digest of these bytes goes here."[:64]
"""64 bytes (a hex sha256's length) that no base64 text (the serialised Arrow schema) holds."""
FORMAT_FIELD = "file_format"
RUN_FILE_FORMAT = "aptmd-run-v2"
"""The writer's marker in the ``aptmd`` document: a run file whose footer holds both hashes."""


class ContentHash:
    """The content hash of a run file, fed column blocks in schema order (any chunking).

    sha256 over a version tag, the schema's ``aptmd`` document, each field's name, type and
    metadata, then one sha256 per column of its values' bytes in row order.
    """

    def __init__(self, schema: Any) -> None:
        self._head = hashlib.sha256(CONTENT_HASH_VERSION)
        self._head.update(_length_prefixed((schema.metadata or {}).get(META_KEY, b"")))
        for f in schema:
            self._head.update(_length_prefixed(f.name.encode()))
            self._head.update(_length_prefixed(str(f.type).encode()))
            for key, value in sorted((f.metadata or {}).items()):
                self._head.update(_length_prefixed(key) + _length_prefixed(value))
        self._columns = [hashlib.sha256() for _ in schema]

    def update(self, arrays: list[Any]) -> None:
        """Feed one block: an Arrow array (or chunked array) per column, in schema order."""
        for column, array in zip(self._columns, arrays, strict=True):
            for chunk in getattr(array, "chunks", [array]):
                column.update(np.ascontiguousarray(chunk.to_numpy(zero_copy_only=False)).data)

    def hexdigest(self) -> str:
        digest = self._head.copy()
        for column in self._columns:
            digest.update(column.digest())
        return digest.hexdigest()


def _length_prefixed(data: bytes) -> bytes:
    return len(data).to_bytes(8, "little") + data


def stored_content_hash(path: Path) -> str | None:
    """The content hash a run file's writer stored in its footer (None for a file without one:
    written by another tool, or rewritten by one)."""
    import pyarrow.parquet as pq

    return _stored(pq.ParquetFile(path))


def _stored(pf: Any) -> str | None:
    value = (pf.metadata.metadata or {}).get(CONTENT_HASH_KEY)
    return None if value is None else value.decode("ascii", "replace")


def compute_content_hash(path: Path) -> str:
    """Recompute a run file's content hash from its schema and every value (by row groups)."""
    import pyarrow.parquet as pq

    return _computed(pq.ParquetFile(path))


def _computed(pf: Any) -> str:
    content = ContentHash(pf.schema_arrow)
    for i in range(pf.num_row_groups):
        group = pf.read_row_group(i)
        content.update([group.column(n) for n in pf.schema_arrow.names])
    return content.hexdigest()


def seal_file_hash(path: Path) -> str:
    """Put the file hash into a run file just closed with ``FILE_HASH_PLACEHOLDER`` as its
    ``FILE_HASH_KEY`` value (in place, same length); return it. Called on the temporary file,
    before it is fsynced and renamed. Reads the file block by block (bounded memory)."""
    with open(path, "r+b") as fh:
        start, footer = _footer(fh)
        found = footer.rfind(FILE_HASH_PLACEHOLDER)
        if found < 0:
            raise ValueError(f"{path}: no file-hash placeholder in the Parquet footer")
        digest = _sha256_reading_as(fh, start + found, FILE_HASH_PLACEHOLDER)
        fh.seek(start + found)
        fh.write(digest.encode("ascii"))
    return digest


BLOCK_BYTES = 1 << 20


def _footer(fh: Any) -> tuple[int, bytes]:
    """Where a Parquet file's footer (its Thrift metadata) begins, and its bytes."""
    size = os.fstat(fh.fileno()).st_size
    if size < 12:
        raise ValueError("not a whole Parquet file (shorter than its magic numbers)")
    fh.seek(size - 8)
    tail = fh.read(8)
    if tail[4:] != b"PAR1":
        raise ValueError("not a whole Parquet file (no PAR1 at its end)")
    length = int.from_bytes(tail[:4], "little")
    if length > size - 12:
        raise ValueError("the footer length is larger than the file")
    fh.seek(size - 8 - length)
    return size - 8 - length, fh.read(length)


def _sha256_reading_as(fh: Any, at: int, value: bytes) -> str:
    """The sha256 of the file with the bytes at ``at`` read as ``value`` (same length),
    block by block."""
    digest = hashlib.sha256()
    buffer = bytearray(BLOCK_BYTES)
    view = memoryview(buffer)
    fh.seek(0)
    left = at
    while left > 0:
        n = fh.readinto(view[: min(BLOCK_BYTES, left)])
        if not n:
            raise ValueError("the file ended before its footer")
        digest.update(view[:n])
        left -= n
    digest.update(value)
    fh.seek(at + len(value))
    while n := fh.readinto(view):
        digest.update(view[:n])
    return digest.hexdigest()


def _file_digest(fh: Any, stored: str) -> str:
    """The file hash of the file whose footer holds ``stored`` as the hash's value."""
    start, footer = _footer(fh)
    found = footer.rfind(stored.encode("ascii"))
    if found < 0:
        raise ValueError("the stored file hash is not in the footer")
    return _sha256_reading_as(fh, start + found, FILE_HASH_PLACEHOLDER)


def _stored_file_hash(pf: Any) -> str | None:
    value = (pf.metadata.metadata or {}).get(FILE_HASH_KEY)
    return None if value is None else value.decode("ascii", "replace")


RAW_FIX = (
    "aptmd will not use it; restore the file from a backup, or record or ingest the run again "
    "(--replace)"
)
DERIVED_FIX = "aptmd will not use it; delete it and rebuild it with `aptmd run`"


class RewrittenFileError(DataError):
    """A run file whose bytes changed but whose content (values, fields, the ``aptmd``
    document) is exactly what was written: saved again by another program."""


REWRITTEN_FIX = (
    "a raw file is written once, so aptmd uses it only as it was written: put the original "
    "back from a backup, or, to keep this copy as the run, move it out of raw/ and ingest it "
    "(`aptmd ingest {campaign} --run {run} FILE --replace`), which records where it came from"
)


def _ids(pf: Any) -> dict[str, str]:
    import json

    try:
        doc = json.loads((pf.metadata.metadata or {}).get(META_KEY, b"{}"))
        return {"campaign": str(doc["campaign"]), "run": str(doc["run"])}
    except (ValueError, KeyError, TypeError):
        return {"campaign": "CAMPAIGN", "run": "RUN"}


def _rewritten(pf: Any, stored: str | None) -> bool:
    """Whether a file whose bytes changed still holds exactly what was written."""
    plain = (pf.metadata.metadata or {}).get(META_KEY)
    arrow = (pf.schema_arrow.metadata or {}).get(META_KEY)
    try:
        return stored is not None and plain == arrow and _computed(pf) == stored
    except Exception:  # a damaged page: damaged, not rewritten
        return False


def verify_raw_run(path: Path) -> str:
    """:func:`verify_run_file` for a raw file (restored from a backup or recorded again)."""
    return verify_run_file(path)


def verify_run_file(path: Path, *, what: str = "raw run file", fix: str = RAW_FIX) -> str:
    """Check that a run file still holds what was written; return its content hash.

    A file with a file hash is read once, block by block, and its bytes hashed (no decoding);
    one with only a content hash (written before files had a file hash) has every value decoded
    and hashed. A file whose ``aptmd`` document names ``RUN_FILE_FORMAT`` but lacks a hash was
    rewritten by another program and is refused. A file with neither hash nor marker (written
    before aptmd stored hashes, or by another tool) is accepted and its content hash computed
    (:func:`unhashed_warning` says so).
    Returns the content hash (the stored one when the file hash proves the bytes unchanged).

    Raises
    ------
    DataError
        When the file is missing, not a regular file or unreadable, its bytes or content no
        longer match the hash stored when it was written, or a hash its format always carries
        is missing: one message naming the file and the fix.
    """
    import stat as stat_mode

    path = Path(path)
    try:
        st = path.stat()
    except FileNotFoundError:
        raise DataError(f"{path}: no such {what}") from None
    except OSError as exc:
        raise DataError(f"{path}: cannot read the {what} ({exc}); {fix}") from None
    if not stat_mode.S_ISREG(st.st_mode):
        raise DataError(f"{path}: not a regular file, so not a {what}; {fix}")
    key = (str(path.resolve()), st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)
    if key in _VERIFIED:
        return _VERIFIED[key]
    try:
        actual = _verified(path, what, fix)
    except DataError:
        raise
    except (OSError, MemoryError) as exc:
        raise DataError(f"{path}: cannot read the {what} ({exc}); {fix}") from None
    except Exception as exc:  # pyarrow raises several types for a damaged file
        raise DataError(f"{path}: damaged {what}, unreadable ({exc}); {fix}") from None
    _VERIFIED[key] = actual
    return actual


STRIPPED_RAW_FIX = (
    "aptmd will not use it: put the original back from a backup, ingest the run again from its "
    "source recording (`aptmd ingest {campaign} --run {run} SOURCE --replace`), or record it "
    "again (`aptmd acquire {campaign} --run {run} --replace`)"
)


def _marked(pf: Any) -> bool:
    """Whether the file's ``aptmd`` document names the format whose files carry both hashes."""
    import json

    try:
        doc = json.loads((pf.schema_arrow.metadata or {}).get(META_KEY, b"{}"))
    except ValueError:
        return False
    return isinstance(doc, dict) and doc.get(FORMAT_FIELD) == RUN_FILE_FORMAT


def _refuse_stripped(pf: Any, path: Path, what: str, fix: str) -> None:
    """Refuse a file that says aptmd wrote it in today's format but lacks a hash key."""
    keys = pf.metadata.metadata or {}
    missing = [k.decode() for k in (FILE_HASH_KEY, CONTENT_HASH_KEY) if k not in keys]
    if not missing or not _marked(pf):
        return
    if fix == RAW_FIX:
        fix = STRIPPED_RAW_FIX.format(**_ids(pf))
    raise DataError(
        f"{path}: {what} stripped of its hashes: its aptmd document says aptmd wrote it "
        f"({FORMAT_FIELD} = {RUN_FILE_FORMAT!r}), and aptmd stores both hashes in the footer of "
        f"every such file, but this one lacks {' and '.join(missing)}: another program saved "
        f"it again and dropped them, so its values cannot be checked against what was "
        f"written; {fix}"
    )


def unhashed_warning(path: Path) -> str | None:
    """The warning for a run file with no stored hash at all (written before aptmd stored
    hashes, or rewritten by a program that dropped them: the two cannot be told apart), or
    None for a file that carries a hash. Reads the footer only."""
    import pyarrow.parquet as pq

    keys = pq.ParquetFile(path).metadata.metadata or {}
    if FILE_HASH_KEY in keys or CONTENT_HASH_KEY in keys:
        return None
    return (
        f"{Path(path).name} carries no stored hash (written before aptmd stored hashes in run "
        "files, or saved again by a program that dropped them; the two cannot be told apart), "
        "so its values could not be checked against what was recorded; record or ingest the "
        "run again (--replace) to give it hashes"
    )


def _verified(path: Path, what: str, fix: str) -> str:
    import pyarrow.parquet as pq

    pf = pq.ParquetFile(path)
    _refuse_stripped(pf, path, what, fix)
    stored_file, stored = _stored_file_hash(pf), _stored(pf)
    if stored_file is not None:
        with open(path, "rb") as fh:
            actual_file = _file_digest(fh, stored_file)
        if actual_file != stored_file and _rewritten(pf, stored):
            raise RewrittenFileError(
                f"{path}: damaged or changed {what}: its bytes no longer match the file hash "
                f"stored when it was written ({stored_file[:12]}..., now "
                f"{actual_file[:12]}...), but its values and metadata still match its content "
                "hash: another program saved it again (pyarrow's write_table, pandas' "
                "to_parquet...), or bytes beside the values (statistics) were damaged; "
                + REWRITTEN_FIX.format(**_ids(pf))
            )
        if actual_file != stored_file:
            raise DataError(
                f"{path}: damaged or changed {what}: its bytes no longer match the file hash "
                f"stored when it was written ({stored_file[:12]}..., now {actual_file[:12]}...); "
                f"{fix}"
            )
        return stored if stored is not None else actual_file
    actual = _computed(pf)
    if stored is not None and stored != actual:
        raise DataError(
            f"{path}: damaged or changed {what}: its content no longer matches the content "
            f"hash stored when it was written ({stored[:12]}..., now {actual[:12]}...); {fix}"
        )
    plain = (pf.metadata.metadata or {}).get(META_KEY)
    arrow = (pf.schema_arrow.metadata or {}).get(META_KEY)
    if stored is not None and plain != arrow:
        # the footer holds the aptmd document twice: plain (what other readers take) and in the
        # serialised Arrow schema (what pyarrow, and so the hash, takes)
        raise DataError(
            f"{path}: damaged or changed {what}: the two copies of its aptmd metadata "
            f"document in the footer differ; {fix}"
        )
    return actual


_VERIFIED: dict[tuple[Any, ...], str] = {}
"""Files verified in this process, by path and stat (a write changes ``st_ctime_ns`` even when
the mtime is put back), so that the stages of one ``aptmd run`` read each raw file once more,
not once per stage."""
