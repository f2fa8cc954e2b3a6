"""The source side of an ingest: the source file's sha256 and the checks of its columns.

The sha256 is computed while the file is converted, in a daemon thread that stops when the
ingest fails (:func:`hash_in_background`), so nothing keeps the process alive after its error.
The campaign's channels are matched to the file's columns (:func:`map_channels`), each column's
unit is checked before a sample is read and its values as they are converted
(:class:`Column`): NaN, infinite or empty samples, and values that overflow in SI units, are
refused naming the file, column, channel, run and sample.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.config import Campaign, Channel, Run
from pipeline.errors import DataError
from pipeline.formats.base import Recording, SourceChannel, blocks, reading
from pipeline.store import ROW_GROUP_ROWS, channel_metadata
from pipeline.store import sha256_file as store_sha256
from pipeline.units import to_si


def sha256_file(path: Path) -> str:
    """The sha256 of a file's bytes (hex), or a DataError naming it."""
    with reading(path):
        return store_sha256(path)


def hash_in_background(file: Path, cancel: threading.Event) -> Future[str]:
    """The sha256 of ``file``, computed in a daemon thread that stops when ``cancel`` is set."""
    import hashlib

    result: Future[str] = Future()

    def work() -> None:
        try:
            digest = hashlib.sha256()
            with reading(file), open(file, "rb") as fh:
                while block := fh.read(1 << 20):
                    if cancel.is_set():
                        result.cancel()
                        return
                    digest.update(block)
            result.set_result(digest.hexdigest())
        except BaseException as exc:  # handed to whoever waits for the hash
            result.set_exception(exc)

    result.set_running_or_notify_cancel()
    threading.Thread(target=work, name=f"sha256 {file.name}", daemon=True).start()
    return result


def map_channels(
    campaign: Campaign, run: Run, rec: Recording, columns: dict[str, str]
) -> tuple[list[tuple[Channel, SourceChannel]], list[str]]:
    chans = campaign.acquisition.channels
    warnings: list[str] = []
    if columns:
        pairs = [(ch, rec.channel(columns[ch.name])) for ch in chans if ch.name in columns]
        _each_its_own_column(rec, run, pairs)
        left = [ch.name for ch in chans if ch.name not in columns]
        if left and campaign.acquisition.declared:  # channels from the runs' columns: each
            # run names its own, and another run's channel is no fact about this file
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


def _each_its_own_column(
    rec: Recording, run: Run, pairs: list[tuple[Channel, SourceChannel]]
) -> None:
    """Two channels read from one column would be the same signal under two names: a
    transmissibility of exactly 1, a frame that moves with the table."""
    seen: dict[str, str] = {}
    for ch, src in pairs:
        if src.name in seen:
            raise DataError(
                f"{rec.path}: channels {seen[src.name]} and {ch.name} of run {run.id!r} both "
                f"map column {src.name!r}; each channel needs its own column: fix the run's "
                "columns (or --column)"
            )
        seen[src.name] = ch.name


@dataclass(frozen=True)
class Column:
    """One channel of the run: the file's column it comes from and how it becomes SI."""

    name: str
    source: SourceChannel
    convert: Callable[[np.ndarray], Any]  # to_si for this column's unit
    where: str
    meta: dict[str, Any]
    run_id: str = ""

    def si(self, start: int, stop: int, samples: int) -> np.ndarray:
        """Samples ``start`` to ``stop`` in SI units; a DataError names the first sample that
        is not a number (and how many of the ``samples`` are not)."""
        values = self.source.data[start:stop]
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            rest = sum(self._bad(a, b) for a, b in blocks(samples, ROW_GROUP_ROWS) if a >= stop)
            raise DataError(
                f"{self.where}: {bad.size + rest} NaN, infinite or empty samples (first at "
                f"sample {start + int(bad[0])}); fix the file or cut it before that sample"
            )
        with np.errstate(over="ignore", invalid="ignore"):
            si = np.asarray(self.convert(values).values)
        bad = np.flatnonzero(~np.isfinite(si))
        if bad.size:  # a finite value in the file's unit can overflow in m/s^2 (1e308 g)
            raise DataError(
                f"{self.where}: run {self.run_id!r}, sample {start + int(bad[0])} "
                f"({values[bad[0]]:g} in the file) is not finite once converted to SI units "
                "(it overflows); fix the file or cut it before that sample"
            )
        return si

    def _bad(self, start: int, stop: int) -> int:
        return int(np.count_nonzero(~np.isfinite(self.source.data[start:stop])))


def run_columns(
    campaign: Campaign,
    rec: Recording,
    pairs: list[tuple[Channel, SourceChannel]],
    units: dict[str, str],
    warnings: list[str],
    run_id: str = "",
) -> list[Column]:
    """The run's channels with their units checked (the samples are converted as they are
    written); appends the conversions' notes to ``warnings``."""
    out = []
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
        convert = partial(
            to_si,
            unit_text=unit,
            role=ch.role,
            sensitivity_mv_per_g=ch.sensitivity_mv_per_g,
            where=where,
            sensitivity_v_per_m=ch.sensitivity_v_per_m,
            offset_v=ch.offset_v,
            channel=ch.name,
        )
        conv = convert(np.empty(0))  # the unit's checks and notes, before any sample is read
        warnings.extend(w.replace(f"{rec.path}: ", "") for w in conv.warnings)
        meta = channel_metadata(
            ch,
            unit=conv.unit,
            source_column=src.name,
            source_unit=conv.source_unit,
            **_undeclared_hardware(ch, declared),
        )
        out.append(Column(ch.name, src, convert, where, meta, run_id))
    return out


HARDWARE_KEYS = ("sensitivity_mv_per_g", "range_g", "coupling", "iepe_current_ma",
                 "sensitivity_v_per_m", "offset_v", "range_v")  # fmt: skip


def _declared_channel_keys(campaign: Campaign) -> dict[str, set[str]]:
    """The keys each channel's campaign entry states (defaults are not facts about a file)."""
    doc = campaign.document.get("acquisition", {}).get("channels", [])
    return {c.get("name", ""): set(c) for c in doc if isinstance(c, dict)}


def _undeclared_hardware(ch: Channel, declared: dict[str, set[str]]) -> dict[str, None]:
    return {k: None for k in HARDWARE_KEYS if k not in declared.get(ch.name, set())}


def relevant_problems(rec: Recording, pairs: list[tuple[Channel, SourceChannel]]) -> list[str]:
    """The reader's problems, without those about columns this run does not use."""
    used = {src.name for _, src in pairs}
    others = [c.name for c in rec.channels if c.name not in used]
    return [p for p in rec.problems if not any(p.startswith(f"{o}: ") for o in others)]
