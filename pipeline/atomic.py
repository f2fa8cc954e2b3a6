"""Files written atomically: a temporary file beside the target, fsynced and renamed, so that
a reader never sees half a file and an interrupted writer leaves nothing behind (a killed one
leaves its temporary file, which :func:`remove_stale_temporaries` clears)."""

from __future__ import annotations

import atexit
import contextlib
import errno
import json
import os
import secrets
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from pipeline.errors import AptmdError, RunExistsError

_LIVE: set[Path] = set()
"""The temporary files of this process's writers in progress (see :func:`discard_live`)."""


@contextlib.contextmanager
def atomic_path(path: Path, *, replace: bool = True) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success fsync it and rename it into place.

    On any exception the temporary file is removed and ``path`` is untouched. The temporary
    file is registered before it is created, so that a process ending at any instant removes
    it with :func:`discard_live`.
    """
    path = Path(path)
    if not replace and path.exists():
        raise RunExistsError(
            f"{path}: already exists; a recorded run is never overwritten unless you ask for it "
            "explicitly (--replace)"
        )
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise _naming(exc, path) from None
    tmp = path.parent / f".{path.name}.{secrets.token_hex(4)}.tmp"
    _LIVE.add(tmp)
    try:  # from here on, an interrupt (Ctrl-C) leaves no temporary file behind
        try:
            _create(tmp)
        except FileExistsError:  # another writer's name: never removed by this one
            _LIVE.discard(tmp)
            tmp = path.parent / f".{path.name}.{secrets.token_hex(8)}.tmp"
            _LIVE.add(tmp)
            _create(tmp)
        yield tmp
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        if not replace and path.exists():
            raise RunExistsError(f"{path}: appeared while it was being written; nothing replaced")
        os.replace(tmp, path)
        fsync_dir(path.parent)
    except OSError as exc:
        if isinstance(exc, AptmdError):
            raise
        raise _naming(exc, path) from None
    finally:
        try:
            tmp.unlink(missing_ok=True)
        except OSError:  # a read-only file system refuses even to unlink a missing file
            if os.path.lexists(tmp):
                raise
        _LIVE.discard(tmp)


def _create(tmp: Path) -> None:
    """Create the empty file ``tmp``, which must not exist, readable by everyone the umask
    allows (outputs are for everyone)."""
    os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))


def discard_live() -> None:
    """Remove the temporary files of writers that will never finish: called by a process
    about to end at once (``os._exit``), where a writer's own clean-up will not run."""
    for tmp in list(_LIVE):
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        _LIVE.discard(tmp)


atexit.register(discard_live)  # an exception held to the end can keep a writer suspended


def _naming(exc: OSError, path: Path) -> OSError:
    """The error of writing ``path`` naming ``path`` itself (not its temporary file, or no
    file at all, as pyarrow's errors do), with its errno where only the text holds it."""
    code = exc.errno
    if code is None:
        text = str(exc)
        code = next((c for c, s in _ERRNO_TEXT.items() if s in text), None)
    reason = exc.strerror or (os.strerror(code) if code else str(exc))
    return OSError(code, f"cannot write it ({reason})", str(path))


_ERRNO_TEXT = {
    errno.ENOSPC: "No space left on device",
    errno.EDQUOT: "Disk quota exceeded",
    errno.EROFS: "Read-only file system",
    errno.EACCES: "Permission denied",
}


def cannot_write_here(exc: OSError, folder: Path) -> bool:
    """Whether ``exc`` (met creating a file in ``folder``) means that nothing can be written
    there at all: a read-only file system, or a folder not writable for this user. (A lock
    file that cannot be taken because another user owns it is not such a case.)"""
    if exc.errno == errno.EROFS:
        return True
    return exc.errno in (errno.EACCES, errno.EPERM) and not os.access(folder, os.W_OK)


STALE_AFTER_S = 600.0
"""A temporary file of ``atomic_path`` untouched this long belongs to a process that died: its
writers touch it at least every few seconds."""


def remove_stale_temporaries(folder: Path, *, recursive: bool = False) -> tuple[int, int]:
    """Remove the temporary files a killed process (SIGKILL, a power cut) left in ``folder``
    (and below, with ``recursive``); return how many and their bytes."""
    import time

    if not folder.is_dir():
        return 0, 0
    count = size = 0
    now = time.time()
    for tmp in folder.rglob(".*.tmp") if recursive else folder.glob(".*.tmp"):
        try:
            stat = tmp.stat()
            # a live writer's file is dated now; one dated far in the future is as stale (a
            # clock set back since a killed writer left it would otherwise keep it for years)
            if tmp.is_file() and abs(now - stat.st_mtime) > STALE_AFTER_S:
                tmp.unlink()
                count, size = count + 1, size + stat.st_size
        except FileNotFoundError:  # its writer finished or removed it meanwhile
            continue
        except OSError as exc:
            if not cannot_write_here(exc, tmp.parent):
                raise
            continue  # a read-only folder: nothing to tidy there, and nothing written
    return count, size


def fsync_dir(folder: Path) -> None:
    """Make a rename in ``folder`` durable."""
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_bytes_atomic(path: Path, data: bytes) -> None:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def write_json_atomic(path: Path, doc: Any) -> None:
    write_bytes_atomic(path, (json.dumps(doc, indent=2, sort_keys=True) + "\n").encode())
