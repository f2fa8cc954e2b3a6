"""Everything measured on one channel of a run, in two steps that both stream.

1. :func:`steady_analysis` on the steady window (the last ``steady_window_s``), already cleaned:
   the DC offset, steady peak, steady amplitude, RMS, the sine fit at the excitation frequency
   and the amplitude spectrum.
2. :class:`ChannelStream` over the whole run, chunk by chunk: outlier removal, DC removal, peak,
   peak-to-peak, RMS, crest factor, clipping, outlier count, per-cycle peaks, Welch PSD and the
   settling time (forced: band around the steady amplitude; free decay: band around zero).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from pipeline.arrays import FloatArray
from pipeline.signal._checks import InsufficientSignalError, as_signal
from pipeline.signal.cleaning import CleaningSpec
from pipeline.signal.metrics import peak, rms, steady_amplitude
from pipeline.signal.outliers import HampelResult
from pipeline.signal.settling import envelope_edge
from pipeline.signal.spectra import SineFit, WelchStream, amplitude_spectrum, sine_fit
from pipeline.signal.streaming import (
    ClippingStream,
    CyclePeakStream,
    SettlingTracker,
    SuffixMaxima,
    abs_envelope_stream,
    free_decay_settling_s,
)

WELCH_SEGMENT_S = 10.0


@dataclass(frozen=True)
class SteadyResult:
    """Steady-window metrics of one channel (m/s^2 for accelerations).

    ``dc_offset`` is the window mean, removed when the channel is DC-coupled (``dc_removed``).
    """

    dc_offset: float
    dc_removed: bool
    steady_peak: float
    steady_rms: float
    steady_amplitude: float
    fit: SineFit | None
    spectrum_hz: FloatArray
    spectrum: FloatArray
    problems: tuple[str, ...] = ()


def steady_analysis(
    cleaned: ArrayLike,
    sample_rate_hz: float,
    frequency_hz: float | None,
    *,
    remove_dc: bool,
) -> SteadyResult:
    """Steady metrics of a cleaned steady-window signal.

    Parameters
    ----------
    cleaned : ndarray, shape (n,)
        The cleaned signal over the steady window (m/s^2).
    sample_rate_hz : float
    frequency_hz : float or None
        Measured excitation frequency (None for free decays and ambient records: no steady
        amplitude, no sine fit).
    remove_dc : bool
        Remove the window mean (DC-coupled sensors: the gravity offset).

    Returns
    -------
    SteadyResult
        The steady metrics of the window (amplitude and sine fit only with a frequency).
    """
    x = as_signal(cleaned, "steady window", min_samples=8)
    offset = float(np.mean(x))
    y = x - offset if remove_dc else x
    problems: list[str] = []
    amplitude, fit = float("nan"), None
    if frequency_hz is not None:
        try:
            amplitude = steady_amplitude(y, sample_rate_hz, frequency_hz)
            fit = sine_fit(y, sample_rate_hz, frequency_hz)
        except InsufficientSignalError as exc:
            problems.append(str(exc))
    f, a = amplitude_spectrum(y, sample_rate_hz)
    return SteadyResult(offset, remove_dc, peak(y), rms(y), amplitude, fit, f, a, tuple(problems))


@dataclass
class ChannelSummary:
    """Whole-run metrics of one channel (m/s^2, s)."""

    samples: int
    peak: float
    peak_to_peak: float
    rms: float
    crest_factor: float
    outliers: int
    clipped_samples: int
    clipped_runs: int
    settling_time_s: float
    cycle_peaks: FloatArray
    psd_hz: FloatArray
    psd: FloatArray
    problems: list[str] = field(default_factory=list)


class ChannelStream:
    """Clean and measure one channel chunk by chunk.

    Parameters
    ----------
    sample_rate_hz : float
    cleaning : CleaningSpec
        How the channel is cleaned (:mod:`pipeline.signal.cleaning`).
    dc_offset : float
        Subtracted from the cleaned signal (0 to keep it).
    frequency_hz : float or None
        Measured excitation frequency for per-cycle peaks and the forced settling envelope; None
        for a free decay.
    steady_amplitude : float
        The steady amplitude (forced responses), the settling band's centre.
    band : float
        Settling band as a fraction (of the steady amplitude, or of the peak for free decays).
    start_index : int
        The activation sample (settling is measured from it).
    total_samples : int, optional
        Length of the run: Welch segments are shortened to it when the run is shorter than
        ``WELCH_SEGMENT_S``.
    settling : bool
        Measure the settling time (not for the table channel: it is the input).
    """

    def __init__(
        self,
        sample_rate_hz: float,
        cleaning: CleaningSpec,
        *,
        dc_offset: float = 0.0,
        frequency_hz: float | None = None,
        steady_amplitude: float = float("nan"),
        band: float = 0.05,
        start_index: int = 0,
        total_samples: int | None = None,
        settling: bool = True,
    ) -> None:
        self.fs = float(sample_rate_hz)
        self.dc = float(dc_offset)
        self.frequency_hz = frequency_hz
        self.band = band
        self.start_index = start_index
        self._hampel = cleaning.stream()
        self._clip = ClippingStream()
        segment = round(WELCH_SEGMENT_S * self.fs)
        if total_samples is not None:
            segment = max(8, min(segment, int(total_samples)))
        self._welch = WelchStream(self.fs, segment)
        self._n = self._outliers = 0
        self._sumsq = 0.0
        self._max, self._min = -np.inf, np.inf
        self._cycles = CyclePeakStream(self.fs, frequency_hz) if frequency_hz else None
        self._settling_wanted = settling
        self._forced = frequency_hz is not None
        banded = (
            settling and self._forced and np.isfinite(steady_amplitude) and steady_amplitude > 0
        )
        self._env = (
            abs_envelope_stream(self.fs, frequency_hz)
            if banded and frequency_hz is not None
            else None
        )
        self._tracker = (
            SettlingTracker(
                steady_amplitude,
                band * steady_amplitude,
                start_index,
                edge=envelope_edge(self.fs, frequency_hz) if frequency_hz else 0,
            )
            if banded
            else None
        )
        self._maxima = SuffixMaxima() if settling and not self._forced else None

    def push(self, raw: FloatArray) -> HampelResult:
        """Add the next raw chunk; return the cleaned (DC-removed) samples now final."""
        self._clip.push(raw)
        return self._consume(self._hampel.push(raw))

    def push_raw_only(self, raw: FloatArray) -> None:
        """Raw samples whose cleaned values will come with :meth:`finish` (clipping only)."""
        self._clip.push(raw)

    def finish(self, tail: HampelResult | None = None) -> HampelResult:
        """Flush the last cleaned samples.

        ``tail``: the already cleaned end of the signal (e.g. the steady window, cleaned with
        its own context) that follows what the filter has emitted so far; it then replaces the
        filter's own end, so that no sample is cleaned twice.
        """
        res = self._hampel.finish() if tail is None else tail
        if tail is not None:
            as_signal(tail.cleaned, "tail")
        out = self._consume(res)
        if self._env is not None and self._tracker is not None:
            (env,) = self._env.finish()
            self._tracker.push(env)
        return out

    @property
    def emitted(self) -> int:
        """Cleaned samples given out so far."""
        return self._n

    def _consume(self, res: HampelResult) -> HampelResult:
        y = res.cleaned - self.dc if self.dc else res.cleaned
        if y.size:
            self._n += y.size
            self._outliers += res.count
            self._sumsq += float(np.dot(y, y))
            self._max, self._min = max(self._max, float(y.max())), min(self._min, float(y.min()))
            self._welch.push(y)
            magnitude = np.abs(y)
            if self._cycles is not None:
                self._cycles.push_abs(magnitude)
            if self._env is not None and self._tracker is not None:
                (env,) = self._env.push(magnitude)
                self._tracker.push(env)
            if self._maxima is not None:
                self._maxima.push(y)
        return HampelResult(y, res.outlier)

    def summary(self) -> ChannelSummary:
        """Whole-run metrics; call after :meth:`finish`."""
        n = max(self._n, 1)
        peak_abs = max(abs(self._max), abs(self._min))
        rms_value = float(np.sqrt(self._sumsq / n))
        samples, runs = self._clip.result()
        problems: list[str] = []
        psd_hz, psd = self._psd(problems)
        settling = self._settling(psd_hz, psd, problems)
        return ChannelSummary(
            samples=self._n,
            peak=peak_abs,
            peak_to_peak=self._max - self._min,
            rms=rms_value,
            crest_factor=peak_abs / rms_value if rms_value > 0 else float("nan"),
            outliers=self._outliers,
            clipped_samples=samples,
            clipped_runs=runs,
            settling_time_s=settling,
            cycle_peaks=self._cycles.peaks() if self._cycles is not None else np.empty(0),
            psd_hz=psd_hz,
            psd=psd,
            problems=problems,
        )

    def _psd(self, problems: list[str]) -> tuple[FloatArray, FloatArray]:
        if self._welch.segments:
            return self._welch.result()
        problems.append(
            f"Welch PSD: the run lasts {self._n / self.fs:.3g} s, shorter than one "
            f"{self._welch.nperseg / self.fs:.3g} s segment; no PSD"
        )
        return np.empty(0), np.empty(0)

    def _settling(self, psd_hz: FloatArray, psd: FloatArray, problems: list[str]) -> float:
        if not self._settling_wanted:
            return float("nan")
        if self._forced:
            if self._tracker is None:
                problems.append("settling time: no steady amplitude to centre the band on")
                return float("nan")
            ts = self._tracker.settling_time_s(self.fs)
            if np.isnan(ts):
                problems.append("settling time: the envelope is still outside the band at the end")
            return ts
        if self._maxima is None or psd.size < 3:
            problems.append(
                "settling time: no steady amplitude and no PSD to find the decay's "
                "frequency; not computed"
            )
            return float("nan")
        band = slice(3, None)  # skip the bins next to DC
        f_decay = float(psd_hz[band][np.argmax(psd[band])])
        try:
            ts = free_decay_settling_s(self._maxima, self.fs, f_decay, self.band, self.start_index)
        except InsufficientSignalError as exc:
            problems.append(str(exc))
            return float("nan")
        if np.isnan(ts):
            problems.append("settling time: the decay is still outside the band at the end")
        return ts
