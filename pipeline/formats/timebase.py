"""The time axis of a run built from a recording's channels: the file's own time column, or
``i / rate`` from the file's declared rate (or the rate given). Nothing is resampled.

The time column wins over any declared rate; channels of different lengths are cut to the
shortest (with a warning); channels with different time columns or rates are refused, as is a
time column with gaps or one that does not increase.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.config_rules import INGEST_MAX_RATE_HZ, INGEST_MIN_RATE_HZ
from pipeline.errors import DataError
from pipeline.formats.base import (
    Recording,
    Samples,
    SampleSource,
    SourceChannel,
    regular_rate_hz,
    time_steps,
)


@dataclass
class TimeBase:
    """The samples kept, the declared and measured rates (None when irregular), the time
    column used, that column's first value, and the column itself (None without a time
    column: then sample i is at i / rate). Seconds from the run start are made block by
    block."""

    samples: int
    requested_hz: float | None
    actual_hz: float | None
    column: str | None
    offset_s: float
    time_s: Samples | None = None

    def block(self, start: int, stop: int) -> np.ndarray:
        """Seconds from the run start of samples ``start`` to ``stop``."""
        if self.time_s is not None:
            return np.asarray(self.time_s[start:stop], dtype=np.float64) - self.offset_s
        assert self.actual_hz is not None  # a time base without a time column has its rate
        return np.arange(start, stop, dtype=np.float64) / self.actual_hz


def time_base(
    rec: Recording,
    sources: list[SourceChannel],
    time_column: str | None,
    rate_hz: float | None,
    warnings: list[str],
) -> TimeBase:
    """The run's time axis for ``sources`` (channels of ``rec``); appends to ``warnings``.

    ``time_column`` names a column to use as time; ``rate_hz`` is the rate given for files
    without time. Raises DataError naming the file for an empty column, a missing rate, a time
    column with gaps or going backwards, or columns on different time bases.
    """
    for src in sources:
        if not src.samples:
            raise DataError(f"{rec.path}: column {src.name!r} is empty; map another column")
    lengths = {src.name: src.samples for src in sources}
    samples = min(lengths.values())
    if len(set(lengths.values())) > 1:
        desc = ", ".join(f"{k}: {v}" for k, v in lengths.items())
        warnings.append(f"columns differ in length ({desc}): the run keeps the first {samples}")
    name: str | None
    time: Samples | None
    if time_column:
        name, time = rec.time_column(time_column)
    else:
        name, time = shared_time(rec, sources)
    if time is None:
        return rate_time_base(rec, sources, rate_hz, samples, warnings)
    if rate_hz:
        warnings.append(f"the given rate {rate_hz:g} Hz is unused: the file has a time column")
    if time.size < samples:
        warnings.append(f"time column {name!r} holds only {time.size} samples: the run keeps them")
        samples = time.size
    if isinstance(time, SampleSource):  # a Parquet source's: kept on disk, read by blocks
        time = time.head(samples)
    else:
        time = np.asarray(time[:samples], dtype=np.float64)
    steps = time_steps(time)  # one pass: a Parquet source's column is read once here
    if not steps.finite:
        bad_cells = _non_finite(time)
        raise DataError(
            f"{rec.path}: time column {name!r} has {bad_cells.size} empty, non-numeric or "
            f"non-finite cells (first at sample {int(bad_cells[0])}; a heading or a comment "
            "repeated inside the data is such a row): fix the file or cut it before that sample"
        )
    bad = steps.first_non_increasing
    if bad is not None:
        raise DataError(
            f"{rec.path}: time column {name!r} is not increasing at sample {bad} "
            f"({time[bad - 1]:.9g} s then {time[bad]:.9g} s); fix or cut the file there"
        )
    if samples > 1:
        span_s = float(time[samples - 1]) - float(time[0])
        _check_rate(
            rec,
            (samples - 1) / span_s,
            f"the mean rate of time column {name!r} ({samples} samples over {span_s:g} s)",
            "the column must hold seconds: fix its values, or map another time column",
        )
    actual = regular_rate_hz(time, steps)
    if actual is None and not any("irregular sampling" in p for p in rec.problems):
        warnings.append(
            f"irregular sampling in {name!r}: the real time column is kept, nothing resampled"
        )
    declared = [s.properties.get("declared_rate_hz") for s in sources]
    requested = declared[0] if declared and declared[0] else actual
    return TimeBase(samples, requested, actual, name, float(time[0]), time)


def _non_finite(time_s: Samples) -> np.ndarray:
    """Indices of the time column's samples that are not finite numbers, block by block."""
    found = [
        start + np.flatnonzero(~np.isfinite(np.asarray(time_s[start : start + BLOCK])))
        for start in range(0, time_s.size, BLOCK)
    ]
    return np.concatenate(found) if found else np.empty(0, dtype=np.intp)


BLOCK = 1 << 16


def shared_time(rec: Recording, sources: list[SourceChannel]) -> tuple[str | None, Samples | None]:
    own = [(src.time_column, src.time_s) for src in sources if src.time_s is not None]
    if not own:
        return None, None
    if len(own) < len(sources):
        raise DataError(f"{rec.path}: some mapped columns have a time column and some do not")
    first_name, first = own[0]
    for name, other in own[1:]:
        n = min(first.size, other.size)
        if other is not first and not np.array_equal(first[:n], other[:n]):
            raise DataError(
                f"{rec.path}: the mapped columns have different time columns ({first_name!r}, "
                f"{name!r}); ingest them as separate runs, or pick one with time_column"
            )
    return first_name, first


def rate_time_base(
    rec: Recording,
    sources: list[SourceChannel],
    rate_hz: float | None,
    samples: int,
    warnings: list[str],
) -> TimeBase:
    rates = {src.name: src.sample_rate_hz for src in sources}
    known = [r for r in rates.values() if r]
    if rate_hz:
        if known and not np.allclose(known, rate_hz, rtol=1e-9):
            warnings.append(f"the file says {known[0]:g} Hz; the given {rate_hz:g} Hz is used")
        rate = float(rate_hz)
    elif len(known) < len(rates):
        raise DataError(
            f"{rec.path}: no sample rate: the file has no time column and no rate for "
            f"{', '.join(k for k, v in rates.items() if not v)}; give --sample-rate HZ, or "
            "sample_rate_hz = ... in the run"
        )
    elif not np.allclose(known, known[0], rtol=1e-9):
        desc = ", ".join(f"{k}: {v:g} Hz" for k, v in rates.items())
        raise DataError(
            f"{rec.path}: the mapped columns have different rates ({desc}); nothing is "
            "resampled: ingest them as separate runs"
        )
    else:
        rate = float(known[0])
        _check_rate(
            rec,
            rate,
            f"the rate the file declares for {sources[0].name!r}",
            "give the real rate with --sample-rate HZ (or sample_rate_hz = ... in the run)",
        )
    return TimeBase(samples, rate, rate, None, 0.0)


def _check_rate(rec: Recording, rate_hz: float, what: str, fix: str) -> None:
    """Refuse a rate no recording has (the limits of ``--sample-rate``): a waveform increment
    of 1e-12 s or a time column in the wrong unit would give a run of the wrong length."""
    if not INGEST_MIN_RATE_HZ <= rate_hz <= INGEST_MAX_RATE_HZ:
        raise DataError(
            f"{rec.path}: {what} is {rate_hz:g} Hz, outside the {INGEST_MIN_RATE_HZ:g} to "
            f"{INGEST_MAX_RATE_HZ:g} Hz a recording can have; {fix}"
        )
