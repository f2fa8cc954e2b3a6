"""What every reader returns: a ``Recording`` of ``SourceChannel`` objects, in file units.

A reader reads what it can honestly read and says what it met: ``problems`` are warnings that
end up in the run's metadata (a truncated file, a header that disagrees with the data,
irregular sampling), ``notes`` are harmless findings (a byte-order mark, a renamed duplicate
column). Readers never convert units or resample: the ingest stage does the former and nobody
does the latter.
"""

from __future__ import annotations

import contextlib
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO, overload

import numpy as np
import numpy.typing as npt

from pipeline.errors import DataError
from pipeline.store import ROW_GROUP_ROWS

if TYPE_CHECKING:
    import pandas as pd

TIME_NAMES = re.compile(
    r"^(time|timed|times|t|time_s|t_s|time_sec|x_value|seconds|sec|secs|elapsed|elapsed time"
    r"|zeit|tiempo|temps)"
    r"(\s*[\(\[]\s*(s|sec|ms)\s*[\)\]])?(\.\d+)?$",
    re.IGNORECASE,
)
# Steps that vary by less than this are regular: 0.1 % of the step, or the 1e-6 s rounding
# of times printed with six decimals (LabVIEW's and most exporters' default).
REGULAR_REL_TOL = 1e-3
REGULAR_ABS_TOL_S = 1.5e-6


class SampleSource:
    """A channel's samples read from the file on demand (a recording may be larger than memory):
    ``data[a:b]`` reads those samples as float64, ``np.asarray(data)`` reads them all. ``read``
    is ``read(offset, count) -> float64 array`` and raises DataError naming the file."""

    dtype = np.dtype(np.float64)
    ndim = 1

    def __init__(self, size: int, read: Callable[[int, int], np.ndarray]) -> None:
        self.size = int(size)
        self._read = read

    @property
    def shape(self) -> tuple[int]:
        return (self.size,)

    def __len__(self) -> int:
        return self.size

    @overload
    def __getitem__(self, key: int | np.integer[Any]) -> float: ...
    @overload
    def __getitem__(self, key: slice | np.ndarray) -> np.ndarray: ...

    def __getitem__(self, key: int | np.integer[Any] | slice | np.ndarray) -> float | np.ndarray:
        if isinstance(key, slice):
            start, stop, step = key.indices(self.size)
            if step == 1:
                return self._read(start, max(stop - start, 0))
        elif isinstance(key, int | np.integer):
            index = int(key) + self.size if key < 0 else int(key)
            if not 0 <= index < self.size:
                raise IndexError(f"sample {key} of {self.size}")
            value: float = self._read(index, 1)[0]  # a float64, as numpy's indexing gives
            return value
        return np.asarray(self)[key]

    def head(self, count: int) -> SampleSource:
        """The first ``count`` samples, still read on demand."""
        return SampleSource(min(count, self.size), self._read)

    def __array__(self, dtype: npt.DTypeLike | None = None, copy: bool | None = None) -> np.ndarray:
        values = self._read(0, self.size)
        return values if dtype is None else values.astype(dtype, copy=False)


Samples = np.ndarray | SampleSource
"""A channel's data: in memory, or read from the file block by block."""


def blocks(total: int, size: int) -> Iterator[tuple[int, int]]:
    """``(start, stop)`` of consecutive blocks of at most ``size`` over ``total`` samples."""
    for start in range(0, total, size):
        yield start, min(start + size, total)


@dataclass
class SourceChannel:
    """One channel of a recording, as the file holds it.

    ``name`` is the address a user writes in ``columns``: ``/'group'/'channel'`` for TDMS, the
    column heading for LVM and CSV (``"1"``, ``"2"``... for headerless files). ``data`` is
    float64 in the file's unit ``unit`` (None when the file does not say). The time base is
    ``sample_rate_hz`` (regular sampling from the file's own declaration) and/or ``time_s``
    (the file's own time column, seconds); ``time_column`` names that column.
    """

    name: str
    data: Samples
    unit: str | None = None
    sample_rate_hz: float | None = None
    time_s: Samples | None = None
    time_column: str | None = None
    start_time: str | None = None
    group: str | None = None
    aliases: tuple[str, ...] = ()
    properties: dict[str, Any] = field(default_factory=dict)

    @property
    def samples(self) -> int:
        return int(self.data.size)


@dataclass
class Recording:
    """A file's channels with their data, units and time bases, and what the reader met.

    A reader that reads samples on demand keeps the file open: use the recording as a context
    manager (or call :meth:`close`) once its data has been read."""

    path: Path
    format: str
    channels: list[SourceChannel]
    start_time: str | None = None
    problems: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    partial: bool = False
    time_columns: dict[str, Samples] = field(default_factory=dict)
    properties: dict[str, Any] = field(default_factory=dict)
    closers: list[Callable[[], None]] = field(default_factory=list, repr=False)

    def close(self) -> None:
        """Close what the reader kept open (a no-op for data read whole)."""
        while self.closers:
            self.closers.pop()()

    def __enter__(self) -> Recording:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def channel(self, name: str) -> SourceChannel:
        """The channel a user names: exact address first, then an alias, case-insensitively."""
        for ch in self.channels:
            if ch.name == name:
                return ch
        folded = name.strip().casefold()
        hits = [
            ch
            for ch in self.channels
            if folded in {ch.name.casefold(), *(a.casefold() for a in ch.aliases)}
        ]
        if len(hits) == 1:
            return hits[0]
        known = ", ".join(repr(ch.name) for ch in self.channels) or "none"
        what = "several columns match" if hits else "no such column"
        left = [p for p in self.problems + self.notes if "left out" in p and name in p]
        why = f" ({'; '.join(left)})" if left and not hits else ""
        raise DataError(f"{self.path}: column {name!r}: {what}{why}; the file holds: {known}")

    def time_column(self, name: str) -> tuple[str, Samples]:
        """A column holding time (s): one the reader recognised, or a data channel."""
        for key, values in self.time_columns.items():
            if key == name or key.casefold() == name.strip().casefold():
                return key, values
        ch = self.channel(name)
        return ch.name, ch.data


@dataclass(frozen=True)
class TimeSteps:
    """What one pass over a time column finds, block by block: whether every value is
    finite, the first sample not after its predecessor (None when it only increases), and the
    least and greatest step."""

    finite: bool
    first_non_increasing: int | None
    low: float
    high: float


def time_steps(time_s: Samples) -> TimeSteps:
    """:class:`TimeSteps` of a time column in memory or read on demand (a row group at a
    time, each read once)."""
    finite, first, low, high = True, None, np.inf, -np.inf
    for start in range(0, max(time_s.size - 1, 1), _STEP_BLOCK):
        block = np.asarray(time_s[start : start + _STEP_BLOCK + 1])
        finite = finite and bool(np.isfinite(block).all())
        steps = np.diff(block)
        if not steps.size:
            continue
        if first is None:
            bad = np.flatnonzero(~(steps > 0))
            first = start + int(bad[0]) + 1 if bad.size else None
        low, high = min(low, float(steps.min())), max(high, float(steps.max()))
    return TimeSteps(finite, first, low, high)


def regular_rate_hz(time_s: Samples, steps: TimeSteps | None = None) -> float | None:
    """The sample rate of a time column when its steps are regular, else None (``steps``:
    its :func:`time_steps`, when the caller has them).

    Regular: every step within the tolerance (``REGULAR_REL_TOL`` of the median step, or
    ``REGULAR_ABS_TOL_S``) of the median step. The rate is the mean over the whole column,
    (n - 1) / (t[-1] - t[0]), which is immune to the rounding of printed times. Callers check
    monotonicity first. The steps' least and greatest, found block by block, decide without
    the median unless their spread lies between one and two tolerances.
    """
    if time_s.size < 3:
        return None
    steps = steps or time_steps(time_s)
    low, high = steps.low, steps.high
    if low <= 0:  # the median is then found, and judged, as before
        median = float(np.median(np.diff(time_s)))
        if median <= 0:
            return None
    elif high - low <= _tolerance(low):
        median = low  # any value in [low, high] is within tolerance of every step
    elif high - low > 2 * _tolerance(high):
        return None  # no value is within tolerance of both the least and the greatest step
    else:
        median = float(np.median(np.diff(time_s)))
    if max(high - median, median - low) > _tolerance(median):
        return None
    return (time_s.size - 1) / float(time_s[-1] - time_s[0])


_STEP_BLOCK = ROW_GROUP_ROWS  # a Parquet time column is read a row group at a time


def _tolerance(step: float) -> float:
    return max(REGULAR_REL_TOL * step, REGULAR_ABS_TOL_S)


def first_non_increasing(time_s: Samples) -> int | None:
    """Index of the first sample whose time is not after its predecessor, or None."""
    return time_steps(time_s).first_non_increasing


def looks_like_time(name: str) -> bool:
    """A column heading that names time (``Time``, ``t [s]``, ``X_Value``...)."""
    return bool(TIME_NAMES.match(name.strip()))


def unique_names(names: list[str]) -> tuple[list[str], list[str]]:
    """Rename duplicates ``x``, ``x`` to ``x``, ``x.1`` (as pandas does); return notes too."""
    seen: dict[str, int] = {}
    out, notes = [], []
    taken = set(names)
    for name in names:
        if name not in seen:
            seen[name] = 0
            out.append(name)
            continue
        seen[name] += 1
        new = f"{name}.{seen[name]}"
        while new in taken:
            seen[name] += 1
            new = f"{name}.{seen[name]}"
        taken.add(new)
        out.append(new)
        notes.append(f"duplicated column name {name!r}: this copy is addressed as {new!r}")
    return out, notes


@contextlib.contextmanager
def reading(path: Path) -> Iterator[None]:
    """Turn the OS errors of reading ``path`` into one DataError naming it."""
    try:
        yield
    except FileNotFoundError:
        raise DataError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise DataError(f"{path}: is a folder, not a recording") from None
    except OSError as exc:
        raise DataError(f"{path}: cannot read it ({exc.strerror})") from None


def require_regular_file(path: Path) -> None:
    """Refuse at once what is not a regular file: a FIFO or a device would block a reader
    forever or never end (``/dev/zero``)."""
    import stat

    with reading(path):
        mode = Path(path).stat().st_mode
    if stat.S_ISDIR(mode):
        raise DataError(f"{path}: is a folder, not a recording")
    if not stat.S_ISREG(mode):
        kind = (
            "a FIFO (named pipe)" if stat.S_ISFIFO(mode)
            else "a character device" if stat.S_ISCHR(mode)
            else "a block device" if stat.S_ISBLK(mode)
            else "a socket" if stat.S_ISSOCK(mode)
            else "not a regular file"
        )  # fmt: skip
        raise DataError(
            f"{path}: is {kind}, not a recording file; aptmd reads recordings from regular "
            "files: save the data to a file first"
        )


PARSE_ROWS = ROW_GROUP_ROWS
"""Rows pandas parses at a time: a text recording costs its numbers (8 bytes a cell) and one
such chunk of text, instead of pandas' whole frame (about 4x the numbers)."""


@dataclass
class Columns:
    """Delimited data rows parsed into columns: ``values[c]`` float64 (empty cells and cells
    that are not numbers NaN) and ``text[c]``, how many cells of column c held text that is
    not a number."""

    values: list[np.ndarray]
    text: list[int]

    @property
    def rows(self) -> int:
        return int(self.values[0].size) if self.values else 0


def rows_at_most(nbytes: int, sample: list[str]) -> int:
    """How many rows ``nbytes`` of text can hold, judged by the shortest of the sampled rows
    (numbers printed alike have lines alike): what :func:`parse_columns` sets aside."""
    shortest = min((len(line) + 1 for line in sample if line.strip()), default=2)
    return nbytes // shortest + 1


def parse_columns(
    source: Path | BinaryIO,
    *,
    sep: str,
    ncols: int,
    decimal: str,
    encoding: str,
    rows_hint: int,
    skip: int = 0,
    drop_blank_rows: bool = False,
) -> Columns:
    """Delimited data rows as :class:`Columns` 0 .. ncols - 1, parsed by pandas's C parser
    from a path or a binary file, ``PARSE_ROWS`` rows at a time, each chunk written as float64
    into columns set aside for ``rows_hint`` rows (memory the rows do not fill is never
    touched; more rows than that grow them). Blank lines are skipped and bytes that do not
    decode replaced; with ``drop_blank_rows`` a row of empty cells (a line of separators) is
    no row. Raises pandas's ValueError or ParserError."""
    import pandas as pd

    reader = pd.read_csv(
        source,
        skiprows=skip,
        encoding=encoding,
        encoding_errors="replace",
        sep=sep,
        header=None,
        names=list(range(ncols)),
        decimal=decimal,
        skip_blank_lines=True,
        engine="c",
        chunksize=PARSE_ROWS,
        low_memory=False,  # each chunk typed whole (no mixed-type warning inside a chunk)
    )
    columns = [np.empty(max(rows_hint, 1)) for _ in range(ncols)]
    text = [0] * ncols
    rows = 0
    with reader:
        for frame in reader:
            if drop_blank_rows:
                blank = frame.isna().all(axis=1).to_numpy()
                if blank.any():
                    frame = frame[~blank]
            end = rows + len(frame)
            if columns and end > columns[0].size:
                columns = [_grown(col, max(2 * col.size, end), rows) for col in columns]
            for c in range(ncols):
                values, bad = _numbers(frame[c], decimal)
                columns[c][rows:end] = values
                text[c] += bad
            rows = end
    return Columns([col[:rows] for col in columns], text)


def _grown(values: np.ndarray, size: int, used: int) -> np.ndarray:
    out = np.empty(size)
    out[:used] = values[:used]
    return out


def ragged_end(values: np.ndarray) -> np.ndarray:
    """A column without the empty cells after its last value (a ragged column's end), as a
    view; the search costs a byte a sample, not an index array."""
    empty = np.isnan(values[::-1])
    last = values.size - int(empty.argmin()) if values.size and not empty.all() else 0
    return values[:last]


def _numbers(column: pd.Series, decimal: str = ".") -> tuple[np.ndarray, int]:
    """A parsed column as float64 (empty cells NaN) and how many cells held text that is not
    a number (read as NaN; quotes around a number are ignored). A column pandas could not
    type whole is read cell by cell with the file's decimal mark: in a file of decimal commas
    ``1.234`` (a thousands separator) is text, not 1.234, and ``0,5`` is 0.5. ``True`` and
    ``False`` are text, not 1 and 0."""
    import pandas as pd

    if column.dtype.kind in "fiu":
        return column.to_numpy(dtype=np.float64, na_value=np.nan), 0
    cells = column.astype("string").str.strip()
    plain = cells.str.replace('"', "", regex=False)
    if decimal != ".":
        plain = plain.where(~plain.str.contains(".", regex=False), "not a number")
        plain = plain.str.replace(decimal, ".", regex=False)
    numbers = pd.to_numeric(plain, errors="coerce")
    bad = int((numbers.isna() & cells.notna() & (cells != "")).sum())
    return numbers.to_numpy(dtype=np.float64, na_value=np.nan), bad
