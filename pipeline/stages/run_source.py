"""A raw run as the process stage reads it: verified, by row ranges and row groups (in memory
when short), an irregular one resampled, a salvaged one cut to its longest intact stretch, and
one too short to measure refused with :class:`TooShort`."""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pipeline.acquire.salvage import gaps_text, intact_stretches, measured_stretch
from pipeline.config_stand import run_setting
from pipeline.errors import DataError
from pipeline.integrity import unhashed_warning, verify_raw_run
from pipeline.store import READ_OPTIONS, TIME_COLUMN, read_run_schema

if TYPE_CHECKING:
    from pipeline.config import Campaign, Run
    from pipeline.layout import Layout

IN_MEMORY_ROWS = 1 << 21  # runs up to this many rows (2.7 min at 12.8 kHz) are read at once
MIN_SAMPLES = 16
"""Fewer samples than this are not measured (nor resampled): the run is kept as recorded."""


def imposed_drift(campaign: Campaign, layout: Layout, run: Run) -> str | None:
    """The frame drift a policy run's keys imposed on the virtual stand, in words ("stiffness
    -20 %"), when its raw file says the virtual stand recorded it; None for any other run (a
    real structure's drift is what the model lacks)."""
    if run.policy is None:
        return None
    change = {k: float(run_setting(run, k)) for k in ("stiffness_change", "damping_change")}
    raw_path = layout.raw_run(campaign.id, run.id)
    if not any(change.values()) or not raw_path.exists():
        return None
    if (read_run_schema(raw_path)[0].get("source") or {}).get("kind") != "virtual":
        return None
    return ", ".join(f"{k.split('_')[0]} {100 * v:+g} %" for k, v in change.items() if v)


class TooShort(DataError):
    """A raw run with fewer than :data:`MIN_SAMPLES` samples."""


class RunSource:
    """A raw run read by row ranges and row groups; irregular sampling is resampled in memory."""

    def __init__(self, path: Path) -> None:
        import pyarrow.parquet as pq

        self.path = path
        verify_raw_run(path)  # a raw file that changed since it was written is never used
        self.meta, self.fields = read_run_schema(path)
        self.names = list(self.fields)
        self._pf = pq.ParquetFile(path, **READ_OPTIONS)
        self.samples = self._pf.metadata.num_rows
        self._group_rows = [
            self._pf.metadata.row_group(i).num_rows for i in range(self._pf.num_row_groups)
        ]
        rate = (self.meta.get("sample_rate_hz") or {}).get("actual")
        self._memory: dict[str, np.ndarray] | None = None
        self.recorded: dict[str, np.ndarray] | None = None  # irregular runs: as recorded
        self.recorded_time: np.ndarray | None = None
        self.warnings: list[str] = []
        self.first_row = 0  # a run with gaps: its longest intact stretch, rows from here
        self.start_s = 0.0  # and the time of its first sample
        if self.meta.get("gaps"):
            self._longest_stretch(path, rate)
        if self.samples < MIN_SAMPLES:  # checked first: too few samples to resample, too
            raise TooShort(_too_short(self.samples))
        unhashed = unhashed_warning(path)  # accepted, but said: it could not be checked
        if unhashed:
            self.warnings.append(unhashed)
        if rate is None:
            rate = self._resample()
        elif self.samples <= IN_MEMORY_ROWS:
            self._memory = self._read_rows(0, self.samples)
        self.sample_rate_hz = float(rate)
        if self.samples < MIN_SAMPLES:
            raise TooShort(_too_short(self.samples))

    def _resample(self) -> float:
        table = self._pf.read()
        t = table.column(TIME_COLUMN).to_numpy()
        step = float(np.median(np.diff(t)))
        uniform = t[0] + np.arange(math.floor((t[-1] - t[0]) / step) + 1) * step
        self._memory = {TIME_COLUMN: uniform}
        self.recorded_time = t
        self.recorded = {name: table.column(name).to_numpy() for name in self.names}
        for name in self.names:
            self._memory[name] = np.interp(uniform, t, self.recorded[name])
        self.samples = uniform.size
        self.warnings.append(
            f"irregular sampling: resampled to {1 / step:.6g} Hz (the median step) by linear "
            "interpolation for the spectra, envelopes and settling times"
        )
        return 1.0 / step

    def _longest_stretch(self, path: Path, rate: float | None) -> None:
        """Measure a salvaged run (gaps in its ``aptmd`` document) over its longest intact
        stretch only: nothing is interpolated across a gap, and a stretch holds contiguous
        samples at the recorded rate, so every metric means what it means for a whole run."""
        if rate is None:
            raise DataError(
                f"{path}: the run has {gaps_text(self.meta)} and no regular sample rate, so its "
                "intact stretches cannot be told apart; record the run again (`aptmd acquire "
                "--replace`)"
            )
        stretches = intact_stretches(self.meta, self.samples)
        lo, hi = measured_stretch(self.meta, self.samples)
        total = self.samples
        self.first_row, self.samples = lo, hi - lo
        first = self._read_rows(0, 1)[TIME_COLUMN]
        self.start_s = float(first[0]) if first.size else 0.0
        end_s = self.start_s + (self.samples - 1) / float(rate)
        self.warnings.append(
            f"salvaged run with {gaps_text(self.meta)}: measured over its longest intact "
            f"stretch only, t = {self.start_s:.6g}-{end_s:.6g} s ({self.samples} of {total} "
            f"samples per channel kept in the file, stretch {stretches.index((lo, hi)) + 1} of "
            f"{len(stretches)}); the gaps and the other stretches were skipped, not interpolated"
        )

    def _read_rows(self, start: int, stop: int) -> dict[str, np.ndarray]:
        """Rows ``[start, stop)`` of the measured stretch, read from the file."""
        start, stop = start + self.first_row, stop + self.first_row
        bounds = np.concatenate([[0], np.cumsum(self._group_rows)])
        first = int(np.searchsorted(bounds, start, side="right") - 1)
        last = int(np.searchsorted(bounds, stop, side="left"))
        table = self._pf.read_row_groups(list(range(first, last)))
        offset = int(bounds[first])
        return {
            n: table.column(n).to_numpy()[start - offset : stop - offset]
            for n in table.column_names
        }

    def rows(self, start: int, stop: int) -> dict[str, np.ndarray]:
        """Columns for rows ``[start, stop)``."""
        if self._memory is not None:
            return {k: v[start:stop] for k, v in self._memory.items()}
        return self._read_rows(start, stop)

    def blocks(self) -> Iterator[dict[str, np.ndarray]]:
        """The whole run (or measured stretch), block by block."""
        if self._memory is not None:
            yield self._memory
            return
        lo, hi, at = self.first_row, self.first_row + self.samples, 0
        for i, size in enumerate(self._group_rows):
            if at < hi and at + size > lo:
                table = self._pf.read_row_group(i)
                cut = slice(max(lo - at, 0), min(hi - at, size))
                yield {n: table.column(n).to_numpy()[cut] for n in table.column_names}
            at += size


def _too_short(samples: int) -> str:
    return (
        f"not measured: {samples} samples, fewer than the {MIN_SAMPLES} that cleaning and the "
        "metrics need; kept as recorded"
    )
