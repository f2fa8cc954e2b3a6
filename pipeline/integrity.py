"""The content hash of a run file, and the check that a raw file still holds what was written.

The hash lives inside the file it describes, in the Parquet footer's key-value metadata under
``CONTENT_HASH_KEY`` (added when the writer closes, after the last value): the sha256 of a version
tag, the ``aptmd`` schema document, each column's name, type and field metadata, and one sha256
per column of its values' bytes in row order. It hashes what the file says rather than its bytes
(a hash of the bytes cannot be written into them), so a flipped bit in a data page shows as a
changed value or an undecodable page, a flipped bit in the metadata as a changed document, and a
rewrite that keeps the content (other row groups or compression) keeps the hash.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.errors import DataError

META_KEY = b"aptmd"
CONTENT_HASH_KEY = b"aptmd.content_sha256"
CONTENT_HASH_VERSION = b"aptmd-content-sha256-v1"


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


def verify_raw_run(path: Path) -> str:
    """Check that a raw run file still holds what was written; return its content hash.

    Reads every value once (about 20 ms for a 100 s run of three channels at 12.8 kHz). A file
    without a stored hash (written by another tool) is accepted and its hash computed.

    Raises
    ------
    DataError
        When the file is missing, not a regular file or unreadable, or its content no longer
        matches the hash stored when it was written: one message naming the file and the fix.
    """
    import stat as stat_mode

    import pyarrow.parquet as pq

    path = Path(path)
    fix = (
        "aptmd will not use it; restore the file from a backup, or record or ingest the run "
        "again (--replace)"
    )
    try:
        st = path.stat()
    except FileNotFoundError:
        raise DataError(f"{path}: no such raw run file; record or ingest the run first") from None
    except OSError as exc:
        raise DataError(f"{path}: cannot read the raw run file ({exc}); {fix}") from None
    if not stat_mode.S_ISREG(st.st_mode):
        raise DataError(f"{path}: not a regular file, so not a raw run file; {fix}")
    key = (str(path.resolve()), st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)
    if key in _VERIFIED:
        return _VERIFIED[key]
    try:
        pf = pq.ParquetFile(path)
        stored, actual = _stored(pf), _computed(pf)
        plain = (pf.metadata.metadata or {}).get(META_KEY)
        arrow = (pf.schema_arrow.metadata or {}).get(META_KEY)
    except (OSError, MemoryError) as exc:
        raise DataError(f"{path}: cannot read the raw run file ({exc}); {fix}") from None
    except Exception as exc:  # pyarrow raises several types for a damaged file
        raise DataError(f"{path}: damaged raw run file, unreadable ({exc}); {fix}") from None
    if stored is not None and stored != actual:
        raise DataError(
            f"{path}: damaged or changed raw run file: its content no longer matches the content "
            f"hash stored when it was written ({stored[:12]}..., now {actual[:12]}...); {fix}"
        )
    if stored is not None and plain != arrow:
        # the footer holds the aptmd document twice: plain (what other readers take) and in the
        # serialised Arrow schema (what pyarrow, and so the hash, takes)
        raise DataError(
            f"{path}: damaged or changed raw run file: the two copies of its aptmd metadata "
            f"document in the footer differ; {fix}"
        )
    _VERIFIED[key] = actual
    return actual


_VERIFIED: dict[tuple[Any, ...], str] = {}
"""Files verified in this process, by path and stat (a write changes ``st_ctime_ns`` even when
the mtime is put back), so that the stages of one ``aptmd run`` read each raw file once more,
not once per stage."""
