"""Ingest: foreign recordings (TDMS, LVM, CSV) into the raw run store.

A run that declares ``source`` in its campaign is ingested by ``ingest_campaign``; any file can
be ingested ad hoc into a declared run by ``ingest_file``. Campaign channels are matched to the
file's columns through ``columns`` (the run's, then the command line's), else by name, else by
order when the file holds exactly as many channels as the campaign. Units come from the file
unless ``units`` overrides them; a unit nobody gives stops the ingest. Nothing is resampled: a
file's own time column is kept (irregular sampling leaves ``sample_rate_hz.actual`` null), and
without one the time is ``i / rate`` from the file's waveform rate or the given rate.

A raw file is never overwritten without ``replace`` (and ``confirm``, when given, saying yes);
ingesting the same source again is a no-op (same sha256), a different source is refused.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Mapping
from concurrent.futures import Future
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.config import Campaign, Channel, Run, validate_id
from pipeline.errors import ConfigError, RunExistsError
from pipeline.formats import read_recording
from pipeline.formats.base import Recording, SourceChannel, blocks, require_regular_file
from pipeline.formats.timebase import TimeBase, time_base
from pipeline.layout import Layout
from pipeline.stages.ingest_source import (
    Column,
    hash_in_background,
    map_channels,
    relevant_problems,
    run_columns,
    sha256_file,
)
from pipeline.stages.progress import Progress
from pipeline.store import (
    ROW_GROUP_ROWS,
    TIME_COLUMN,
    RunWriter,
    read_run_schema,
    run_metadata,
    run_rows,
)

Confirm = Callable[[str], bool]
"""confirm(question) -> True to go ahead: asked before an existing raw run is replaced."""


@dataclass(frozen=True)
class IngestResult:
    """What one ingest did: ``written`` a raw file, found it ``unchanged``, or ``kept`` it
    (replace not confirmed)."""

    run_id: str
    path: Path
    action: str
    channels: tuple[str, ...]
    samples: int
    sample_rate_hz: float | None
    status: str
    warnings: tuple[str, ...]


def ingest_campaign(
    campaign: Campaign,
    layout: Layout,
    run_ids: list[str] | None = None,
    replace: bool = False,
    progress: Progress | None = None,
    confirm: Confirm | None = None,
) -> list[IngestResult]:
    """Ingest the campaign's runs that declare a ``source`` (or only ``run_ids``)."""
    if run_ids:
        runs = [campaign.run(rid) for rid in run_ids]
        for run in runs:
            if run.source is None:
                raise ConfigError(
                    f"{campaign.path}: run {run.id!r} declares no source; add source = "
                    f'"path/to/file" to it, or ingest a file ad hoc: aptmd ingest '
                    f"{campaign.id} --run {run.id} FILE"
                )
    else:
        runs = [run for run in campaign.runs if run.source is not None]
        if not runs:
            raise ConfigError(
                f"{campaign.path}: no run declares a source file to ingest; add source = "
                f'"..." to a [[runs]] block, or ingest a file ad hoc: aptmd ingest '
                f"{campaign.id} --run ID FILE"
            )
    return [
        _ingest(campaign, layout, run, source, {}, {}, None, None, replace, progress, confirm)
        for run in runs
        if (source := run.source) is not None
    ]


def ingest_file(
    campaign: Campaign,
    layout: Layout,
    run_id: str,
    file: str | Path,
    columns: Mapping[str, str] | None = None,
    units: Mapping[str, str] | None = None,
    sample_rate_hz: float | None = None,
    time_column: str | None = None,
    replace: bool = False,
    progress: Progress | None = None,
    confirm: Confirm | None = None,
) -> IngestResult:
    """Ingest one file into the declared run ``run_id``; arguments override the run's keys."""
    run = _declared_run(campaign, run_id, Path(file))
    names = {c.name for c in campaign.acquisition.channels}
    for what, mapping in (("--column", columns or {}), ("--unit", units or {})):
        for ch in mapping:
            if ch not in names:
                raise ConfigError(
                    f"{what} {ch}={mapping[ch]}: {ch!r} is not a channel of campaign "
                    f"{campaign.id!r}; use one of: {', '.join(sorted(names))}"
                )
    return _ingest(
        campaign,
        layout,
        run,
        Path(file),
        dict(columns or {}),
        dict(units or {}),
        sample_rate_hz,
        time_column,
        replace,
        progress,
        confirm,
    )


def _declared_run(campaign: Campaign, run_id: str, file: Path) -> Run:
    if any(r.id == run_id for r in campaign.runs):
        return campaign.run(run_id)
    validate_id(run_id, "run id")
    raise ConfigError(
        f"{campaign.path}: run {run_id!r} is not declared in this campaign; declare it in a "
        f'[[runs]] block with id = "{run_id}", its settings (length_m, excitation_hz, '
        f'reference) and, for a recording made elsewhere, source = "{file.name}"; then ingest '
        "again"
    )


def _ingest(
    campaign: Campaign,
    layout: Layout,
    run: Run,
    file: Path,
    columns: dict[str, str],
    units: dict[str, str],
    rate_hz: float | None,
    time_column: str | None,
    replace: bool,
    progress: Progress | None,
    confirm: Confirm | None = None,
) -> IngestResult:
    out = layout.raw_run(campaign.id, run.id)
    require_regular_file(file)  # a FIFO or a device would block or never end
    hashing: Future[str] = Future()
    if out.exists() and not replace:
        hashing.set_result(sha256_file(file))
        same = _unchanged(out, run, hashing.result())
        if same is not None:
            return same
    if out.exists() and replace and confirm and not confirm(f"Replace the raw run {out}?"):
        return IngestResult(run.id, out, "kept", (), 0, None, "", ())
    cancel = threading.Event()
    if not hashing.done():  # hashed while the file is read and converted (both free the GIL)
        hashing = hash_in_background(file, cancel)
    try:
        return _convert(
            campaign, layout, run, file, out, columns, units, rate_hz, time_column, replace,
            progress, hashing,
        )  # fmt: skip
    finally:
        cancel.set()  # an error: the hash is not needed, nothing may keep the process alive


def _convert(
    campaign: Campaign,
    layout: Layout,
    run: Run,
    file: Path,
    out: Path,
    columns: dict[str, str],
    units: dict[str, str],
    rate_hz: float | None,
    time_column: str | None,
    replace: bool,
    progress: Progress | None,
    hashing: Future[str],
) -> IngestResult:
    tick = progress or (lambda desc, done, total: None)
    tick(f"{run.id}: reading {file.name}", 0, 1)
    time_column = time_column or run.time_column
    with read_recording(file, time_column=time_column) as rec:  # a bad file is reported first
        tick(f"{run.id}: reading {file.name}", 1, 1)
        if out.exists() and not replace:
            raise _exists_error(out, run, file)
        pairs, warnings = map_channels(campaign, run, rec, {**run.columns, **columns})
        sources = [src for _, src in pairs]
        base = time_base(rec, sources, time_column, rate_hz or run.sample_rate_hz, warnings)
        columns_out = run_columns(campaign, rec, pairs, {**run.units, **units}, warnings, run.id)
        warnings[:0] = relevant_problems(rec, pairs)
        if rec.partial:
            warnings.append("the source file is truncated: the run is partial")
        status = "partial" if rec.partial else "complete"
        starts: list[str | None] = [s.start_time for _, s in pairs if s.start_time]
        starts = starts or [rec.start_time]

        def meta_of(digest: str) -> dict[str, Any]:
            return run_metadata(
                campaign,
                run,
                source=_source_document(file, digest, rec, pairs, base),
                status=status,
                requested_hz=base.requested_hz,
                actual_hz=base.actual_hz,
                start_time=min((s for s in starts if s), default=None),
                warnings=warnings,
            )

        _write(out, base, columns_out, meta_of, hashing, replace, tick, run.id)
    return IngestResult(
        run.id,
        out,
        "written",
        tuple(c.name for c in columns_out),
        base.samples,
        base.actual_hz,
        status,
        tuple(warnings),
    )


def _source_document(
    file: Path,
    digest: str,
    rec: Recording,
    pairs: list[tuple[Channel, SourceChannel]],
    base: TimeBase,
) -> dict[str, Any]:
    """Provenance: the source file, its sha256 and how its columns became the run."""
    return {
        "kind": "ingest",
        "file": str(file.resolve()),
        "sha256": digest,
        "format": rec.format,
        "size_bytes": file.stat().st_size,
        "columns": {ch.name: src.name for ch, src in pairs},
        "time_column": base.column,
        "time_offset_s": base.offset_s,
        "local_start_time": rec.properties.get("local_start_time"),
        "notes": list(rec.notes),
    }


def _unchanged(out: Path, run: Run, digest: str) -> IngestResult | None:
    """The result for a raw run already ingested from these very bytes, else None."""
    meta, fields = read_run_schema(out)
    source = meta.get("source", {})
    if source.get("kind") != "ingest" or source.get("sha256") != digest:
        return None
    rows = run_rows(out)
    rate = meta.get("sample_rate_hz", {}).get("actual")
    status = meta.get("status", "")
    return IngestResult(run.id, out, "unchanged", tuple(fields), rows, rate, status, ())


def _exists_error(out: Path, run: Run, file: Path) -> RunExistsError:
    source = read_run_schema(out)[0].get("source", {})
    return RunExistsError(
        f"{out}: already holds run {run.id!r} from another source "
        f"({source.get('kind', 'unknown')} {source.get('file', '')}); {file} was not ingested. "
        "A raw run is replaced only on request: add --replace"
    )


HELD_BLOCKS = 8
"""Blocks converted while the source's sha256 (named in the run's metadata, which opens the
file) is still being computed: they wait in memory, at most this many (64 MB for 3 channels)."""


def _write(
    out: Path,
    base: TimeBase,
    columns: list[Column],
    meta_of: Callable[[str], dict[str, Any]],
    digest: Future[str],
    replace: bool,
    tick: Progress,
    run_id: str,
) -> None:
    """The run file, block by block: each block read from the file, checked, converted and
    written (a recording never has to fit in memory); a bad sample leaves no file behind.
    The file is opened once the source's ``digest`` is known (see ``HELD_BLOCKS``)."""
    total = base.samples
    names = [c.name for c in columns]
    held: list[dict[str, np.ndarray]] = []
    with ExitStack() as stack:
        writer = None
        for start, stop in blocks(total, ROW_GROUP_ROWS):
            held.append({TIME_COLUMN: base.block(start, stop)})
            held[-1].update({c.name: c.si(start, stop, total) for c in columns})
            if writer is None and (digest.done() or len(held) == HELD_BLOCKS or stop == total):
                meta, metas = meta_of(digest.result()), {c.name: c.meta for c in columns}
                writer = stack.enter_context(RunWriter(out, names, metas, meta, replace=replace))
            while writer is not None and held:
                writer.write(held.pop(0))
            tick(f"{run_id}: writing {out.name}", stop, total)


def ingest_step(campaign: Campaign, layout: Layout, run_id: str) -> None:
    """``aptmd run``'s ingest of one run that declares a ``source``."""
    ingest_campaign(campaign, layout, run_ids=[run_id])
