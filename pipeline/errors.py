"""Errors aptmd raises for problems a user can fix.

The CLI turns every ``AptmdError`` into one ``Error: ...`` line on stderr and exit status 1.
Each class also subclasses the matching built-in, so library users can catch either.
"""

from __future__ import annotations


class AptmdError(Exception):
    """A problem with the user's input, configuration or environment (not a bug in aptmd)."""


class ConfigError(AptmdError, ValueError):
    """A campaign file that breaks the contract: names file, dotted key, value, rule and fix."""


class DataError(AptmdError, ValueError):
    """A recording or stored run that cannot be read honestly (corrupt, NaN, bad time column...)."""


class UnknownFormatError(DataError):
    """A file whose format aptmd does not recognise."""


class RunExistsError(AptmdError, FileExistsError):
    """A raw run already exists and the user did not ask for a replace."""


class HardwareError(AptmdError, RuntimeError):
    """The NI-DAQmx driver or device is missing, or refused the configuration."""


class StageError(AptmdError, RuntimeError):
    """A pipeline stage cannot proceed (missing input from an earlier stage, lock held...)."""


def os_error_message(exc: OSError) -> str:
    """One line for a file-system error met while reading or writing: the path, what the
    system said and how to fix it (a read-only folder, a full disk, a name too long...)."""
    import errno

    where = exc.filename if exc.filename is not None else "a file"
    if exc.filename2 is not None:
        where = f"{exc.filename} -> {exc.filename2}"
    reason = exc.strerror or str(exc)
    fixes = {
        errno.EACCES: "make it (and its folder) writable for you, or use another --root",
        errno.EPERM: "make it (and its folder) writable for you, or use another --root",
        errno.EROFS: "the file system is mounted read-only: remount it writable, or use "
        "another --root",
        errno.ENOSPC: "the disk is full: free disk space, then run the command again (nothing "
        "half-written was kept)",
        errno.EDQUOT: "the disk quota is used up: free space, then run the command again",
        errno.ENAMETOOLONG: "use shorter campaign and run ids, or a shorter --root path",
        errno.ENOENT: "check the path",
    }
    fix = fixes.get(exc.errno or 0, "fix that, then run the command again")
    if exc.errno == errno.ENOSPC and exc.filename is not None and _no_inodes_left(exc.filename):
        fix = (
            "the file system has no file entries (inodes) left, though it may have free "
            "space (`df -i` shows them): remove files there, then run the command again "
            "(nothing half-written was kept)"
        )
    return f"{where}: {reason}; {fix}"


def _no_inodes_left(path: str | bytes | int) -> bool:
    """Whether the file system holding ``path`` (or its nearest existing folder) has no free
    inodes: creating a file there fails with "No space left on device" too."""
    import os
    from pathlib import Path

    if not isinstance(path, str):
        return False
    folder = Path(path)
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    try:
        stat = os.statvfs(folder)
    except (OSError, AttributeError):  # no statvfs (Windows)
        return False
    return stat.f_files > 0 and stat.f_ffree == 0


_OUT_OF_MEMORY_TEXT = (
    "failed to map segment from shared object",  # a library loaded under a memory limit
    "cannot allocate memory",
    "failed to launch worker thread",  # pyarrow's thread pool, its stacks refused
)


def out_of_memory(exc: BaseException) -> bool:
    """Whether ``exc`` says that memory ran out: a ``MemoryError`` (pyarrow's
    ``ArrowMemoryError`` is one), or a library that could not be loaded or a thread that could
    not start for want of memory (under ``ulimit -v``, say), which Python reports as an
    ``ImportError`` or pyarrow as an ``ArrowException``."""
    if isinstance(exc, MemoryError):
        return True
    return isinstance(exc, Exception) and any(
        text in str(exc).lower() for text in _OUT_OF_MEMORY_TEXT
    )


def out_of_memory_message(exc: BaseException) -> str:
    """One line for memory that ran out: not damage to any file, and what to do."""
    detail = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    return (
        f"out of memory ({detail}); no file is damaged by it and nothing half-written was "
        "kept: free memory (close other programs, or use fewer --jobs), or raise this "
        "process's memory limit (ulimit -v), then run the command again"
    )
