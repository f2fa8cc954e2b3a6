"""Spectra, excitation frequency, sine fits and transmissibility.

Amplitudes are in the unit of the input (m/s^2 in aptmd), PSDs in unit^2/Hz, phases in radians
unless the name says degrees.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from pipeline.arrays import FloatArray
from pipeline.signal._checks import InsufficientSignalError, as_signal, check_positive


@functools.lru_cache(maxsize=4)
def _hann(n: int) -> FloatArray:
    win = np.hanning(n)
    win.flags.writeable = False
    return win


def amplitude_spectrum(x: ArrayLike, sample_rate_hz: float) -> tuple[FloatArray, FloatArray]:
    """Single-sided amplitude spectrum with a Hann window, scaled so a sine of amplitude A at a
    bin frequency shows a peak of A.

    Parameters
    ----------
    x : array_like, shape (n,)
    sample_rate_hz : float
        Sample rate in Hz.

    Returns
    -------
    frequency_hz, amplitude : ndarray
        Bin frequencies in Hz (resolution ``fs / n``) and amplitudes (unit of ``x``).

    Examples
    --------
    A whole number of cycles: the Hann-windowed peak gives the amplitude.

    >>> import numpy as np
    >>> from pipeline.signal import amplitude_spectrum
    >>> t = np.arange(2000) / 1000.0
    >>> f, amplitude = amplitude_spectrum(2.0 * np.sin(2 * np.pi * 5.0 * t), 1000.0)
    >>> float(f[np.argmax(amplitude)]), round(float(amplitude.max()), 3)
    (5.0, 2.0)
    """
    arr = as_signal(x, "x", min_samples=8)
    fs = check_positive(sample_rate_hz, "sample_rate_hz")
    win = _hann(arr.size)
    spec = np.abs(np.fft.rfft((arr - arr.mean()) * win)) * (2.0 / win.sum())
    spec[0] *= 0.5
    return np.fft.rfftfreq(arr.size, 1.0 / fs).astype(np.float64), spec


def welch_psd(
    x: ArrayLike, sample_rate_hz: float, segment_s: float = 10.0
) -> tuple[FloatArray, FloatArray]:
    """Welch power spectral density: Hann segments of ``segment_s`` with 50 % overlap, mean removed
    per segment, averaged (``scipy.signal.welch``).

    Parameters
    ----------
    x : array_like, shape (n,)
        A finite signal of at least 8 samples, e.g. an acceleration in m/s^2.
    sample_rate_hz : float
        Sample rate, Hz.
    segment_s : float
        Segment length, s; a shorter signal is one segment.

    Returns
    -------
    frequency_hz, psd : ndarray
        Frequencies in Hz (resolution 1 / ``segment_s``) and one-sided PSD in unit^2/Hz.

    Examples
    --------
    >>> import numpy as np
    >>> from pipeline.signal.spectra import welch_psd
    >>> t = np.arange(10_000) / 1000
    >>> f, psd = welch_psd(np.sin(2 * np.pi * 5.0 * t), 1000.0, segment_s=4.0)
    >>> float(f[1] - f[0]), float(f[np.argmax(psd)])
    (0.25, 5.0)
    """
    from scipy.signal import welch

    arr = as_signal(x, "x", min_samples=8)
    nperseg = _segment_samples(arr.size, sample_rate_hz, segment_s)
    f_hz, psd = welch(arr, fs=sample_rate_hz, nperseg=nperseg, noverlap=nperseg // 2)
    return np.asarray(f_hz, dtype=float), np.asarray(psd, dtype=float)


def _segment_samples(n: int, sample_rate_hz: float, segment_s: float) -> int:
    fs = check_positive(sample_rate_hz, "sample_rate_hz")
    nperseg = round(check_positive(segment_s, "segment_s") * fs)
    return max(8, min(nperseg, n))


class WelchStream:
    """Welch PSD accumulated chunk by chunk; equals :func:`welch_psd` on the whole signal when
    the segment fits in it.

    Parameters
    ----------
    sample_rate_hz : float
    segment_samples : int
        Segment length in samples (50 % overlap, Hann window, mean removed per segment).
    """

    def __init__(self, sample_rate_hz: float, segment_samples: int) -> None:
        from scipy.signal import get_window

        self.sample_rate_hz = check_positive(sample_rate_hz, "sample_rate_hz")
        self.nperseg = int(segment_samples)
        self.step = self.nperseg - self.nperseg // 2
        self._window = get_window("hann", self.nperseg)
        self._scale = 1.0 / (self.sample_rate_hz * np.sum(self._window**2))
        self._buffer = np.empty(0)
        self._sum = np.zeros(self.nperseg // 2 + 1)
        self.segments = 0

    def push(self, chunk: ArrayLike) -> None:
        """Add the next chunk of samples."""
        buf = np.concatenate([self._buffer, as_signal(chunk, "chunk", min_samples=0)])
        starts = np.arange(0, buf.size - self.nperseg + 1, self.step)
        for s in starts:
            seg = buf[s : s + self.nperseg]
            spec = np.abs(np.fft.rfft((seg - seg.mean()) * self._window)) ** 2
            self._sum += spec
        self.segments += starts.size
        next_start = starts[-1] + self.step if starts.size else 0
        self._buffer = buf[next_start:]

    def result(self) -> tuple[FloatArray, FloatArray]:
        """Frequencies in Hz and the averaged one-sided PSD in unit^2/Hz."""
        if self.segments == 0:
            raise InsufficientSignalError(
                f"Welch PSD: the signal is shorter than one {self.nperseg}-sample segment"
            )
        psd = self._sum * self._scale / self.segments
        psd[1:] *= 2.0
        if self.nperseg % 2 == 0:
            psd[-1] /= 2.0
        return np.fft.rfftfreq(self.nperseg, 1.0 / self.sample_rate_hz).astype(np.float64), psd


def spectral_peaks(
    frequency_hz: ArrayLike,
    values: ArrayLike,
    *,
    max_peaks: int = 5,
    min_relative_height: float = 0.05,
    min_separation_hz: float = 0.2,
) -> tuple[FloatArray, FloatArray]:
    """The largest local maxima of a spectrum (e.g. the two peaks of a split resonance), each
    frequency refined between bins by a parabola through the log-values of the peak bin and its
    two neighbours (as :func:`interpolated_peak_hz`): a Welch PSD's bins are often wider than
    the shift a damper or a detuned crank causes, and a bin's centre is no measured frequency.

    Parameters
    ----------
    frequency_hz, values : ndarray
        A spectrum (amplitude or PSD) on uniformly spaced frequencies.
    max_peaks : int
        Most peaks returned, largest first.
    min_relative_height : float
        Peaks below this fraction of the largest peak are ignored (the largest peak, not the
        largest value: a spectrum rising to its edge or to DC has no peak there).
    min_separation_hz : float
        Minimum distance between reported peaks in Hz.

    Returns
    -------
    peak_frequency_hz, peak_values : ndarray
        Sorted by decreasing value; the frequencies refined, the values those of the peak bins.
    """
    from scipy.signal import find_peaks

    f = np.asarray(frequency_hz, dtype=float)
    v = as_signal(values, "values", min_samples=3)
    df = f[1] - f[0]
    distance = max(1, round(min_separation_hz / df))
    idx, _ = find_peaks(v, distance=distance)
    if idx.size:
        idx = idx[v[idx] >= min_relative_height * v[idx].max()]
    idx = idx[np.argsort(v[idx])[::-1][:max_peaks]]
    refined = f[idx].astype(float)
    for j, k in enumerate(idx):
        if 0 < k < v.size - 1 and np.all(v[k - 1 : k + 2] > 0):
            la, lb, lc = np.log(v[k - 1 : k + 2])
            denom = la - 2 * lb + lc
            if denom < 0:
                refined[j] = f[k] + 0.5 * (la - lc) / denom * df
    return refined, v[idx]


def interpolated_peak_hz(
    x: ArrayLike, sample_rate_hz: float, min_hz: float = 0.5, max_hz: float | None = None
) -> float:
    """Frequency of the largest spectral peak in ``[min_hz, max_hz]``, refined between bins by
    a parabola through the log-magnitudes of the peak bin and its neighbours (Hann window; bias
    below 2 % of a bin).

    Parameters
    ----------
    x : array_like, shape (n,)
        A finite signal of at least 8 samples.
    sample_rate_hz : float
        Sample rate, Hz.
    min_hz, max_hz : float, optional
        The band searched, Hz (default: from 0.5 Hz to the Nyquist frequency).

    Returns
    -------
    float
        Frequency in Hz.

    Raises
    ------
    InsufficientSignalError
        When the signal is too short to resolve three bins in the band.

    Examples
    --------
    >>> import numpy as np
    >>> from pipeline.signal.spectra import interpolated_peak_hz
    >>> t = np.arange(10_000) / 1000
    >>> round(interpolated_peak_hz(np.sin(2 * np.pi * 5.13 * t), 1000.0), 2)
    5.13
    """
    arr = as_signal(x, "x", min_samples=8)
    f, a = amplitude_spectrum(arr, sample_rate_hz)
    hi = f[-1] if max_hz is None else max_hz
    band = np.flatnonzero((f >= min_hz) & (f <= hi))
    if band.size < 3:
        raise InsufficientSignalError(
            f"excitation frequency: {arr.size / sample_rate_hz:.3g} s of signal resolves only "
            f"{band.size} spectral bins in {min_hz:g}-{hi:g} Hz; record longer"
        )
    k = int(band[np.argmax(a[band])])
    if k <= 0 or k >= a.size - 1 or a[k] <= 0:
        return float(f[k])
    la, lb, lc = np.log(np.maximum(a[k - 1 : k + 2], np.finfo(float).tiny))
    denom = la - 2 * lb + lc
    delta = 0.5 * (la - lc) / denom if denom < 0 else 0.0
    return float(f[k] + np.clip(delta, -0.5, 0.5) * (f[1] - f[0]))


@dataclass(frozen=True)
class SineFit:
    """Least-squares fit ``x ~ offset + a cos(w t) + b sin(w t)`` at a known frequency.

    Attributes
    ----------
    frequency_hz : float
    amplitude : float
        ``sqrt(a^2 + b^2)`` (unit of the signal).
    phase_rad : float
        Phase of ``amplitude * sin(w t + phase)`` at t = 0 of the fitted samples.
    offset : float
    residual_rms : float
        RMS of the residual (unit of the signal).
    amplitude_std : float
        Standard uncertainty of the amplitude from the residual (white-noise assumption).
    """

    frequency_hz: float
    amplitude: float
    phase_rad: float
    offset: float
    residual_rms: float
    amplitude_std: float

    @property
    def phasor(self) -> complex:
        """Complex amplitude ``amplitude * exp(i phase)`` of ``Im(phasor exp(i w t))``."""
        return complex(self.amplitude * np.exp(1j * self.phase_rad))


@functools.lru_cache(maxsize=4)
def _sine_basis(
    n: int, sample_rate_hz: float, frequency_hz: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """cos, sin at the sample times and the Gram matrix of [1, cos, sin] (shared by the
    channels of one window)."""
    w = 2 * np.pi * frequency_hz
    t = np.arange(n) / sample_rate_hz
    c, s = np.cos(w * t), np.sin(w * t)
    c.flags.writeable = False
    s.flags.writeable = False
    # normal equations of the 3-column least-squares problem (well conditioned here)
    gram = np.array(
        [
            [n, c.sum(), s.sum()],
            [c.sum(), np.dot(c, c), np.dot(c, s)],
            [s.sum(), np.dot(c, s), np.dot(s, s)],
        ]
    )
    return c, s, gram


def sine_fit(x: ArrayLike, sample_rate_hz: float, frequency_hz: float) -> SineFit:
    """Fit a sine of known frequency (plus offset) by linear least squares.

    Parameters
    ----------
    x : array_like, shape (n,)
    sample_rate_hz, frequency_hz : float
        In Hz.

    Returns
    -------
    SineFit
        Amplitude, phase, offset and the residual RMS of the fit.

    Examples
    --------
    >>> import numpy as np
    >>> from pipeline.signal import sine_fit
    >>> t = np.arange(2000) / 1000.0
    >>> fit = sine_fit(0.5 + 2.0 * np.sin(2 * np.pi * 5.0 * t), 1000.0, 5.0)
    >>> round(fit.amplitude, 6), round(fit.offset, 6), round(fit.residual_rms, 6)
    (2.0, 0.5, 0.0)
    """
    arr = as_signal(x, "x", min_samples=4)
    fs = check_positive(sample_rate_hz, "sample_rate_hz")
    check_positive(frequency_hz, "frequency_hz")
    c, s, gram = _sine_basis(arr.size, fs, float(frequency_hz))
    rhs = np.array([arr.sum(), np.dot(arr, c), np.dot(arr, s)])
    off, a, b = (float(v) for v in np.linalg.solve(gram, rhs))
    resid = arr - off - a * c - b * s
    res_rms = float(np.sqrt(np.mean(resid**2)))
    # x = A sin(wt + p) = A sin p cos wt + A cos p sin wt  ->  a = A sin p, b = A cos p
    amp = float(np.hypot(a, b))
    return SineFit(
        float(frequency_hz),
        amp,
        float(np.arctan2(a, b)),
        off,
        res_rms,
        res_rms * float(np.sqrt(2.0 / arr.size)),
    )


def excitation_frequency_hz(
    x: ArrayLike,
    sample_rate_hz: float,
    *,
    min_hz: float = 0.5,
    max_hz: float | None = None,
    refine: bool = True,
) -> float:
    """Excitation frequency measured from the table signal.

    The interpolated spectral peak (:func:`interpolated_peak_hz`), then, with ``refine``, the
    frequency that minimises the residual of a least-squares sine fit within one bin of it.

    Parameters
    ----------
    x : array_like, shape (n,)
        The (cleaned) table acceleration, at least 8 samples.
    sample_rate_hz : float
        Sample rate, Hz.
    min_hz, max_hz : float, optional
        The band searched, Hz (default: from 0.5 Hz to the Nyquist frequency).
    refine : bool
        Refine the spectral peak by the sine fit.

    Returns
    -------
    float
        Frequency in Hz.

    Examples
    --------
    >>> import numpy as np
    >>> from pipeline.signal.spectra import excitation_frequency_hz
    >>> t = np.arange(10_000) / 1000
    >>> round(excitation_frequency_hz(0.4 * np.sin(2 * np.pi * 5.13 * t), 1000.0), 4)
    5.13
    """
    from scipy.optimize import minimize_scalar

    arr = as_signal(x, "x", min_samples=8)
    f0 = interpolated_peak_hz(arr, sample_rate_hz, min_hz, max_hz)
    if not refine:
        return f0
    df = sample_rate_hz / arr.size
    # decimate the fit for speed: the residual's minimum does not move
    stride = max(1, int(sample_rate_hz / (40.0 * f0)))
    sub = arr[::stride]
    res = minimize_scalar(
        lambda f: sine_fit(sub, sample_rate_hz / stride, f).residual_rms,
        bounds=(f0 - df, f0 + df),
        method="bounded",
        options={"xatol": df * 1e-4},
    )
    return float(res.x)


def transmissibility(
    response: FloatArray, table: FloatArray, sample_rate_hz: float, frequency_hz: float
) -> complex:
    """Complex transmissibility ``response / table`` at ``frequency_hz`` from sine fits.

    ``abs()`` is the amplitude ratio; ``np.angle()`` the phase of the response relative to the
    table in radians (negative: the response lags).

    Parameters
    ----------
    response, table : array_like, shape (n,)
        The two signals on the same samples (e.g. frame and table acceleration, m/s^2).
    sample_rate_hz : float
        Sample rate, Hz.
    frequency_hz : float
        The frequency of the sine fits (the measured excitation), Hz.

    Returns
    -------
    complex

    Examples
    --------
    >>> import numpy as np
    >>> from pipeline.signal.spectra import transmissibility
    >>> t = np.arange(10_000) / 1000
    >>> table = np.sin(2 * np.pi * 5 * t)
    >>> T = transmissibility(3 * np.sin(2 * np.pi * 5 * t - 0.5), table, 1000.0, 5.0)
    >>> round(abs(T), 6), round(float(np.angle(T)), 6)
    (3.0, -0.5)
    """
    r = sine_fit(response, sample_rate_hz, frequency_hz)
    t = sine_fit(table, sample_rate_hz, frequency_hz)
    if t.amplitude == 0:
        raise InsufficientSignalError(
            f"transmissibility: the table signal has no component at {frequency_hz:g} Hz"
        )
    return r.phasor / t.phasor
