"""Transient (settling) time of forced responses and free decays.

Definition (held by ``tests/test_signal_settling.py``): the settling time is measured from a
start instant (the activation, or the run start) to the first sample after the last sample at
which the response lies outside a band; it is 0 when the response never leaves the band and NaN
when it is still outside at the end of the record.

- Forced response: the response is the peak envelope (:func:`pipeline.signal.metrics.envelope`,
  one excitation period wide), the band ``band x A`` around the steady amplitude ``A``. Its
  last half period is not judged (:func:`envelope_edge`): the window is cut short there and,
  on a response whose positive and negative crests differ (a sensor offset, a harmonic), sees
  only the smaller, so a settled response would seem to leave the band at the very end.
- Free decay: the response is the peak envelope at the dominant frequency, the band
  ``band x peak`` around zero, ``peak`` being the largest envelope value after the start.

The peak envelope resolves time to half a period of the oscillation: a decaying envelope is
seen up to half a period late, a growing one up to half a period early.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from pipeline.arrays import FloatArray
from pipeline.signal._checks import (
    InsufficientSignalError,
    as_signal,
    check_positive,
    samples_per_cycle,
)
from pipeline.signal.metrics import envelope
from pipeline.signal.spectra import interpolated_peak_hz


def settling_index(response: ArrayLike, target: float, tolerance: float) -> int:
    """Index of the first sample after the last one with ``|response - target| > tolerance``.

    Returns 0 when no sample lies outside and ``len(response)`` when the last one does.

    Parameters
    ----------
    response : array_like, shape (n,)
    target : float
        The value settled to, in the unit of ``response``.
    tolerance : float
        Half-width of the band around it.

    Returns
    -------
    int
    """
    arr = as_signal(response, "response")
    outside = np.flatnonzero(np.abs(arr - target) > tolerance)
    return 0 if outside.size == 0 else int(outside[-1]) + 1


def settling_time_s(
    response: ArrayLike,
    sample_rate_hz: float,
    target: float,
    tolerance: float,
    *,
    start_s: float = 0.0,
) -> float:
    """Time in s from ``start_s`` until ``response`` stays within ``target +- tolerance``.

    Parameters
    ----------
    response : array_like, shape (n,)
        The quantity to watch (an envelope, or ``|y - y_final|``), sample 0 at t = 0 s.
    sample_rate_hz : float
        In Hz.
    target, tolerance : float
        Band centre and half-width (unit of ``response``).
    start_s : float
        Start instant in s (samples before it are ignored).

    Returns
    -------
    float
        Settling time in s; NaN when the response is outside the band at the end.
    """
    fs = check_positive(sample_rate_hz, "sample_rate_hz")
    arr = as_signal(response, "response")
    first = round(start_s * fs)
    if not 0 <= first < arr.size:
        raise InsufficientSignalError(
            f"settling time: the start {start_s:g} s lies outside the {arr.size / fs:g} s record"
        )
    idx = settling_index(arr[first:], target, tolerance)
    if idx >= arr.size - first:
        return float("nan")
    return idx / fs


def forced_settling_time_s(
    x: FloatArray,
    sample_rate_hz: float,
    frequency_hz: float,
    steady_amplitude: float,
    band: float,
    *,
    start_s: float = 0.0,
) -> float:
    """Settling time of a forced response: the envelope enters ``A (1 +- band)`` for good.

    Parameters
    ----------
    x : array_like, shape (n,)
        The response (e.g. frame acceleration in m/s^2), sample 0 at t = 0 s.
    sample_rate_hz, frequency_hz : float
        Sample rate and measured excitation frequency in Hz.
    steady_amplitude : float
        ``A``, the steady amplitude (unit of ``x``).
    band : float
        Band half-width as a fraction of ``A`` (e.g. 0.05).
    start_s : float
        Activation time in s.

    Returns
    -------
    float
        Time in s from ``start_s``; NaN if not settled by the end of the record.
    """
    a = check_positive(steady_amplitude, "steady_amplitude")
    env = envelope(x, sample_rate_hz, frequency_hz)
    edge = envelope_edge(sample_rate_hz, frequency_hz)
    if 0 < edge < env.size:  # the envelope's window is cut short there: not judged
        env = env[: env.size - edge]
    return settling_time_s(
        env, sample_rate_hz, a, check_positive(band, "band") * a, start_s=start_s
    )


def envelope_edge(sample_rate_hz: float, frequency_hz: float) -> int:
    """Samples at the record's end whose peak envelope is not judged for settling: half the
    envelope's one-period window, where it is cut short and may see only the smaller of the
    positive and negative crests (an offset, a harmonic) of a response that has settled.

    Parameters
    ----------
    sample_rate_hz, frequency_hz : float
        Sample rate and the excitation frequency in Hz.

    Returns
    -------
    int
        Half the envelope window, in samples.
    """
    return max(1, round(samples_per_cycle(sample_rate_hz, frequency_hz, "envelope"))) // 2


def free_decay_settling_time_s(
    x: ArrayLike,
    sample_rate_hz: float,
    band: float,
    *,
    frequency_hz: float | None = None,
    start_s: float = 0.0,
) -> float:
    """Settling time of a free decay: the envelope falls below ``band x peak`` for good.

    Parameters
    ----------
    x : array_like, shape (n,)
        The response, mean already removed.
    sample_rate_hz : float
    band : float
        Fraction of the peak envelope after ``start_s``.
    frequency_hz : float, optional
        Oscillation frequency for the envelope window; by default the dominant spectral peak of
        the signal after ``start_s``.
    start_s : float
        Start instant in s (the release or impact).

    Returns
    -------
    float
        Seconds from ``start_s``; NaN when the envelope is still above the band at the end.
    """
    fs = check_positive(sample_rate_hz, "sample_rate_hz")
    arr = as_signal(x, "x")
    first = round(start_s * fs)
    if frequency_hz is None:
        tail = arr[first:]
        frequency_hz = interpolated_peak_hz(tail, fs, min_hz=3.0 * fs / tail.size)
    env = envelope(arr, fs, frequency_hz)
    peak_env = float(env[first:].max())
    return settling_time_s(env, fs, 0.0, check_positive(band, "band") * peak_env, start_s=start_s)
