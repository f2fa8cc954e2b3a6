"""Amplitude metrics of acceleration signals: peak, RMS, per-cycle peaks, envelopes, clipping, DC.

All functions take 1-D arrays (any unit; aptmd passes m/s^2) and return values in the same unit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from pipeline.arrays import BoolArray, FloatArray, IntArray
from pipeline.signal._checks import (
    InsufficientSignalError,
    as_signal,
    check_positive,
    samples_per_cycle,
)


def peak(x: ArrayLike) -> float:
    """Peak magnitude ``max |x|`` (unit of ``x``).

    Parameters
    ----------
    x : array_like, shape (n,)
        A finite signal, e.g. an acceleration in m/s^2.

    Returns
    -------
    float

    Examples
    --------
    >>> from pipeline.signal.metrics import peak
    >>> peak([0.5, -2.0, 1.5])
    2.0
    """
    return float(np.max(np.abs(as_signal(x, "x"))))


def peak_to_peak(x: ArrayLike) -> float:
    """Peak-to-peak value ``max x - min x`` (unit of ``x``).

    Parameters
    ----------
    x : array_like, shape (n,)
        A finite signal, e.g. an acceleration in m/s^2.

    Returns
    -------
    float

    Examples
    --------
    >>> from pipeline.signal.metrics import peak_to_peak
    >>> peak_to_peak([0.5, -2.0, 1.5])
    3.5
    """
    arr = as_signal(x, "x")
    return float(arr.max() - arr.min())


def rms(x: ArrayLike) -> float:
    """Root mean square ``sqrt(mean(x^2))`` (unit of ``x``); the mean is not removed.

    Parameters
    ----------
    x : array_like, shape (n,)
        A finite signal, e.g. an acceleration in m/s^2.

    Returns
    -------
    float

    Examples
    --------
    >>> import numpy as np
    >>> from pipeline.signal.metrics import rms
    >>> t = np.arange(1000) / 1000
    >>> round(rms(2.0 * np.sin(2 * np.pi * 5 * t)), 6)  # A / sqrt(2)
    1.414214
    """
    arr = as_signal(x, "x")
    return float(np.sqrt(np.mean(arr * arr)))


def crest_factor(x: FloatArray) -> float:
    """Crest factor ``peak / rms`` (dimensionless; sqrt(2) for a pure sine, NaN for zero).

    Parameters
    ----------
    x : array_like, shape (n,)
        A finite signal, e.g. an acceleration in m/s^2.

    Returns
    -------
    float

    Examples
    --------
    >>> from pipeline.signal.metrics import crest_factor
    >>> crest_factor([1.0, -1.0, 1.0, -1.0])
    1.0
    """
    r = rms(x)
    return peak(x) / r if r > 0 else float("nan")


def cycle_bounds(n_samples: int, sample_rate_hz: float, frequency_hz: float) -> IntArray:
    """Start indices of the whole cycles of ``frequency_hz`` in ``n_samples``, plus the end.

    Cycle k spans samples ``[round(k P), round((k + 1) P))`` with ``P = fs / f`` samples, so
    non-integer periods do not drift. Returns ``K + 1`` indices for ``K`` whole cycles.

    Parameters
    ----------
    n_samples : int
        The signal's length.
    sample_rate_hz, frequency_hz : float
        In Hz (at least 8 samples per cycle).

    Returns
    -------
    ndarray of int, shape (K + 1,)

    Raises
    ------
    InsufficientSignalError
        Below 8 samples per cycle.
    """
    period = samples_per_cycle(sample_rate_hz, frequency_hz, "per-cycle peaks")
    k = int(np.floor(n_samples / period + 1e-9))
    bounds: IntArray = np.rint(np.arange(k + 1) * period).astype(np.int64)
    return bounds


def cycle_peaks(x: ArrayLike, sample_rate_hz: float, frequency_hz: float) -> FloatArray:
    """Peak magnitude ``max |x|`` of each whole cycle of ``frequency_hz``, from the first sample.

    Parameters
    ----------
    x : array_like, shape (n,)
        The signal.
    sample_rate_hz : float
        Sample rate in Hz.
    frequency_hz : float
        The cycle frequency in Hz (the measured excitation frequency for forced responses).

    Returns
    -------
    ndarray, shape (K,)
        One peak per whole cycle (an incomplete last cycle is dropped).

    Examples
    --------
    >>> import numpy as np
    >>> from pipeline.signal import cycle_peaks
    >>> t = np.arange(2000) / 1000.0
    >>> peaks = cycle_peaks(2.0 * np.sin(2 * np.pi * 5.0 * t), 1000.0, 5.0)
    >>> peaks.size, float(peaks.min()), float(peaks.max())
    (10, 2.0, 2.0)
    """
    arr = as_signal(x, "x")
    bounds = cycle_bounds(arr.size, sample_rate_hz, frequency_hz)
    if bounds.size < 2:
        return np.empty(0)
    return np.maximum.reduceat(np.abs(arr[: bounds[-1]]), bounds[:-1])


def steady_amplitude(
    x: ArrayLike, sample_rate_hz: float, frequency_hz: float, *, min_cycles: int = 2
) -> float:
    """Robust steady amplitude: the median of the per-cycle peak magnitudes.

    Parameters
    ----------
    x : array_like, shape (n,)
        The signal over the steady window.
    sample_rate_hz, frequency_hz : float
        Sample rate and excitation frequency in Hz.
    min_cycles : int
        Fewest whole cycles accepted.

    Returns
    -------
    float
        Amplitude in the unit of ``x``.

    Raises
    ------
    InsufficientSignalError
        Fewer than ``min_cycles`` whole cycles, or fewer than 8 samples per cycle.
    """
    peaks = cycle_peaks(x, sample_rate_hz, frequency_hz)
    if peaks.size < min_cycles:
        cycles = np.asarray(x).size * frequency_hz / sample_rate_hz
        raise InsufficientSignalError(
            f"steady amplitude: the window holds {cycles:.2f} cycles of {frequency_hz:g} Hz; at "
            f"least {min_cycles} whole cycles are needed (lengthen the run or the steady window)"
        )
    return float(np.median(peaks))


def envelope(x: ArrayLike, sample_rate_hz: float, frequency_hz: float) -> FloatArray:
    """Peak envelope: the maximum of ``|x|`` over a centred window of one period.

    For a sine of slowly varying amplitude this is the amplitude; its time resolution is half a
    period. Fast (``scipy.ndimage.maximum_filter1d``) and robust to broadband noise.

    Parameters
    ----------
    x : array_like, shape (n,)
    sample_rate_hz, frequency_hz : float
        Sample rate and the oscillation frequency in Hz.

    Returns
    -------
    ndarray, shape (n,)
        The envelope, in the unit of ``x``.

    Examples
    --------
    >>> import numpy as np
    >>> from pipeline.signal import envelope
    >>> t = np.arange(2000) / 1000.0
    >>> float(envelope(2.0 * np.sin(2 * np.pi * 5.0 * t), 1000.0, 5.0)[1000])
    2.0
    """
    from scipy import ndimage

    arr = as_signal(x, "x")
    period = samples_per_cycle(sample_rate_hz, frequency_hz, "envelope")
    size = max(1, round(period))
    return np.asarray(ndimage.maximum_filter1d(np.abs(arr), size=size, mode="nearest"))


def hilbert_envelope(x: ArrayLike) -> FloatArray:
    """Magnitude of the analytic signal (``scipy.signal.hilbert``); unit of ``x``.

    Parameters
    ----------
    x : array_like, shape (n,)
        A finite signal of at least 2 samples.

    Returns
    -------
    ndarray, shape (n,)
        The envelope ``|x + i H(x)|``; exact for a sine of whole cycles, ringing at the ends
        otherwise.
    """
    from scipy.signal import hilbert

    return np.asarray(np.abs(hilbert(as_signal(x, "x", min_samples=2))), dtype=float)


@dataclass(frozen=True)
class Clipping:
    """Runs of equal extreme samples, the mark of a saturated sensor or ADC.

    Attributes
    ----------
    samples : int
        Samples inside runs of at least ``min_run`` equal samples at the maximum or minimum.
    runs : int
        Number of such runs.
    high, low : float
        The signal's maximum and minimum.
    """

    samples: int
    runs: int
    high: float
    low: float

    @property
    def clipped(self) -> bool:
        """True when at least one run was found."""
        return self.runs > 0


def detect_clipping(x: ArrayLike, *, min_run: int = 3) -> Clipping:
    """Find runs of ``min_run`` or more consecutive samples equal to the signal's max or min.

    A real analogue signal sampled finely almost never repeats its extreme value exactly; a
    saturated one sits on its rail.

    Parameters
    ----------
    x : array_like, shape (n,)
        The raw signal (before any cleaning).
    min_run : int
        Shortest run of equal extreme samples counted (>= 2).

    Returns
    -------
    Clipping

    Examples
    --------
    >>> from pipeline.signal.metrics import detect_clipping
    >>> detect_clipping([0.1, 5.0, 5.0, 5.0, -0.2, 0.3]).samples
    3
    """
    arr = as_signal(x, "x")
    if min_run < 2:
        raise ValueError(f"min_run must be >= 2, got {min_run}")
    samples = runs = 0
    for value in {float(arr.max()), float(arr.min())}:
        lengths = _run_lengths(arr == value)
        long = lengths[lengths >= min_run]
        samples += int(long.sum())
        runs += int(long.size)
    return Clipping(samples, runs, float(arr.max()), float(arr.min()))


def _run_lengths(mask: BoolArray) -> IntArray:
    padded = np.concatenate([[False], mask, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    lengths: IntArray = edges[1::2] - edges[::2]
    return lengths


def remove_dc(x: ArrayLike) -> tuple[FloatArray, float]:
    """Remove the mean (e.g. the gravity offset of a DC-coupled accelerometer).

    Parameters
    ----------
    x : array_like, shape (n,)
        A finite signal, e.g. an acceleration in m/s^2.

    Returns
    -------
    (ndarray, float)
        The signal minus its mean, and the mean (unit of ``x``).

    Examples
    --------
    >>> import numpy as np
    >>> from pipeline.signal import remove_dc
    >>> centred, offset = remove_dc(np.array([1.0, 2.0, 3.0]))
    >>> centred, offset
    (array([-1.,  0.,  1.]), 2.0)
    """
    arr = as_signal(x, "x")
    mean = float(np.mean(arr))
    return arr - mean, mean


def detrend_linear(x: ArrayLike) -> FloatArray:
    """Remove a least-squares straight line (offset and drift), e.g. a drifting DC sensor.

    Parameters
    ----------
    x : array_like, shape (n,)
        A finite signal of at least 2 samples.

    Returns
    -------
    ndarray, shape (n,)
        ``x`` minus its least-squares line.
    """
    from scipy.signal import detrend

    return np.asarray(detrend(as_signal(x, "x", min_samples=2), type="linear"), dtype=float)


def min_duration_check(n_samples: int, sample_rate_hz: float, needed_s: float, metric: str) -> None:
    """Raise :class:`InsufficientSignalError` when a signal is shorter than ``needed_s``.

    Parameters
    ----------
    n_samples : int
        The signal's length.
    sample_rate_hz : float
        In Hz.
    needed_s : float
        The duration the metric needs, s.
    metric : str
        The metric named in the error.

    Raises
    ------
    InsufficientSignalError
        When the signal is shorter.
    """
    have_s = n_samples / check_positive(sample_rate_hz, "sample_rate_hz")
    if have_s < needed_s:
        raise InsufficientSignalError(
            f"{metric}: the signal lasts {have_s:.3g} s, at least {needed_s:.3g} s needed"
        )
