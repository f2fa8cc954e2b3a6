"""A channel's noise as the cleaning rules judge it: the standard deviation of its white noise
(from second differences, robust to the signal and to gross errors), its resolution (the ADC's
step) and the frequency below which its power lies, and the extreme level that noise reaches
once in a record (:mod:`pipeline.signal.cleaning`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from pipeline.signal.outliers import MAD_TO_SIGMA

EDGE_POWER_FRACTION = 0.95
WELCH_SEGMENTS = 8  # at least this many (overlapping) Welch segments, so that the median
WELCH_SEGMENT_SAMPLES = (64, 1024)  # ignores the few a gross error falls in; segment bounds


@dataclass(frozen=True)
class ChannelNoise:
    """What the cleaning rules need to know of a channel (unit of the signal, Hz).

    Attributes
    ----------
    noise_sigma : float
        Robust noise: ``1.4826 MAD`` of the second differences over ``sqrt(6)``, at least the
        quantisation step.
    resolution : float
        Smallest step between distinct values (the quantisation step of an ADC), 0 if unknown.
    edge_hz : float
        Frequency below which ``EDGE_POWER_FRACTION`` of the AC power lies.
    """

    noise_sigma: float
    resolution: float
    edge_hz: float


def channel_noise(x: ArrayLike, sample_rate_hz: float) -> ChannelNoise:
    """Robust noise, resolution and spectral edge of a signal.

    Parameters
    ----------
    x : array_like, shape (n,)
        The raw signal (any unit), ``n >= 16`` (the cleaning's ``MIN_PROBE_SAMPLES``).
    sample_rate_hz : float
        Its sample rate in Hz.

    Returns
    -------
    ChannelNoise
        The robust noise sigma, the quantisation step (0 when none shows) and the spectral edge
        in Hz.
    """
    from scipy.signal import welch

    arr = np.asarray(x, dtype=float)
    d2 = np.diff(arr, 2)
    sigma = MAD_TO_SIGMA * float(np.median(np.abs(d2 - np.median(d2)))) / np.sqrt(6.0)
    values = np.unique(arr)
    gaps = np.diff(values)
    gaps = gaps[gaps > 0]
    resolution = float(gaps.min()) if gaps.size and values.size < arr.size else 0.0
    lo, hi = WELCH_SEGMENT_SAMPLES
    segment = min(arr.size, max(lo, min(hi, arr.size // WELCH_SEGMENTS)))
    f, p = welch(arr, sample_rate_hz, nperseg=segment, average="median")  # mean removed per
    power = np.cumsum(p)  # segment, so the first bin holds only the lowest frequencies
    if power.size == 0 or not power[-1] > 0:
        edge = 0.0
    else:
        edge = float(f[np.searchsorted(power / power[-1], EDGE_POWER_FRACTION)])
    return ChannelNoise(max(sigma, resolution), resolution, edge)


def extreme_z(samples: int) -> float:
    """The level Gaussian noise exceeds (in magnitude) about once in two records of
    ``samples`` samples: ``z`` with ``2 n Phi(-z) = 1/2``.

    Parameters
    ----------
    samples : int
        The record's length n.

    Returns
    -------
    float
        The level in standard deviations.
    """
    from scipy.stats import norm

    return float(norm.isf(0.25 / max(int(samples), 1)))
