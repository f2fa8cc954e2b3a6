"""Chunk-by-chunk versions of the windowed computations, for runs too long to hold in memory.

Each class takes consecutive chunks and gives exactly what the whole-signal function gives
(tests hold the equality); memory is one chunk plus a window.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike

from pipeline.arrays import AnyArray, FloatArray, IntArray
from pipeline.signal._checks import InsufficientSignalError, samples_per_cycle


class OverlapStream:
    """Apply a centred windowed function ``func`` chunk by chunk.

    ``func(buffer) -> tuple of arrays`` must give outputs whose sample i depends only on
    ``buffer[i - halo : i + halo + 1]`` (``func`` itself handles the buffer's ends, e.g. by
    mirroring). Outputs are emitted once no later chunk can change them: a chunk's last
    ``halo`` samples wait for the next chunk or :meth:`finish`.

    Parameters
    ----------
    halo : int
        Half-width of the window in samples.
    func : callable
        The windowed computation.
    n_outputs : int
        Number of arrays ``func`` returns.
    min_total : int
        Fewest samples the whole signal must hold.
    what : str
        Name of the computation in error messages.
    """

    def __init__(
        self,
        halo: int,
        func: Callable[[FloatArray], tuple[AnyArray, ...]],
        n_outputs: int,
        *,
        min_total: int = 1,
        what: str = "windowed computation",
    ) -> None:
        self.halo = int(halo)
        self._func = func
        self._n = n_outputs
        self._min_total = max(1, min_total)
        self._what = what
        self._buffer = np.empty(0)
        self._context = 0  # leading buffer samples already emitted (context only)
        self.emitted = 0
        self._finished = False

    def _empty(self) -> tuple[AnyArray, ...]:
        return tuple(np.empty(0) for _ in range(self._n))

    def push(self, chunk: ArrayLike) -> tuple[AnyArray, ...]:
        """Add the next chunk; return the outputs that are final so far."""
        if self._finished:
            raise RuntimeError(f"{self._what}: push called after finish()")
        arr = np.asarray(chunk, dtype=np.float64)  # callers validate their raw input
        buf = np.concatenate([self._buffer, arr]) if self._buffer.size else arr
        h, ctx = self.halo, self._context
        stop = buf.size - h
        if stop <= ctx or buf.size < max(self._min_total, 2 * h + 1):
            self._buffer = buf
            return self._empty()
        outs = tuple(o[ctx:stop] for o in self._func(buf))
        self.emitted += stop - ctx
        keep = min(buf.size, 2 * h)
        self._buffer = buf[buf.size - keep :].copy()
        self._context = keep - h
        return outs

    def finish(self) -> tuple[AnyArray, ...]:
        """Flush the last samples (the function handles the true end of the signal)."""
        self._finished = True
        buf = self._buffer
        total = self.emitted + buf.size - self._context
        if total < self._min_total:
            raise InsufficientSignalError(
                f"{self._what}: the signal holds {total} samples, fewer than the "
                f"{self._min_total} needed"
            )
        if buf.size == self._context:
            return self._empty()
        return tuple(o[self._context :] for o in self._func(buf))


def envelope_stream(sample_rate_hz: float, frequency_hz: float) -> OverlapStream:
    """Chunked :func:`pipeline.signal.metrics.envelope` (peak envelope over one period).

    Parameters
    ----------
    sample_rate_hz, frequency_hz : float
        In Hz.

    Returns
    -------
    OverlapStream
        Its ``push(chunk)`` returns the envelope of the samples it can finish, ``finish()`` the
        rest.
    """
    from scipy import ndimage

    size = max(1, round(samples_per_cycle(sample_rate_hz, frequency_hz, "envelope")))
    # maximum_filter1d centres a window of `size` at offset size // 2 (origin 0)
    halo = size // 2 + 1

    def func(buf: FloatArray) -> tuple[FloatArray]:
        return (ndimage.maximum_filter1d(np.abs(buf), size=size, mode="nearest"),)

    return OverlapStream(halo, func, 1, what="envelope")


def abs_envelope_stream(sample_rate_hz: float, frequency_hz: float) -> OverlapStream:
    """:func:`envelope_stream` for input that is already ``|x|`` (saves a pass).

    Parameters
    ----------
    sample_rate_hz, frequency_hz : float
        In Hz.

    Returns
    -------
    OverlapStream
    """
    from scipy import ndimage

    size = max(1, round(samples_per_cycle(sample_rate_hz, frequency_hz, "envelope")))

    def func(buf: FloatArray) -> tuple[FloatArray]:
        return (ndimage.maximum_filter1d(buf, size=size, mode="nearest"),)

    return OverlapStream(size // 2 + 1, func, 1, what="envelope")


class SettlingTracker:
    """Chunked settling index: the last sample at or after ``start_index`` outside a band.

    Feed consecutive pieces of the response (e.g. from :func:`envelope_stream`). The last
    ``edge`` samples are not judged: a peak envelope's window is cut to half a period at the
    record's end, where it may see only the smaller of a response's positive and negative
    crests (a sensor offset, a harmonic) and leave the band although the response did not.
    """

    def __init__(
        self, target: float, tolerance: float, start_index: int = 0, edge: int = 0
    ) -> None:
        self.target, self.tolerance, self.start_index = float(target), float(tolerance), start_index
        self.edge = max(0, int(edge))
        self.seen = 0
        self.last_outside = -1  # among the samples before the held ones
        self._held = np.zeros(0, dtype=bool)  # outside flags of the last ``edge`` samples

    def push(self, response: ArrayLike) -> None:
        """Add the next piece of the response."""
        arr = np.asarray(response, dtype=float)
        flags = np.abs(arr - self.target) > self.tolerance
        flags[: max(0, self.start_index - self.seen)] = False
        held = np.concatenate([self._held, flags])
        first = self.seen + arr.size - held.size  # index of held[0]
        keep = min(self.edge, held.size)
        done = held[: held.size - keep]
        if done.any():
            self.last_outside = first + int(np.flatnonzero(done)[-1])
        self._held = held[held.size - keep :]
        self.seen += arr.size

    def settling_time_s(self, sample_rate_hz: float) -> float:
        """Seconds from ``start_index`` to the first sample after the last one outside; NaN
        when the last judged sample is outside, 0 when none is."""
        judged = self.seen - self._held.size
        if self.last_outside >= judged - 1 and self.last_outside >= 0:
            return float("nan")
        settled = max(self.last_outside + 1, self.start_index)
        return (settled - self.start_index) / sample_rate_hz


class CyclePeakStream:
    """Chunked :func:`pipeline.signal.metrics.cycle_peaks`: ``max |x|`` of each whole cycle.

    Cycle k spans global samples ``[round(k P), round((k + 1) P))``, ``P = fs / f``.
    """

    def __init__(self, sample_rate_hz: float, frequency_hz: float) -> None:
        self.period = samples_per_cycle(sample_rate_hz, frequency_hz, "per-cycle peaks")
        self._buffer = np.empty(0)
        self._start = 0  # global index of the buffer's first sample (a cycle start)
        self._k = 0  # index of the cycle starting at _start
        self._peaks: list[FloatArray] = []

    def push(self, chunk: ArrayLike) -> None:
        """Add the next chunk."""
        self.push_abs(np.abs(np.asarray(chunk, dtype=float)))

    def push_abs(self, magnitude: FloatArray) -> None:
        """Add the next chunk given as ``|x|`` already."""
        buf = np.concatenate([self._buffer, magnitude]) if self._buffer.size else magnitude
        end = self._start + buf.size
        k_last = int(np.floor(end / self.period + 1e-9))
        bounds = np.rint(np.arange(self._k, k_last + 1) * self.period).astype(np.int64)
        bounds = bounds[bounds <= end]
        if bounds.size >= 2:
            local = bounds - self._start
            self._peaks.append(np.maximum.reduceat(buf[: local[-1]], local[:-1]))
            self._k += bounds.size - 1
            self._buffer = buf[local[-1] :]
            self._start = int(bounds[-1])
        else:
            self._buffer = buf

    def peaks(self) -> FloatArray:
        """Peaks of the whole cycles seen so far (the incomplete last cycle is left out)."""
        return np.concatenate(self._peaks) if self._peaks else np.empty(0)


class ClippingStream:
    """Chunked :func:`pipeline.signal.metrics.detect_clipping` (runs at the extremes).

    Only samples equal to the running maximum or minimum are looked at, so a chunk costs two
    comparisons.
    """

    def __init__(self, min_run: int = 3) -> None:
        self.min_run = min_run
        self.high = -np.inf
        self.low = np.inf
        self.seen = 0
        # per extreme: finished run lengths, and the open run at the end of the last chunk
        self._runs: dict[str, list[int]] = {"high": [], "low": []}
        self._open: dict[str, int] = {"high": 0, "low": 0}

    def push(self, chunk: ArrayLike) -> None:
        """Add the next chunk."""
        arr = np.asarray(chunk, dtype=float)
        if arr.size == 0:
            return
        for side, value in (("high", float(arr.max())), ("low", float(arr.min()))):
            current = self.high if side == "high" else self.low
            beyond = value > current if side == "high" else value < current
            if beyond:
                self._runs[side], self._open[side] = [], 0
                current = value
                if side == "high":
                    self.high = value
                else:
                    self.low = value
            if value == current:
                self._add_runs(side, np.flatnonzero(arr == current), arr.size)
            elif self._open[side]:
                self._close(side)
        self.seen += arr.size

    def _add_runs(self, side: str, idx: IntArray, size: int) -> None:
        breaks = np.flatnonzero(np.diff(idx) != 1)
        starts = np.r_[idx[0], idx[breaks + 1]]
        ends = np.r_[idx[breaks], idx[-1]] + 1
        lengths = list(ends - starts)
        if starts[0] == 0:
            lengths[0] += self._open[side]
        elif self._open[side]:
            self._close(side)
        self._open[side] = 0
        if ends[-1] == size:
            self._open[side] = int(lengths.pop())
        self._runs[side].extend(int(n) for n in lengths)

    def _close(self, side: str) -> None:
        self._runs[side].append(self._open[side])
        self._open[side] = 0

    def result(self) -> tuple[int, int]:
        """(clipped samples, runs) at the final maximum and minimum."""
        lengths = []
        for side in ("high", "low") if self.high != self.low else ("high",):
            lengths += [n for n in [*self._runs[side], self._open[side]] if n >= self.min_run]
        return int(sum(lengths)), len(lengths)


class SuffixMaxima:
    """The suffix-maximum records of ``|x|``: samples larger than every later sample.

    They answer, after the last chunk, "where is the last sample above a level" and "what is the
    largest sample from index J on" exactly, for levels not known in advance (the free-decay
    settling band is a fraction of the peak). A decaying oscillation has about one record per
    half cycle, so memory stays small.
    """

    def __init__(self) -> None:
        self._index = np.empty(0, dtype=np.int64)
        self._value = np.empty(0)
        self.seen = 0

    def push(self, chunk: ArrayLike) -> None:
        """Add the next chunk of samples (their magnitudes are taken)."""
        mag = np.abs(np.asarray(chunk, dtype=float))
        if mag.size == 0:
            return
        after = np.maximum.accumulate(mag[::-1])[::-1]  # max of mag[j:]
        later = np.r_[after[1:], -np.inf]  # max of mag[j + 1:]
        rec = np.flatnonzero(mag > later)
        keep = self._value > after[0]
        self._index = np.r_[self._index[keep], rec + self.seen]
        self._value = np.r_[self._value[keep], mag[rec]]
        self.seen += mag.size

    def last_above(self, level: float) -> int:
        """Index of the last sample with magnitude > ``level`` (-1 if none)."""
        above = np.flatnonzero(self._value > level)
        return int(self._index[above[-1]]) if above.size else -1

    def max_from(self, start: int) -> float:
        """Largest magnitude at or after sample ``start`` (NaN past the end)."""
        later = np.flatnonzero(self._index >= start)
        return float(self._value[later[0]]) if later.size else float("nan")


def free_decay_settling_s(
    maxima: SuffixMaxima,
    sample_rate_hz: float,
    frequency_hz: float,
    band: float,
    start_index: int = 0,
) -> float:
    """:func:`pipeline.signal.settling.free_decay_settling_time_s` from :class:`SuffixMaxima`.

    With the one-period peak envelope of window ``s``, the envelope exceeds a level at sample i
    exactly when a sample in ``[i - s // 2, i + s - 1 - s // 2]`` does.

    Parameters
    ----------
    maxima : SuffixMaxima
        The suffix maxima of ``|x|`` over the whole record.
    sample_rate_hz, frequency_hz : float
        In Hz.
    band : float
        Fraction of the peak envelope after ``start_index``.
    start_index : int
        The sample of the release or impact.

    Returns
    -------
    float
        Seconds from ``start_index``; NaN when the envelope is still above the band at the end.

    Raises
    ------
    InsufficientSignalError
        When ``start_index`` lies outside the record.
    """
    size = max(1, round(samples_per_cycle(sample_rate_hz, frequency_hz, "envelope")))
    n = maxima.seen
    if not 0 <= start_index < n:
        raise InsufficientSignalError(
            f"settling time: the start sample {start_index} lies outside the {n}-sample record"
        )
    peak_env = maxima.max_from(max(0, start_index - size // 2))
    j_last = maxima.last_above(band * peak_env)
    i_last = min(n - 1, j_last + size // 2) if j_last >= 0 else -1
    if i_last < start_index:
        return 0.0
    if i_last >= n - 1:
        return float("nan")
    return (i_last + 1 - start_index) / sample_rate_hz
