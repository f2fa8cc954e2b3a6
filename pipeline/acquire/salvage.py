"""Salvage a journal damaged in its middle: the intact records before and after the damage
become a partial raw run whose metadata states each gap.

A crash only ever cuts a journal's end; a damaged record followed by intact ones is damage on
the disk (or a copy gone wrong), and every record after it was confirmed on disk. Finalising
refuses such a journal (:func:`pipeline.acquire.journal.iter_journal`); salvaging keeps every
intact record at its recorded time: the samples after a gap keep their sample index (so their
``time_s``), which needs the number of samples the damaged bytes held. That number is read from
the damaged record's own header when the header is intact and its length matches, or from the
byte span when it is a whole number of records of the size every other full record has;
otherwise the samples after the gap cannot be placed in time and the salvage is refused.

The journal is never changed: once the raw file is sealed, the journal folder is moved to
``raw/<campaign>/.journal-salvaged/<run>/`` (the damaged bytes stay available), not deleted.
"""

from __future__ import annotations

import itertools
import mmap
import os
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.acquire import recorder
from pipeline.acquire.commands import add_commands
from pipeline.acquire.journal import (
    FILE_HEADER,
    JOURNAL_NAME,
    RECORD_HEADER,
    RECORD_MAGIC,
    JournalContents,
    open_journal,
    read_manifest,
)
from pipeline.atomic import fsync_dir
from pipeline.errors import DataError, RunExistsError
from pipeline.store import ROW_GROUP_ROWS, TIME_COLUMN, RunWriter, read_run_schema, run_rows

SALVAGED_DIR = ".journal-salvaged"


@dataclass
class JournalGap:
    """A damaged stretch of ``journal.bin`` between two intact records."""

    record: int  # the number of the first damaged record, counting from 1
    start_byte: int
    end_byte: int
    after_sample: int  # samples per channel recorded before it
    samples_lost: int | None = None  # per channel; None when the damaged bytes do not tell
    how: str = ""  # how samples_lost was found

    def describe(self, rate_hz: float) -> str:
        start_s = self.after_sample / rate_hz
        end_s = (self.after_sample + (self.samples_lost or 0)) / rate_hz
        return (
            f"gap: {self.samples_lost} samples per channel lost at t = {start_s:.6g}-"
            f"{end_s:.6g} s ({JOURNAL_NAME} record {self.record}, bytes {self.start_byte}-"
            f"{self.end_byte}, is damaged; {self.how}); the samples after it keep their "
            "recorded times"
        )

    def as_meta(self, rate_hz: float) -> dict[str, Any]:
        lost = int(self.samples_lost or 0)
        return {
            "after_sample": self.after_sample,
            "samples_lost": lost,
            "start_s": self.after_sample / rate_hz,
            "end_s": (self.after_sample + lost) / rate_hz,
            "journal_bytes": [self.start_byte, self.end_byte],
        }


@dataclass
class SalvagePlan:
    """Where the intact records of a journal lie, and the gaps between them."""

    n_channels: int
    records: list[tuple[int, int, int]] = field(default_factory=list)  # (byte, first, samples)
    gaps: list[JournalGap] = field(default_factory=list)
    contents: JournalContents | None = None

    @property
    def total_samples(self) -> int:
        """Samples per channel from the start to the end of the last intact record."""
        if not self.records:
            return 0
        _, first, samples = self.records[-1]
        return first + samples


def plan_salvage(folder: Path) -> SalvagePlan:
    """Locate every intact record and every damaged stretch between two intact records (a
    damaged end, as a crash leaves, is dropped and counted as ``dropped_bytes``).

    Raises
    ------
    DataError
        When a gap's sample count cannot be known: the samples after it could not be placed
        in time.
    """
    fh, n_channels = open_journal(folder)
    path = Path(folder) / JOURNAL_NAME
    plan = SalvagePlan(n_channels)
    info = plan.contents = JournalContents(n_channels, overload_chunks=[0] * n_channels)
    info.overload_first_sample = [None] * n_channels
    found: list[tuple[int, int, int]] = []  # (byte, samples, overload mask)
    with fh:
        size = os.fstat(fh.fileno()).st_size
        if size <= FILE_HEADER.size:
            return plan
        with mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as view:
            position = FILE_HEADER.size
            while position < size:
                record = _read_at(view, position, n_channels)
                if record is None:
                    at = _next_intact(view, position, n_channels)
                    if at < 0:
                        info.dropped_bytes = size - position
                        break
                    plan.gaps.append(JournalGap(len(found) + 1, position, at, 0))
                    _size_from_header(plan.gaps[-1], view, n_channels)
                    position = at
                    continue
                found.append((position, *record))
                position += RECORD_HEADER.size + n_channels * record[0] * 8
    usual = _usual_size([s for _, s, _ in found])
    gaps = iter(plan.gaps)
    gap = next(gaps, None)
    sample = 0
    for at, samples, mask in found:
        while gap is not None and gap.start_byte < at:
            gap.after_sample = sample
            if gap.samples_lost is None:
                _size_from_span(gap, usual, n_channels, path)
            sample += int(gap.samples_lost or 0)
            gap = next(gaps, None)
        for i in range(n_channels):
            if mask >> i & 1:
                info.overload_chunks[i] += 1
                if info.overload_first_sample[i] is None:
                    info.overload_first_sample[i] = sample
        plan.records.append((at, sample, samples))
        info.records += 1
        info.samples += samples
        sample += samples
    return plan


def _read_at(view: Any, at: int, n_channels: int) -> tuple[int, int] | None:
    """(samples, overload mask) of an intact record at byte ``at``, else None."""
    head = view[at : at + RECORD_HEADER.size]
    if len(head) < RECORD_HEADER.size:
        return None
    magic, channels, samples, mask, crc = RECORD_HEADER.unpack(head)
    end = at + RECORD_HEADER.size + channels * samples * 8
    if magic != RECORD_MAGIC or channels != n_channels or end > len(view):
        return None
    if zlib.crc32(view[at + RECORD_HEADER.size : end]) != crc:
        return None
    return samples, mask


def _next_intact(view: Any, after: int, n_channels: int) -> int:
    at = view.find(RECORD_MAGIC, after + 1)
    while at >= 0:
        if _read_at(view, at, n_channels) is not None:
            return int(at)
        at = view.find(RECORD_MAGIC, at + 1)
    return -1


def _usual_size(sizes: list[int]) -> int | None:
    """The sample count every full record has (all but the last alike), else None."""
    full = set(sizes[:-1]) if len(sizes) > 1 else set(sizes)
    return full.pop() if len(full) == 1 else None


def _size_from_header(gap: JournalGap, view: Any, n_channels: int) -> None:
    """The damaged record's own header, when intact and its length fills the gap exactly."""
    magic, channels, samples, _, _ = RECORD_HEADER.unpack(
        view[gap.start_byte : gap.start_byte + RECORD_HEADER.size]
    )
    if (
        magic == RECORD_MAGIC
        and channels == n_channels
        and RECORD_HEADER.size + channels * samples * 8 == gap.end_byte - gap.start_byte
    ):
        gap.samples_lost = samples
        gap.how = "its header, intact, gives its sample count"


def _size_from_span(gap: JournalGap, usual: int | None, n_channels: int, path: Path) -> None:
    """The gap's sample count from its byte span: a whole number of records of the size
    every full record has; refused otherwise."""
    span = gap.end_byte - gap.start_byte
    if usual is not None and span % (RECORD_HEADER.size + n_channels * usual * 8) == 0:
        count = span // (RECORD_HEADER.size + n_channels * usual * 8)
        gap.samples_lost = count * usual
        gap.how = f"its {span} bytes are {count} record(s) of {usual} samples, as every full one"
        return
    raise DataError(
        f"{path}: the damaged bytes {gap.start_byte}-{gap.end_byte} (after record "
        f"{gap.record - 1}, {gap.after_sample} samples per channel) do not tell how many "
        "samples they held, so the records after them cannot be placed in time; nothing was "
        "written and the journal is kept as it is: copy its folder somewhere safe"
    )


def iter_salvaged(
    folder: Path, plan: SalvagePlan, block_rows: int
) -> Iterator[tuple[np.ndarray, int]]:
    """(channels x samples block, index of its first sample) of the intact records, joined
    into blocks of about ``block_rows`` samples that never span a gap."""
    path = Path(folder) / JOURNAL_NAME
    n = plan.n_channels
    pending: list[np.ndarray] = []
    first = size = 0
    with open(path, "rb") as fh:
        for at, start, samples in plan.records:
            if pending and (start != first + size or size >= block_rows):
                yield np.concatenate(pending, axis=1), first
                pending, size = [], 0
            if not pending:
                first = start
            fh.seek(at + RECORD_HEADER.size)
            payload = fh.read(n * samples * 8)
            pending.append(np.frombuffer(payload, dtype=np.float64).reshape(n, samples))
            size += samples
    if pending:
        yield np.concatenate(pending, axis=1), first


def keep_salvaged_journal(folder: Path) -> Path:
    """Move a salvaged journal folder (once its raw file is sealed) beside the raw runs, under
    ``.journal-salvaged/``; return where it went."""
    base = folder.parent.parent / SALVAGED_DIR
    base.mkdir(exist_ok=True)
    target = base / folder.name
    n = 1
    while target.exists():
        n += 1
        target = base / f"{folder.name}.{n}"
    os.rename(folder, target)
    fsync_dir(base)
    fsync_dir(folder.parent)
    try:
        folder.parent.rmdir()  # .journal/ once empty
        fsync_dir(folder.parent.parent)
    except OSError:
        pass  # other journals are still there
    return target


def salvage_journal(
    folder: Path, raw_path: Path, run_id: str | None = None
) -> recorder.RecordResult:
    """Finalise a journal as :func:`~pipeline.acquire.recorder.finalise_journal` does, keeping
    the intact records after a damaged one: a partial raw run whose metadata lists the gaps
    (``gaps``: first sample after each, samples lost, time span, journal bytes) and says each
    in its warnings. A journal with no damage in its middle is finalised as usual. Returns
    the :class:`~pipeline.acquire.recorder.RecordResult` (``kept``: where the journal went)."""
    plan = plan_salvage(folder)
    if not plan.gaps:
        return recorder.finalise_journal(folder, raw_path, run_id)
    manifest = read_manifest(folder)
    if run_id is not None and run_id != manifest["run"]:
        manifest = recorder._renamed(manifest, run_id)
    assert plan.contents is not None
    disk_full = (folder / recorder.DISK_FULL_MARK).exists()
    meta = recorder._final_meta(manifest, plan.contents, "partial", disk_full)
    add_commands(meta, folder, plan.total_samples)
    rate_hz = float(meta["sample_rate_hz"]["actual"])
    lost = sum(int(g.samples_lost or 0) for g in plan.gaps)
    meta["warnings"] += [
        f"salvaged from a journal damaged in its middle: {lost} samples per channel lost in "
        f"{len(plan.gaps)} gap(s); the run is partial"
    ] + [g.describe(rate_hz) for g in plan.gaps]
    meta["gaps"] = [g.as_meta(rate_hz) for g in plan.gaps]
    names: list[str] = manifest["channels"]
    result = recorder.RecordResult(
        manifest["run"], "partial", plan.contents.samples, raw_path, meta["warnings"]
    )
    if not (raw_path.exists() and recorder._holds_recording(raw_path, manifest, plan.contents)):
        if raw_path.exists() and not manifest.get("replace"):
            raise RunExistsError(
                f"{raw_path}: exists and is another recording; the journal in {folder} is "
                "kept. Move the raw run away, or record again with --replace"
            )
        with RunWriter(
            raw_path, names, manifest["channel_meta"], meta, replace=bool(manifest.get("replace"))
        ) as writer:
            for block, first in iter_salvaged(folder, plan, ROW_GROUP_ROWS):
                columns = {TIME_COLUMN: (first + np.arange(block.shape[1])) / rate_hz}
                columns.update(zip(names, block, strict=True))
                writer.write(columns)
    result.kept = keep_salvaged_journal(folder)
    return result


def intact_stretches(meta: dict[str, Any], rows: int) -> list[tuple[int, int]]:
    """The row ranges ``[start, stop)`` of a raw run between its gaps (one range for a run
    without gaps). A gap's ``after_sample`` counts the samples recorded before it, lost ones
    included; the file holds only the kept ones."""
    bounds, lost = [0], 0
    for gap in meta.get("gaps") or []:
        bounds.append(int(gap["after_sample"]) - lost)
        lost += int(gap.get("samples_lost", 0))
    bounds.append(rows)
    return [(lo, hi) for lo, hi in itertools.pairwise(bounds) if hi > lo]


def gaps_text(meta: dict[str, Any]) -> str:
    """The gaps of a salvaged run in a few words: count, samples lost and where."""
    gaps = meta.get("gaps") or []
    spans = ", ".join(f"{g['start_s']:.6g}-{g['end_s']:.6g} s" for g in gaps[:3])
    lost = sum(int(g.get("samples_lost", 0)) for g in gaps)
    more = f" and {len(gaps) - 3} more" if len(gaps) > 3 else ""
    return f"{len(gaps)} gap(s), {lost} samples per channel lost at t = {spans}{more}"


def measured_stretch(meta: dict[str, Any], rows: int) -> tuple[int, int]:
    """The rows ``[start, stop)`` a raw run is measured over: the whole run, or a salvaged
    run's longest intact stretch (the first of the longest)."""
    return max(intact_stretches(meta, rows), key=lambda s: s[1] - s[0])


def lacks_matching_case(path: Path) -> bool:
    """Whether a raw run is salvaged and measured over a stretch after a gap, so that it has
    no matching case (footer only; an unreadable file says False here and its error where it
    is used)."""
    try:
        if not path.exists():
            return False
        meta, _ = read_run_schema(path)
        return bool(meta.get("gaps")) and measured_stretch(meta, run_rows(path))[0] > 0
    except (DataError, OSError, ValueError):
        return False


NO_MATCHING_CASE = (
    "salvaged from a damaged journal and measured over an intact stretch after a gap: no "
    "matching case is simulated (one driven from that stretch would start from rest where the "
    "stand was moving); record the run again with `aptmd acquire --replace` to compare it with "
    "the model"
)


def matching_case_rows(path: Path, meta: dict[str, Any], rows: int) -> int:
    """How many rows of a raw run its matching case covers: every row; for a salvaged run
    measured over its first stretch, that stretch (the stand started from rest there, as the
    model does). A salvaged run measured after a gap is refused: a matching case driven from
    that stretch would start from rest where the stand was moving, and aptmd does not
    interpolate across a gap."""
    if not meta.get("gaps"):
        return rows
    start, stop = measured_stretch(meta, rows)
    if start == 0:
        return stop
    raise DataError(
        f"{path}: the run has {gaps_text(meta)} (salvaged from a damaged journal) and is "
        "measured over an intact stretch after a gap: a matching case driven from that stretch "
        "would start from rest where the stand was moving, and aptmd does not interpolate across "
        "a gap, so the run has no matching case: record the run again with `aptmd acquire "
        f"{meta.get('campaign', 'CAMPAIGN')} --run {meta.get('run', 'RUN')} --replace` to "
        "compare it with the model"
    )
