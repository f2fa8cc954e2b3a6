"""Model versus experiment: interval amplitude errors, time alignment, normalised RMS error.

Definitions (held by ``tests/test_signal_compare.py``):

- The run is cut into ``n`` successive intervals of equal duration; each whole cycle of the
  excitation frequency belongs to the interval holding its midpoint. The interval amplitude is
  the median of its per-cycle peaks, and the interval error is ``|A_sim - A_meas| / A_meas``.
- The simulated signals are aligned on the measured ones by the phase of the table signal at the
  excitation frequency (sine fits of both table signals): a shift of less than half a period.
- The normalised RMS error is ``rms(a_sim - a_meas) / rms(a_meas)`` over the steady window.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from pipeline.arrays import FloatArray
from pipeline.signal._checks import InsufficientSignalError, as_signal, check_positive
from pipeline.signal.spectra import sine_fit


@dataclass(frozen=True)
class IntervalError:
    """Amplitude error of one interval (amplitudes in m/s^2, error in %)."""

    index: int
    start_s: float
    end_s: float
    measured: float
    simulated: float
    cycles: int

    @property
    def error_pct(self) -> float:
        """``100 |A_sim - A_meas| / A_meas``."""
        if not self.measured > 0:
            return float("nan")
        return 100.0 * abs(self.simulated - self.measured) / self.measured


def interval_errors(
    measured_peaks: FloatArray,
    simulated_peaks: FloatArray,
    sample_rate_hz: float,
    frequency_hz: float,
    duration_s: float,
    n_intervals: int,
) -> list[IntervalError]:
    """Per-interval amplitude errors from per-cycle peaks on the same cycle grid.

    Parameters
    ----------
    measured_peaks, simulated_peaks : ndarray
        Per-cycle peaks (cycle k from ``k / frequency_hz`` s), m/s^2; compared over the cycles
        both hold.
    sample_rate_hz, frequency_hz : float
        In Hz.
    duration_s : float
        Run duration in s.
    n_intervals : int
        Number of successive intervals.

    Raises
    ------
    InsufficientSignalError
        When an interval holds no whole cycle.

    Returns
    -------
    list of IntervalError
        One per interval: its time span, the measured and simulated amplitudes (m/s^2) and the
        number of cycles compared.
    """
    check_positive(sample_rate_hz, "sample_rate_hz")
    f = check_positive(frequency_hz, "frequency_hz")
    m = min(len(measured_peaks), len(simulated_peaks))
    meas, sim = np.asarray(measured_peaks[:m]), np.asarray(simulated_peaks[:m])
    mid_s = (np.arange(m) + 0.5) / f
    edges = np.linspace(0.0, float(duration_s), int(n_intervals) + 1)
    out = []
    for i in range(int(n_intervals)):
        sel = (mid_s >= edges[i]) & (mid_s < edges[i + 1])
        if not np.any(sel):
            raise InsufficientSignalError(
                f"model error: interval {i + 1} of {n_intervals} ({edges[i]:.3g}-"
                f"{edges[i + 1]:.3g} s) holds no whole cycle of {f:g} Hz; use fewer "
                "error_windows or longer runs"
            )
        out.append(
            IntervalError(
                i + 1,
                float(edges[i]),
                float(edges[i + 1]),
                float(np.median(meas[sel])),
                float(np.median(sim[sel])),
                int(np.count_nonzero(sel)),
            )
        )
    return out


def phase_shift_s(
    table_measured: FloatArray,
    table_simulated: FloatArray,
    sample_rate_hz: float,
    frequency_hz: float,
) -> float:
    """Time shift ``d`` (s) such that ``simulated(t + d)`` lines up with ``measured(t)``.

    From the phases of sine fits at ``frequency_hz``, wrapped to half a period.

    Parameters
    ----------
    table_measured, table_simulated : ndarray, shape (n,)
        The table signal as measured and as the simulation used it.
    sample_rate_hz, frequency_hz : float
        In Hz.

    Returns
    -------
    float
        The shift in s, within half a period.
    """
    pm = sine_fit(table_measured, sample_rate_hz, frequency_hz).phase_rad
    ps = sine_fit(table_simulated, sample_rate_hz, frequency_hz).phase_rad
    dphi = float(np.angle(np.exp(1j * (pm - ps))))
    return dphi / (2 * np.pi * frequency_hz)


def shift_signal(x: ArrayLike, shift_s: float, sample_rate_hz: float) -> FloatArray:
    """``x(t + shift_s)`` by linear interpolation (end values held).

    Parameters
    ----------
    x : array_like, shape (n,)
    shift_s : float
        The shift, s (positive: later samples move earlier).
    sample_rate_hz : float

    Returns
    -------
    ndarray, shape (n,)
    """
    arr = as_signal(x, "x", min_samples=2)
    t = np.arange(arr.size) / sample_rate_hz
    return np.asarray(np.interp(t + shift_s, t, arr), dtype=float)


def nrmse(simulated: ArrayLike, measured: ArrayLike) -> float:
    """Normalised RMS error ``rms(sim - meas) / rms(meas)`` (dimensionless).

    Parameters
    ----------
    simulated, measured : array_like, shape (n,)
        The same quantity on the same samples.

    Returns
    -------
    float
        NaN when the measured signal is zero.
    """
    sim = as_signal(simulated, "simulated")
    meas = as_signal(measured, "measured")
    if sim.size != meas.size:
        raise InsufficientSignalError(
            f"NRMSE: simulated ({sim.size}) and measured ({meas.size}) lengths differ"
        )
    denom = float(np.sqrt(np.mean(meas**2)))
    if denom == 0:
        return float("nan")
    return float(np.sqrt(np.mean((sim - meas) ** 2)) / denom)
