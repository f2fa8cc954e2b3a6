"""What drives a run's matching case: its measured table acceleration, or the nominal sine,
delivered chunk by chunk so that an hour-long run is simulated in bounded memory.

A measured drive is the raw run's table channel cleaned by the same cleaning spec as the process
stage's (:func:`pipeline.signal.cleaning.plan_cleaning`: window, limit, whether the filter is
applied, DC rule; one pass finds the samples it replaces, which the drive then patches as it
reads the run), on the raw run's own time grid. A raw run without a uniform grid is resampled,
in memory, at its median step.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.acquire.salvage import matching_case_rows
from pipeline.errors import DataError
from pipeline.integrity import verify_raw_run
from pipeline.model import Sampled, Sine
from pipeline.signal.cleaning import plan_cleaning, steady_probe, window_for
from pipeline.store import iter_run_blocks, read_run_schema, run_rows

if TYPE_CHECKING:
    from pipeline.config import Campaign, Run

CHUNK_SAMPLES = 1 << 17
"""Samples per simulated chunk (10 s at 12.8 kHz): a chunk's simulation holds about 50 MB."""

Blocks = Iterator[tuple[np.ndarray, np.ndarray]]
"""Consecutive (time_s, table acceleration) blocks of a whole run."""


@dataclasses.dataclass(frozen=True)
class Drive:
    """The table acceleration that drives a matching case, on a uniform grid.

    ``blocks()`` reads it afresh each time it is called, as consecutive blocks; ``sine`` is the
    nominal sine when that is the drive (a measured drive is held first-order between samples).
    """

    sample_rate_hz: float
    samples: int
    blocks: Callable[[], Blocks]
    description: dict[str, Any]
    start_time: str | None
    warnings: tuple[str, ...] = ()
    sine: Sine | None = None
    resampled: bool = False  # a measured drive resampled from irregular times

    def excitation(self, time_s: np.ndarray, table: np.ndarray) -> Sine | Sampled:
        """The excitation over one chunk of the grid."""
        if self.sine is not None:
            return self.sine
        return Sampled(table, self.sample_rate_hz, start_s=float(time_s[0]))

    def chunks(self) -> Iterator[tuple[np.ndarray, ...]]:
        """The drive as chunks of ``CHUNK_SAMPLES + 1`` samples (fewer in the last one), each
        starting on the last sample of the one before, so that a simulation continued from a
        chunk's final state covers the whole run."""
        size = CHUNK_SAMPLES
        bounds = [(lo, min(lo + size, self.samples - 1)) for lo in range(0, self.samples - 1, size)]
        return _regroup(self.blocks(), bounds)


def _regroup(blocks: Blocks, bounds: list[tuple[int, int]]) -> Iterator[tuple[np.ndarray, ...]]:
    """The samples ``lo..hi`` (inclusive) of a stream of blocks, for each of ``bounds``
    (increasing, consecutive ones may share a sample)."""
    held: list[tuple[np.ndarray, ...]] = []  # blocks from absolute index ``start`` on
    start, end = 0, 0
    for lo, hi in bounds:
        while end <= hi:
            block = next(blocks)
            held.append(block)
            end += block[0].size
        joined = tuple(np.concatenate(parts) for parts in zip(*held, strict=True))
        yield tuple(a[lo - start : hi - start + 1] for a in joined)
        held, start = [tuple(a[hi - start :] for a in joined)], hi


def nominal_drive(
    sine: Sine, sample_rate_hz: float, samples: int, warnings: tuple[str, ...] = ()
) -> Drive:
    """The nominal sine on the grid k / sample_rate_hz, k = 0 .. samples - 1."""

    def blocks() -> Blocks:
        for lo in range(0, samples, CHUNK_SAMPLES):
            t = np.arange(lo, min(lo + CHUNK_SAMPLES, samples)) / sample_rate_hz
            yield t, sine(t)

    description = {"kind": "nominal sine", **sine.describe()}
    return Drive(sample_rate_hz, samples, blocks, description, None, warnings, sine)


def measured_drive(campaign: Campaign, run: Run, raw_path: Path, table_name: str) -> Drive:
    """The table channel of a raw run, cleaned as the process stage cleans it, on its uniform
    time grid; of a salvaged run, its first intact stretch, the one it is measured over (a run
    measured after a gap is refused: :func:`~pipeline.acquire.salvage.matching_case_rows`)."""
    verify_raw_run(raw_path)  # a raw file that changed since it was written is never used
    meta, fields = read_run_schema(raw_path)
    rows = run_rows(raw_path)
    samples = matching_case_rows(raw_path, meta, rows)
    if table_name not in fields:
        raise DataError(f"{raw_path}: no table column {table_name!r} to drive the simulation")
    rate = (meta.get("sample_rate_hz") or {}).get("actual")
    if samples < 2:
        raise DataError(f"{raw_path}: {samples} sample(s); a simulation needs at least 2")
    warnings: tuple[str, ...] = ()
    resampled = False
    if samples < rows:  # salvaged: the stretch before the first gap, at the recorded rate
        if rate is None:
            raise DataError(
                f"{raw_path}: a salvaged run without a sample rate has no matching case"
            )
        fs = float(rate)
        raw = _file_blocks(raw_path, table_name, samples)
        warnings = (
            f"salvaged run: simulated over its first intact stretch, t = 0-{samples / fs:.6g} s "
            f"({samples} of {rows} samples), the one its metrics are measured over",
        )
    elif rate is not None and _uniform(raw_path, float(rate)):
        fs = float(rate)
        raw = _file_blocks(raw_path, table_name)
    else:
        raw, fs = _resampled(raw_path, table_name)
        resampled = True
        warnings = (f"irregular sampling: the table signal was resampled at {fs:.6g} Hz",)
    proc = campaign.processing_for(run)
    window, _ = window_for(proc, fs)
    first = steady_probe(samples, fs, proc.steady_window_s, window)
    start = samples - min(samples, round(proc.steady_window_s * fs))
    probe = _tail(raw(), first)
    coupling = fields[table_name].get("coupling")
    spec, _ = plan_cleaning(proc, fs, samples, probe, start - first, coupling)
    offset = spec.dc_offset if spec.dc_removed else 0.0

    def shifted() -> Blocks:
        return ((t, v - offset) for t, v in raw())

    patch = (np.zeros(0, dtype=np.int64), np.zeros(0))
    if spec.applied:  # one pass of the filter: which samples it replaces, and by what
        patch = _patch(shifted(), spec)

    def blocks() -> Blocks:
        return _patched(shifted(), *patch)

    description = {
        "kind": "measured table",
        "file": raw_path.name,
        "channel": table_name,
        "outliers_replaced": int(patch[0].size),
        "offset_removed_m_s2": offset,
        "cleaning": spec.as_metadata(),
        "hold": "foh",
    }
    return Drive(fs, samples, blocks, description, meta.get("start_time"), warnings,
                 resampled=resampled)  # fmt: skip


def _file_blocks(path: Path, name: str, rows: int | None = None) -> Callable[[], Blocks]:
    """The (time, channel) row groups of a run file (its first ``rows``), read afresh at each
    call."""

    def blocks() -> Blocks:
        left = math.inf if rows is None else rows
        for block in iter_run_blocks(path, [name]):
            if left <= 0:
                return
            t, v = block["time_s"], block[name].astype(float)
            if t.size > left:
                t, v = t[: int(left)], v[: int(left)]
            left -= t.size
            yield t, v

    return blocks


def _resampled(path: Path, name: str) -> tuple[Callable[[], Blocks], float]:
    """A run without a uniform grid, resampled (in memory) at its median step."""
    t, values = (np.concatenate(parts) for parts in zip(*_file_blocks(path, name)(), strict=True))
    fs = 1.0 / float(np.median(np.diff(t)))
    uniform = t[0] + np.arange(t.size) / fs
    resampled = (uniform, np.interp(uniform, t, values))
    return lambda: iter([resampled]), fs


def _uniform(path: Path, sample_rate_hz: float) -> bool:
    """Whether the run's consecutive times step by 1 / rate throughout (to 1e-6 of a step)."""
    step, last = 1.0 / sample_rate_hz, None
    for block in iter_run_blocks(path, []):
        t = block["time_s"]
        steps = np.diff(t if last is None else np.concatenate([[last], t]))
        if not np.allclose(steps, step, rtol=1e-6, atol=0):
            return False
        last = t[-1]
    return True


def _tail(blocks: Blocks, first: int) -> np.ndarray:
    """The values of a stream of blocks from index ``first`` on."""
    parts, seen = [], 0
    for _, v in blocks:
        if seen + v.size > first:
            parts.append(v[max(0, first - seen) :])
        seen += v.size
    return np.concatenate(parts) if parts else np.zeros(0)


def _patch(blocks: Blocks, spec: Any) -> tuple[np.ndarray, np.ndarray]:
    """The samples the cleaning spec replaces in a stream of blocks (indices from the start)
    and their replacements (the window medians): a small fraction of the samples."""
    stream = spec.stream()
    indices, values, done = [], [], 0

    def keep(result: Any) -> None:
        nonlocal done
        flagged = np.flatnonzero(result.outlier)
        indices.append(done + flagged)
        values.append(result.cleaned[flagged])
        done += result.outlier.size

    for _, v in blocks:
        keep(stream.push(v))
    keep(stream.finish())
    return np.concatenate(indices), np.concatenate(values)


def _patched(blocks: Blocks, indices: np.ndarray, values: np.ndarray) -> Blocks:
    """The blocks with the samples at ``indices`` replaced by ``values``."""
    start = 0
    for t, v in blocks:
        lo, hi = np.searchsorted(indices, [start, start + v.size])
        if hi > lo:
            v = v.copy()
            v[indices[lo:hi] - start] = values[lo:hi]
        yield t, v
        start += v.size
