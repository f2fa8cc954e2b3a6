"""Signal reductions for figures: min/max envelopes and amplitude spectra (numpy only).

A figure of a 100 s run at 12.8 kHz holds 1.28 M samples per channel; drawn as a min/max envelope
of a few thousand bins it looks the same (every peak is kept) and the SVG stays light.
"""

from __future__ import annotations

import numpy as np

ENVELOPE_BINS = 2000


def envelope(
    time_s: np.ndarray, values: np.ndarray, n_bins: int = ENVELOPE_BINS
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Min/max envelope of a signal over ``n_bins`` equal-count bins.

    Parameters
    ----------
    time_s : ndarray, shape (n,)
        Sample times in s, increasing.
    values : ndarray, shape (n,)
        The signal (any unit).
    n_bins : int
        Number of bins; signals with fewer than ``2 * n_bins`` samples come back unbinned
        (lower = upper = the samples).

    Returns
    -------
    t_s, lower, upper : ndarray, shape (m,)
        Bin start time in s, and the minimum and maximum of the signal in each bin.
    """
    time_s = np.asarray(time_s, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    if values.size < 2 * n_bins:
        return time_s, values, values
    edges = np.linspace(0, values.size, n_bins + 1).astype(np.int64)
    starts = edges[:-1]
    return time_s[starts], np.minimum.reduceat(values, starts), np.maximum.reduceat(values, starts)


def envelope_line(
    time_s: np.ndarray, values: np.ndarray, n_bins: int = ENVELOPE_BINS
) -> tuple[np.ndarray, np.ndarray]:
    """A line through each bin's minimum and maximum in time order (peaks kept), for overlays.

    Returns the samples themselves when there are fewer than ``2 * n_bins`` of them.
    """
    time_s = np.asarray(time_s, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    if values.size < 2 * n_bins:
        return time_s, values
    size = values.size // n_bins
    blocks = values[: size * n_bins].reshape(n_bins, size)
    offsets = np.arange(n_bins) * size
    i_min = offsets + np.argmin(blocks, axis=1)
    i_max = offsets + np.argmax(blocks, axis=1)
    picks = np.sort(np.stack([i_min, i_max], axis=1), axis=1).ravel()
    tail = np.arange(size * n_bins, values.size)
    if tail.size:
        extremes = np.sort(tail[[np.argmin(values[tail]), np.argmax(values[tail])]])
        picks = np.concatenate([picks, extremes])
    return time_s[picks], values[picks]


def window(
    time_s: np.ndarray, values: np.ndarray, start_s: float, stop_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """The samples with start_s <= t < stop_s."""
    lo, hi = np.searchsorted(time_s, [start_s, stop_s])
    return time_s[lo:hi], values[lo:hi]


def amplitude_spectrum(
    values: np.ndarray, sample_rate_hz: float, max_frequency_hz: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Single-sided amplitude spectrum with a Hann window, scaled so a sine of amplitude A
    gives a peak of A (mean removed first).

    Parameters
    ----------
    values : ndarray, shape (n,)
        Uniformly sampled signal, e.g. an acceleration in m/s^2.
    sample_rate_hz : float
        Sample rate in Hz.
    max_frequency_hz : float, optional
        Keep only frequencies up to this one (Hz).

    Returns
    -------
    frequency_hz, amplitude : ndarray
        Frequencies in Hz and amplitudes in the unit of ``values``.
    """
    x = np.asarray(values, dtype=np.float64)
    if x.size < 4:
        return np.zeros(0), np.zeros(0)
    w = np.hanning(x.size)
    spectrum = np.fft.rfft((x - x.mean()) * w)
    amplitude = 2.0 * np.abs(spectrum) / w.sum()
    frequency_hz = np.fft.rfftfreq(x.size, 1.0 / sample_rate_hz)
    if max_frequency_hz is not None:
        keep = frequency_hz <= max_frequency_hz
        frequency_hz, amplitude = frequency_hz[keep], amplitude[keep]
    return frequency_hz, amplitude


class Reduction:
    """What the report draws of a long signal, taken block by block in one pass: its min/max
    envelope over ``n_bins`` equal-count bins (what :func:`envelope` gives on the whole signal)
    and its samples inside the time spans ``[start, stop)`` drawn in detail. A signal of fewer
    than ``keep_all_below`` samples is kept whole (no envelope).

    Memory is the envelope and the kept samples, whatever the length of the signal.
    """

    def __init__(
        self, samples: int, n_bins: int, spans: list[tuple[float, float]], keep_all_below: int
    ) -> None:
        self.keep_all = samples < keep_all_below
        self._starts = np.linspace(0, samples, n_bins + 1).astype(np.int64)[:-1]
        self._t = np.full(n_bins, np.nan)
        self._lo = np.full(n_bins, np.inf)
        self._hi = np.full(n_bins, -np.inf)
        self._spans = spans
        self._kept: list[tuple[np.ndarray, np.ndarray]] = []
        self._offset = 0

    def push(self, time_s: np.ndarray, values: np.ndarray) -> None:
        """Add the next block of samples."""
        time_s = np.asarray(time_s, dtype=np.float64)
        values = np.asarray(values, dtype=np.float64)
        if time_s.size == 0:
            return
        if self.keep_all:
            keep = np.ones(time_s.size, dtype=bool)
        else:
            keep = np.zeros(time_s.size, dtype=bool)
            for start, stop in self._spans:
                keep |= (time_s >= start) & (time_s < stop)
            self._envelope(time_s, values)
        if keep.any():
            self._kept.append((time_s[keep], values[keep]))
        self._offset += time_s.size

    def _envelope(self, time_s: np.ndarray, values: np.ndarray) -> None:
        lo, hi = self._offset, self._offset + time_s.size
        first = int(np.searchsorted(self._starts, lo, side="right")) - 1
        last = int(np.searchsorted(self._starts, hi, side="left"))
        local = np.maximum(self._starts[first:last] - lo, 0)
        bins = slice(first, last)
        self._lo[bins] = np.minimum(self._lo[bins], np.minimum.reduceat(values, local))
        self._hi[bins] = np.maximum(self._hi[bins], np.maximum.reduceat(values, local))
        begins = (self._starts >= lo) & (self._starts < hi)
        self._t[begins] = time_s[self._starts[begins] - lo]

    def band(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """Bin start times, minima and maxima (None for a signal kept whole)."""
        return None if self.keep_all else (self._t, self._lo, self._hi)

    def kept(self) -> tuple[np.ndarray, np.ndarray]:
        """The kept samples, in time order: times and values."""
        if not self._kept:
            return np.zeros(0), np.zeros(0)
        times, values = zip(*self._kept, strict=True)
        return np.concatenate(times), np.concatenate(values)
