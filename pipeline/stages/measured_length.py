"""The measured cable length of a run, smoothed and differentiated for its matching case.

A run whose raw file has a channel of role ``length`` (a draw-wire potentiometer or encoder
on the cable, in m) is simulated with the length it recorded, through the variable-length
equations, which need l, l' and l''. Differentiating a sampled, noisy trace amplifies its
noise (by 1 / h per derivative), so the trace is first smoothed: a Savitzky-Golay filter
(:func:`scipy.signal.savgol_filter`: a least-squares cubic over a sliding window of
``length_window_s``, the window's own derivatives taken analytically; the ends fitted by the
polynomial of the first and last window) gives l, l' and l'' on the run's samples. Between
samples they are interpolated linearly (:class:`SampledLength`), which is what the Magnus
integrator evaluates at its Gauss points.

Its accuracy (tests/test_adaptive_runs.py, for l(t) = 2 cm + 5 mm sin(2 pi 0.2 t) sampled at
1 kHz with 10 um of sensor noise and the default 0.1 s window), against the closed forms: l
within 10 um (RMS 1.5 um), l' within 0.5 mm/s (RMS 0.09 mm/s, 1.4 % of its 6.3 mm/s
amplitude), l'' within 0.025 m/s^2 (RMS 2.7 mm/s^2, a third of its 7.9 mm/s^2 amplitude: the
second derivative of a noisy trace is noise-dominated at this window; a 0.5 s window brings it
to a tenth, but smears a quick change of length). The model feels l'' only through
m_p l'' sin(phi) and 2 m_p l' terms of the pendulum equation, so the frame's response follows
l and l' (the matching-case test checks the result against the recorded frame).

A cable that stood still (the length's moving mean over the window within ``STILL_M`` of its
median throughout: a fixed-length run recorded with a length sensor) is taken as constant at
that median, and the exact constant-length solution applies, as for a run without a length
channel.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.errors import DataError
from pipeline.model.schedules import LengthSchedule
from pipeline.store import iter_run_blocks

STILL_M = 1e-4
"""A smoothed length that stays this close to its median is a cable standing still (0.1 mm,
the actuator's default dead band)."""
POLYORDER = 3
MIN_WINDOW = POLYORDER + 2


@dataclasses.dataclass(frozen=True)
class SampledLength(LengthSchedule):
    """l, l', l'' given on a uniform grid from ``start_s`` at ``sample_rate_hz``, linear
    between samples (held at the ends)."""

    length_m: np.ndarray
    rate_m_s: np.ndarray
    accel_m_s2: np.ndarray
    sample_rate_hz: float
    start_s: float = 0.0

    def __call__(self, t_s: Any) -> tuple[Any, Any, Any]:
        t = np.asarray(t_s, dtype=float)
        grid = self.start_s + np.arange(self.length_m.size) / self.sample_rate_hz
        return tuple(np.interp(t, grid, v) for v in (self.length_m, self.rate_m_s,
                                                    self.accel_m_s2))  # fmt: skip

    def piece(self, lo: int, hi: int) -> SampledLength:
        """Samples ``lo..hi`` (inclusive), their grid starting at sample ``lo``."""
        return SampledLength(self.length_m[lo : hi + 1], self.rate_m_s[lo : hi + 1],
                             self.accel_m_s2[lo : hi + 1], self.sample_rate_hz,
                             self.start_s + lo / self.sample_rate_hz)  # fmt: skip

    def describe(self) -> dict[str, Any]:
        return {"schedule": "measured length (Savitzky-Golay, linear between samples)"}


def smoothed_length(
    values_m: np.ndarray, sample_rate_hz: float, window_s: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """l, l', l'' of a sampled length trace by a Savitzky-Golay filter.

    Parameters
    ----------
    values_m : ndarray
        The recorded length, m, uniformly sampled.
    sample_rate_hz : float
    window_s : float
        The filter's window (rounded to an odd number of samples, at least 5 and at most the
        record's length).

    Returns
    -------
    (l_m, ld_m_s, ldd_m_s2) : tuple of ndarray
    """
    x = np.asarray(values_m, dtype=float)
    if x.size < MIN_WINDOW:
        raise DataError(f"{x.size} length samples; at least {MIN_WINDOW} are needed to smooth")
    window = _window(window_s, sample_rate_hz, x.size)
    h = 1.0 / sample_rate_hz
    out = [_savgol(x, window, d, h) for d in (0, 1, 2)]
    return out[0], out[1], out[2]


def _window(window_s: float, sample_rate_hz: float, samples: int) -> int:
    """The filter's odd window in samples (at least 5, at most the record)."""
    window = max(MIN_WINDOW, round(window_s * sample_rate_hz) | 1)
    return min(window, samples if samples % 2 else samples - 1)


def _savgol(x: np.ndarray, window: int, deriv: int, h: float) -> np.ndarray:
    """:func:`scipy.signal.savgol_filter` (mode "interp"), its interior convolved by FFT
    (overlap-add): the same values to round-off, in O(n log w) instead of O(n w)."""
    from scipy.signal import oaconvolve, savgol_coeffs, savgol_filter

    if x.size < 4 * window:
        return np.asarray(savgol_filter(x, window, POLYORDER, deriv=deriv, delta=h, mode="interp"))
    coeffs = savgol_coeffs(window, POLYORDER, deriv=deriv, delta=h)
    out = oaconvolve(x, coeffs, mode="same")
    half, edge = window // 2, 2 * window
    out[:half] = savgol_filter(x[:edge], window, POLYORDER, deriv=deriv, delta=h,
                               mode="interp")[:half]  # fmt: skip
    out[-half:] = savgol_filter(x[-edge:], window, POLYORDER, deriv=deriv, delta=h,
                                mode="interp")[-half:]  # fmt: skip
    return np.asarray(out)


def _still(x: np.ndarray, window: int) -> tuple[bool, float, float]:
    """Whether a trace's moving mean over ``window`` stays within ``STILL_M`` of its median
    (O(n): the Savitzky-Golay filter is not needed for a cable that stood), with that median
    and the largest departure."""
    sums = np.cumsum(np.concatenate([[0.0], x]))
    mean = (sums[window:] - sums[:-window]) / window
    median = float(np.median(mean))
    moved = float(np.max(np.abs(mean - median)))
    return moved <= STILL_M, median, moved


@dataclasses.dataclass(frozen=True)
class MeasuredLength:
    """A run's measured length for its matching case: a schedule, or a constant when the
    cable stood still (``constant_m``)."""

    schedule: SampledLength | None
    constant_m: float | None
    description: dict[str, Any]


def measured_length(raw_path: Path, channel: str, sample_rate_hz: float, window_s: float,
                    rows: int | None = None) -> MeasuredLength:  # fmt: skip
    """The length channel ``channel`` of a raw run (its first ``rows`` samples: a salvaged
    run's first stretch), smoothed (see the module docstring)."""
    values = np.concatenate([b[channel] for b in iter_run_blocks(raw_path, [channel])])[:rows]
    if np.any(~(values > 0)):
        bad = int(np.flatnonzero(~(values > 0))[0])
        raise DataError(
            f"{raw_path}: length channel {channel!r} reads {values[bad]!r} m at sample {bad}; a "
            "cable length must be > 0 (check the sensor's sensitivity_v_per_m and offset_v)"
        )
    still, median, moved_m = _still(values, _window(window_s, sample_rate_hz, values.size))
    description = {
        "channel": channel, "method": "Savitzky-Golay", "polyorder": POLYORDER,
        "window_s": window_s, "moved_m": moved_m, "still_m": STILL_M,
    }  # fmt: skip
    if still:
        return MeasuredLength(None, median, {**description, "used": "median (cable still)"})
    l, ld, ldd = smoothed_length(values, sample_rate_hz, window_s)  # noqa: E741
    if np.any(~(l > 0)):
        raise DataError(f"{raw_path}: the smoothed length of {channel!r} is not > 0 everywhere")
    schedule = SampledLength(l, ld, ldd, sample_rate_hz)
    return MeasuredLength(schedule, None, {**description, "used": "smoothed trace"})
