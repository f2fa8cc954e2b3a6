"""The one recording path of both backends: source -> journal -> raw Parquet run.

Every chunk a source delivers is journalled (append, flush, fsync) before the next read. A stop
request (Ctrl-C, SIGTERM), a driver error or a full disk ends the loop cleanly: the run is then
marked partial and keeps everything read. When the loop ends, the journal is turned into
``raw/<campaign>/<run>.parquet`` row group by row group (bounded memory) and removed only once
the Parquet file is in place. A journal left by a killed process or a power cut is finalised
the same way by :func:`finalise_journal` (``aptmd acquire --recover``).
"""

from __future__ import annotations

import errno
import os
import shutil
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.acquire.base import Chunk, RunSource
from pipeline.acquire.commands import add_commands, journal_commands
from pipeline.acquire.journal import (
    JournalContents,
    JournalWriter,
    iter_journal,
    journal_is_live,
    journal_lock,
    read_manifest,
    scan_journal,
    write_manifest,
)
from pipeline.atomic import fsync_dir
from pipeline.errors import DataError, HardwareError, RunExistsError, StageError
from pipeline.store import (
    ROW_GROUP_ROWS,
    TIME_COLUMN,
    RunWriter,
    channel_metadata,
    read_run_schema,
    run_metadata,
    run_rows,
)

if TYPE_CHECKING:
    from pipeline.config import Campaign, Run
    from pipeline.layout import Layout

ChunkCallback = Callable[[Chunk, int], None]
JOURNAL_MKDIR_TRIES = 100  # each lost only to another run's recording ending at that instant


@dataclass
class RecordResult:
    """How one run's recording ended."""

    run_id: str
    status: str  # "complete" | "partial"
    samples: int
    path: Path | None  # the raw run, None when nothing was written
    warnings: list[str] = field(default_factory=list)
    stop_reason: str | None = None  # why a partial run stopped
    error: Exception | None = None  # a driver or disk error that stopped the run
    kept: Path | None = None  # where a salvaged journal was moved (kept, not deleted)


def record_run(
    layout: Layout,
    campaign: Campaign,
    run: Run,
    source: RunSource,
    *,
    replace: bool = False,
    note: str = "",
    stop: threading.Event | None = None,
    on_chunk: ChunkCallback | None = None,
) -> RecordResult:
    """Record one run from ``source`` into the raw store through the journal.

    Raises
    ------
    RunExistsError
        The raw run exists and ``replace`` is false.
    StageError
        A journal of an earlier, interrupted recording of this run is waiting to be recovered.
    """
    raw_path = layout.raw_run(campaign.id, run.id)
    folder = layout.journal_dir(campaign.id, run.id)
    try:
        _claim(folder, raw_path, campaign, run, replace)
    except BaseException:
        source.close()  # release the hardware task: nothing will be read
        raise
    with journal_lock(folder):
        return _record_locked(
            folder, raw_path, campaign, run, source, replace, note, stop, on_chunk
        )


def _claim(folder: Path, raw_path: Path, campaign: Campaign, run: Run, replace: bool) -> None:
    """Create the run's journal folder, refusing an existing run or a pending journal."""
    if raw_path.exists() and not replace:
        raise RunExistsError(f"{raw_path}: already recorded; use --replace to record it again")
    if folder.exists() and journal_is_live(folder):
        raise StageError(
            f"{folder}: a recording of run {run.id!r} is in progress in another aptmd process; "
            "wait for it to finish (or stop it with Ctrl-C there)"
        )
    if folder.exists():
        raise StageError(
            f"{folder}: an interrupted recording of run {run.id!r} is waiting; finalise it "
            f"with `aptmd acquire {campaign.id} --recover` first"
        )
    for _ in range(JOURNAL_MKDIR_TRIES):
        folder.parent.mkdir(parents=True, exist_ok=True)
        try:
            folder.mkdir()  # exclusive: two processes cannot record the same run
            break
        except FileExistsError:
            raise StageError(
                f"{folder}: another recording of run {run.id!r} started first"
            ) from None
        except FileNotFoundError:  # a recording of another run that just ended removed
            continue  # the then empty .journal/ (remove_journal): make it again
    else:
        raise StageError(f"{folder.parent}: keeps disappearing; cannot start the journal")
    fsync_dir(folder.parent)  # the new folder survives a power cut (and keeps .journal/)
    fsync_dir(folder.parent.parent)


def _record_locked(
    folder: Path,
    raw_path: Path,
    campaign: Campaign,
    run: Run,
    source: RunSource,
    replace: bool,
    note: str,
    stop: threading.Event | None,
    on_chunk: ChunkCallback | None,
) -> RecordResult:
    manifest = _new_manifest(campaign, run, source, replace=replace, note=note)
    write_manifest(folder, manifest)
    stop_reason, error = _record_loop(folder, manifest, source, stop, on_chunk)
    manifest["state"] = "complete" if stop_reason is None else "partial"
    if stop_reason is not None:
        manifest["meta"]["warnings"].append(f"recording stopped early: {stop_reason}")
    try:
        write_manifest(folder, manifest)
    except OSError:
        pass  # a full disk: the journal still reads as an interrupted (partial) recording
    try:
        result = finalise_journal(folder, raw_path)
    except OSError as exc:
        fix = "free disk space" if exc.errno in (errno.ENOSPC, errno.EDQUOT) else "fix that"
        raise StageError(
            f"{folder}: the journal of run {run.id!r} is safe but could not be written to "
            f"{raw_path} ({exc.strerror}); {fix}, then run "
            f"`aptmd acquire {campaign.id} --recover`"
        ) from None
    result.stop_reason, result.error = stop_reason, error
    return result


def _new_manifest(
    campaign: Campaign, run: Run, source: RunSource, *, replace: bool, note: str
) -> dict[str, Any]:
    channels = campaign.acquisition.channels
    meta = run_metadata(
        campaign,
        run,
        source=source.source_info(),
        status="partial",
        requested_hz=source.requested_rate_hz,
        actual_hz=source.actual_rate_hz,
        start_time=None,
        warnings=list(source.warnings),
        note=note,
    )
    return {
        "format": 1,
        "state": "acquiring",
        "campaign": campaign.id,
        "run": run.id,
        "channels": [c.name for c in channels],
        "channel_meta": {c.name: channel_metadata(c) for c in channels},
        "meta": meta,
        "replace": replace,
        "total_samples": source.total_samples,
    }


def _record_loop(
    folder: Path,
    manifest: dict[str, Any],
    source: RunSource,
    stop: threading.Event | None,
    on_chunk: ChunkCallback | None,
) -> tuple[str | None, Exception | None]:
    """Read, journal, repeat; return (why it stopped early or None, the error if any)."""
    with JournalWriter(folder, len(manifest["channels"])) as journal:
        try:
            manifest["meta"]["start_time"] = source.start()
            write_manifest(folder, manifest)
            commanded = 0
            while True:
                if stop is not None and stop.is_set():
                    return "interrupted by the operator (Ctrl-C, SIGTERM or SIGHUP)", None
                chunk = source.read()
                if chunk is None:
                    return None, None
                journal.append(chunk.data, chunk.overload_mask)
                commanded = journal_commands(folder, source, commanded)
                if on_chunk is not None:
                    on_chunk(chunk, journal.samples)
        except HardwareError as exc:
            return f"driver error: {exc}", exc
        except OSError as exc:
            if exc.errno in (errno.ENOSPC, errno.EDQUOT):
                _mark_disk_full(folder)
                return "the disk is full; the chunk being written is lost", exc
            return f"cannot write the journal ({exc})", exc
        finally:
            source.close()


DISK_FULL_MARK = "disk-full"
"""An empty file the recorder leaves in the journal when the disk filled up: the manifest
cannot be rewritten then, but an empty file needs no data block."""


def _mark_disk_full(folder: Path) -> None:
    try:
        os.close(os.open(folder / DISK_FULL_MARK, os.O_WRONLY | os.O_CREAT, 0o644))
        fsync_dir(folder)
    except OSError:
        pass  # not even an inode left: the recovery will say "interrupted"


def finalise_journal(folder: Path, raw_path: Path, run_id: str | None = None) -> RecordResult:
    """Turn a journal into a raw run (row group by row group), then remove the journal.

    A journal still in state ``acquiring`` (the process was killed) becomes a partial run. If
    the raw run already holds this very recording (the process died after the rename), the
    journal is only removed. ``run_id``: the run id the raw file takes when it is not the
    journal's own (one that can no longer name a file); the journal's is kept in the metadata
    as ``recorded_run_id``, with a warning.
    """
    manifest = read_manifest(folder)
    if run_id is not None and run_id != manifest["run"]:
        manifest = _renamed(manifest, run_id)
    contents = scan_journal(folder)
    status = "complete" if manifest["state"] == "complete" else "partial"
    meta = _final_meta(manifest, contents, status, (folder / DISK_FULL_MARK).exists())
    add_commands(meta, folder, contents.samples)
    names: list[str] = manifest["channels"]
    result = RecordResult(manifest["run"], status, contents.samples, raw_path, meta["warnings"])
    if raw_path.exists() and _holds_recording(raw_path, manifest, contents):
        remove_journal(folder)
        return result
    if contents.samples == 0:
        remove_journal(folder)
        result.path = None
        result.warnings = [*meta["warnings"], "nothing was read: no run written"]
        return result
    if raw_path.exists() and not manifest.get("replace"):
        raise RunExistsError(
            f"{raw_path}: exists and is another recording; the journal in {folder} is kept. "
            "Move the raw run away, or record again with --replace"
        )
    rate_hz = float(meta["sample_rate_hz"]["actual"])
    with RunWriter(
        raw_path, names, manifest["channel_meta"], meta, replace=bool(manifest.get("replace"))
    ) as writer:
        for block, first in _blocks(folder, contents.samples):
            columns = {TIME_COLUMN: (first + np.arange(block.shape[1])) / rate_hz}
            columns.update(zip(names, block, strict=True))
            writer.write(columns)
    remove_journal(folder)
    return result


def _renamed(manifest: dict[str, Any], run_id: str) -> dict[str, Any]:
    """The journal's manifest with the run taking ``run_id`` (the raw file's name)."""
    recorded = str(manifest["run"])
    meta = dict(manifest["meta"])
    meta["warnings"] = [
        *meta.get("warnings", []),
        f"recovered under the run id {run_id!r}: the id it was recorded under "
        f"({len(recorded)} characters, {recorded[:24]!r}...) cannot name a file",
    ]
    meta.update(run=run_id, recorded_run_id=recorded)
    return {**manifest, "run": run_id, "meta": meta}


def _final_meta(
    manifest: dict[str, Any], contents: JournalContents, status: str, disk_full: bool
) -> dict[str, Any]:
    meta = dict(manifest["meta"])
    warnings = list(meta.get("warnings", []))
    if manifest["state"] == "acquiring" and disk_full:
        warnings.append(
            "recording stopped early: the disk was full (the chunk being written then is "
            "lost); recovered from its journal"
        )
    elif manifest["state"] == "acquiring":
        warnings.append(
            "the recording was interrupted (process killed or power lost) and recovered "
            "from its journal"
        )
    if contents.dropped_bytes:
        warnings.append(
            f"the journal ended with {contents.dropped_bytes} bytes of an unfinished chunk "
            "(never confirmed on disk); dropped"
        )
    total = manifest.get("total_samples")
    if status == "partial" and total:
        warnings.append(f"partial run: {contents.samples} of {total} samples per channel")
    rate_hz = float(meta["sample_rate_hz"]["actual"])
    overloads = {}
    for name, chunks, first in zip(
        manifest["channels"], contents.overload_chunks, contents.overload_first_sample, strict=True
    ):
        if chunks and first is not None:
            first_s = round(first / rate_hz, 6)
            overloads[name] = {"chunks": chunks, "first_time_s": first_s}
            warnings.append(
                f"channel {name!r} overloaded (clipped) in {chunks} reads, first at "
                f"t = {first_s:.3f} s; its peaks there are not trustworthy"
            )
    meta.update(status=status, warnings=warnings)
    if overloads:
        meta["overloads"] = overloads
    return meta


def _blocks(folder: Path, samples: int) -> Any:
    """The journal's first ``samples`` samples in blocks of ROW_GROUP_ROWS (the last one
    shorter), so that the raw file's row groups, and its bytes, do not depend on the reads'
    size."""
    pending: list[np.ndarray] = []
    size = first = done = 0
    for chunk in iter_journal(folder):
        chunk = chunk[:, : samples - done]
        pending.append(chunk)
        size += chunk.shape[1]
        done += chunk.shape[1]
        while size >= ROW_GROUP_ROWS:
            joined = np.concatenate(pending, axis=1)
            yield joined[:, :ROW_GROUP_ROWS], first
            first += ROW_GROUP_ROWS
            size -= ROW_GROUP_ROWS
            pending = [joined[:, ROW_GROUP_ROWS:]] if size else []
        if done >= samples:
            break
    if size:
        yield np.concatenate(pending, axis=1), first


def _holds_recording(raw_path: Path, manifest: dict[str, Any], contents: JournalContents) -> bool:
    try:
        meta, _ = read_run_schema(raw_path)
        rows = run_rows(raw_path)
    except (DataError, OSError):
        return False
    return (
        meta.get("campaign") == manifest["campaign"]
        and meta.get("run") == manifest["run"]
        and meta.get("start_time") == manifest["meta"].get("start_time")
        and meta.get("campaign_sha256") == manifest["meta"].get("campaign_sha256")
        and rows == contents.samples
    )


def remove_journal(folder: Path) -> None:
    """Delete a finalised journal folder (and ``.journal/`` once empty), durably. Another
    run's recording may end at the same time and remove the emptied ``.journal/`` first."""
    shutil.rmtree(folder)
    parent = folder.parent
    try:
        fsync_dir(parent)
        parent.rmdir()
    except FileNotFoundError:
        pass  # removed by the other run's recording, as this one would have
    except OSError:
        return  # other journals are still there
    fsync_dir(parent.parent)
