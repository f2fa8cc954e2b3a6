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

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.config import Campaign, Channel, Run
from pipeline.errors import ConfigError, DataError, RunExistsError
from pipeline.formats import read_recording
from pipeline.formats.base import Recording, SourceChannel, reading
from pipeline.formats.timebase import TimeBase, time_base
from pipeline.layout import Layout
from pipeline.stages.progress import Progress
from pipeline.store import (
    ROW_GROUP_ROWS,
    TIME_COLUMN,
    RunWriter,
    channel_metadata,
    read_run_schema,
    run_metadata,
    run_rows,
)
from pipeline.store import sha256_file as store_sha256
from pipeline.units import to_si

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


def sha256_file(path: Path) -> str:
    """The sha256 of a file's bytes (hex), or a DataError naming it."""
    with reading(path):
        return store_sha256(path)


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
        _ingest(campaign, layout, run, run.source, {}, {}, None, None, replace, progress, confirm)
        for run in runs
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
    from pipeline.config import validate_id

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
    hashing = None
    if out.exists() and not replace:
        same = _unchanged(out, run, sha256_file(file))
        if same is not None:
            return same
    else:  # hash while the file is read and converted (both release the GIL)
        from concurrent.futures import ThreadPoolExecutor

        pool = ThreadPoolExecutor(1)
        hashing = pool.submit(sha256_file, file)
        pool.shutdown(wait=False)
    if out.exists() and replace and confirm and not confirm(f"Replace the raw run {out}?"):
        return IngestResult(run.id, out, "kept", (), 0, None, "", ())
    tick = progress or (lambda desc, done, total: None)
    tick(f"{run.id}: reading {file.name}", 0, 1)
    time_column = time_column or run.time_column
    rec = read_recording(file, time_column=time_column)  # a bad file is reported first
    tick(f"{run.id}: reading {file.name}", 1, 1)
    if out.exists() and not replace:
        raise _exists_error(out, run, file)
    pairs, warnings = _map_channels(campaign, run, rec, {**run.columns, **columns})
    sources = [src for _, src in pairs]
    base = time_base(rec, sources, time_column, rate_hz or run.sample_rate_hz, warnings)
    data, meta_by_channel = _convert(
        campaign, rec, pairs, {**run.units, **units}, base.samples, warnings
    )
    warnings[:0] = _relevant_problems(rec, pairs)
    digest = sha256_file(file) if hashing is None else hashing.result()
    if rec.partial:
        warnings.append("the source file is truncated: the run is partial")
    starts = [s.start_time for _, s in pairs if s.start_time] or [rec.start_time]
    meta = run_metadata(
        campaign,
        run,
        source=_source_document(file, digest, rec, pairs, base),
        status="partial" if rec.partial else "complete",
        requested_hz=base.requested_hz,
        actual_hz=base.actual_hz,
        start_time=min((s for s in starts if s), default=None),
        warnings=warnings,
    )
    _write(out, base, data, meta_by_channel, meta, replace, tick, run.id)
    return IngestResult(
        run.id,
        out,
        "written",
        tuple(data),
        base.samples,
        base.actual_hz,
        meta["status"],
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


def _map_channels(
    campaign: Campaign, run: Run, rec: Recording, columns: dict[str, str]
) -> tuple[list[tuple[Channel, SourceChannel]], list[str]]:
    chans = campaign.acquisition.channels
    warnings: list[str] = []
    if columns:
        pairs = [(ch, rec.channel(columns[ch.name])) for ch in chans if ch.name in columns]
        left = [ch.name for ch in chans if ch.name not in columns]
        if left:
            warnings.append(f"channels not mapped to a column, not in this run: {', '.join(left)}")
        return pairs, warnings
    found = {}
    for ch in chans:
        try:
            found[ch.name] = rec.channel(ch.name)
        except DataError:
            continue
    if len(found) == len(chans):
        return [(ch, found[ch.name]) for ch in chans], warnings
    filled = [c for c in rec.channels if c.samples]
    if not found and len(filled) == len(chans):
        pairs = list(zip(chans, filled, strict=True))
        desc = ", ".join(f"{ch.name} <- {src.name!r}" for ch, src in pairs)
        warnings.append(f"channels mapped to columns by order: {desc}")
        return pairs, warnings
    missing = [ch.name for ch in chans if ch.name not in found]
    known = ", ".join(repr(c.name) for c in rec.channels)
    example = f'{missing[0]} = "COLUMN"'
    raise DataError(
        f"{rec.path}: cannot tell which column holds channel {', '.join(missing)} (the file "
        f"holds {known}); map them with columns = {{ {example} }} in run {run.id!r}, or "
        f"--column {missing[0]}=COLUMN"
    )


def _convert(
    campaign: Campaign,
    rec: Recording,
    pairs: list[tuple[Channel, SourceChannel]],
    units: dict[str, str],
    samples: int,
    warnings: list[str],
) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
    data, metas = {}, {}
    declared = _declared_channel_keys(campaign)
    for ch, src in pairs:
        where = f"{rec.path}: column {src.name!r} (channel {ch.name})"
        unit = units.get(ch.name) or src.unit
        if not unit:
            raise DataError(
                f'{where}: the file gives no unit; add units = {{ {ch.name} = "g" }} to the '
                f"run, or --unit {ch.name}=UNIT (g, m/s^2, mm/s^2, in/s^2, V...)"
            )
        if units.get(ch.name) and src.unit and units[ch.name] != src.unit:
            warnings.append(f"{ch.name}: the file says {src.unit!r}; {units[ch.name]!r} is used")
        values = src.data[:samples]
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise DataError(
                f"{where}: {bad.size} NaN, infinite or empty samples (first at sample "
                f"{int(bad[0])}); fix the file or cut it before that sample"
            )
        conv = to_si(
            values, unit, role=ch.role, sensitivity_mv_per_g=ch.sensitivity_mv_per_g, where=where
        )
        warnings.extend(w.replace(f"{rec.path}: ", "") for w in conv.warnings)
        data[ch.name] = conv.values
        metas[ch.name] = channel_metadata(
            ch,
            unit=conv.unit,
            source_column=src.name,
            source_unit=conv.source_unit,
            **_undeclared_hardware(ch, declared),
        )
    return data, metas


HARDWARE_KEYS = ("sensitivity_mv_per_g", "range_g", "coupling", "iepe_current_ma")


def _declared_channel_keys(campaign: Campaign) -> dict[str, set[str]]:
    """The keys each channel's campaign entry states (defaults are not facts about a file)."""
    doc = campaign.document.get("acquisition", {}).get("channels", [])
    return {c.get("name", ""): set(c) for c in doc if isinstance(c, dict)}


def _undeclared_hardware(ch: Channel, declared: dict[str, set[str]]) -> dict[str, None]:
    return {k: None for k in HARDWARE_KEYS if k not in declared.get(ch.name, set())}


def _relevant_problems(rec: Recording, pairs: list[tuple[Channel, SourceChannel]]) -> list[str]:
    """The reader's problems, without those about columns this run does not use."""
    used = {src.name for _, src in pairs}
    others = [c.name for c in rec.channels if c.name not in used]
    return [p for p in rec.problems if not any(p.startswith(f"{o}: ") for o in others)]


def _write(
    out: Path,
    base: TimeBase,
    data: dict[str, np.ndarray],
    channel_meta: dict[str, dict[str, Any]],
    meta: dict[str, Any],
    replace: bool,
    tick: Progress,
    run_id: str,
) -> None:
    total = base.samples
    with RunWriter(out, list(data), channel_meta, meta, replace=replace) as writer:
        for start in range(0, total, ROW_GROUP_ROWS):
            stop = min(start + ROW_GROUP_ROWS, total)
            block = {TIME_COLUMN: base.time_s[start:stop]}
            block.update({k: v[start:stop] for k, v in data.items()})
            writer.write(block)
            tick(f"{run_id}: writing {out.name}", stop, total)
