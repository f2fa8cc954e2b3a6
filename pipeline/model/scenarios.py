"""Excitation scenarios for adaptive retuning: table accelerations sampled at the stand's rate.

Each returns the table acceleration a_g (m/s^2) at the times ``t_s`` (uniform, s) together
with its instantaneous frequency (Hz; NaN for random excitation), so that a study can record
the true excitation next to what a controller identifies:

- :func:`sweep`: a linear sweep of the frequency (the crank's run-up, e.g. 3 to 7 Hz);
- :func:`frequency_step`: a sine whose frequency changes quickly (quintic, C2) at one time;
- :func:`following_resonance`: a sine that follows the frame's current natural frequency
  sqrt(k(t) / m_t) (the worst case for a drifting structure);
- :func:`band_limited_random`: Gaussian noise with a flat one-sided power spectral density
  between two frequencies and zero outside (exactly, by construction in the frequency domain),
  of a stated RMS, from a seed.

The phase of a sine of varying frequency is the integral of 2 pi f(t), taken by the
trapezoidal rule on the sample grid (exact for a linear sweep up to round-off).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from pipeline.arrays import FloatArray
from pipeline.errors import ConfigError
from pipeline.model.drift import CoefficientSchedule


def _check_grid(t_s: Any) -> FloatArray:
    t = np.asarray(t_s, dtype=float)
    if t.ndim != 1 or t.size < 2 or np.any(np.diff(t) <= 0):
        raise ConfigError("t_s must be a 1-D strictly increasing array of at least 2 samples")
    return t


def _positive(value: float, name: str) -> float:
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(f"{name} = {value!r} must be > 0")
    return float(value)


def chirp(
    t_s: FloatArray, amplitude_m_s2: float, frequency_hz: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """A unit-shaped sine of instantaneous frequency ``frequency_hz`` (one value per sample).

    Parameters
    ----------
    t_s : ndarray, shape (N,)
        Sample times, s.
    amplitude_m_s2 : float
        Table acceleration amplitude, m/s^2.
    frequency_hz : array_like, shape (N,)
        Instantaneous frequency at each sample, Hz; the phase is its integral (trapezoidal).

    Returns
    -------
    a_g : ndarray, shape (N,)
        Table acceleration, m/s^2.
    f : ndarray, shape (N,)
        The instantaneous frequency, Hz.
    """
    t = _check_grid(t_s)
    f = np.asarray(frequency_hz, dtype=float)
    increments = 0.5 * (f[1:] + f[:-1]) * np.diff(t)
    phase = 2 * np.pi * np.concatenate([[0.0], np.cumsum(increments)])
    return amplitude_m_s2 * np.sin(phase), f


def sweep(
    t_s: FloatArray,
    amplitude_m_s2: float,
    start_hz: float,
    end_hz: float,
    start_s: float | None = None,
    end_s: float | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Linear sweep from ``start_hz`` to ``end_hz`` over [start_s, end_s] (default: the whole
    grid), constant frequency outside. Returns (a_g, f).

    Parameters
    ----------
    t_s : ndarray, shape (N,)
        Sample times, s.
    amplitude_m_s2 : float
        Table acceleration amplitude, m/s^2.
    start_hz, end_hz : float
        Frequencies at the start and end of the sweep, Hz.
    start_s, end_s : float, optional
        The sweep's interval, s.

    Returns
    -------
    a_g : ndarray, shape (N,)
        Table acceleration, m/s^2.
    f : ndarray, shape (N,)
        The instantaneous frequency, Hz.
    """
    t = _check_grid(t_s)
    t0 = float(t[0]) if start_s is None else float(start_s)
    t1 = float(t[-1]) if end_s is None else float(end_s)
    if not t1 > t0:
        raise ConfigError(f"sweep end {t1!r} s must be after its start {t0!r} s")
    u = np.clip((t - t0) / (t1 - t0), 0.0, 1.0)
    f = _positive(start_hz, "start_hz") + (_positive(end_hz, "end_hz") - start_hz) * u
    return chirp(t, amplitude_m_s2, f)


def frequency_step(
    t_s: FloatArray,
    amplitude_m_s2: float,
    before_hz: float,
    after_hz: float,
    step_s: float,
    duration_s: float = 0.5,
) -> tuple[FloatArray, FloatArray]:
    """A sine at ``before_hz`` changing to ``after_hz`` from ``step_s`` over ``duration_s``
    (quintic, so the phase stays smooth). Returns (a_g, f).

    Parameters
    ----------
    t_s : ndarray, shape (N,)
        Sample times, s.
    amplitude_m_s2 : float
        Table acceleration amplitude, m/s^2.
    before_hz, after_hz : float
        Frequencies before and after the step, Hz (> 0).
    step_s : float
        Start of the change, s.
    duration_s : float
        Its duration, s.

    Returns
    -------
    a_g : ndarray, shape (N,)
        Table acceleration, m/s^2.
    f : ndarray, shape (N,)
        The instantaneous frequency, Hz.
    """
    t = _check_grid(t_s)
    _positive(duration_s, "duration_s")
    u = np.clip((t - step_s) / duration_s, 0.0, 1.0)
    s = u**3 * (10 - 15 * u + 6 * u**2)
    f = _positive(before_hz, "before_hz") + (_positive(after_hz, "after_hz") - before_hz) * s
    return chirp(t, amplitude_m_s2, f)


def frame_frequency_hz(
    frame_mass_kg: float, stiffness: CoefficientSchedule | float, t_s: ArrayLike
) -> FloatArray:
    """The frame's current natural frequency sqrt(k(t) / m_t) / 2 pi at ``t_s``, Hz.

    Parameters
    ----------
    frame_mass_kg : float
        The moving mass m_t, kg.
    stiffness : CoefficientSchedule or float
        The frame's stiffness k(t), N/m.
    t_s : array_like
        Times, s.

    Returns
    -------
    ndarray
        Frequencies in Hz, of the shape of ``t_s``.
    """
    t = np.asarray(t_s, dtype=float)
    k = (
        stiffness(t)[0]
        if isinstance(stiffness, CoefficientSchedule)
        else np.full(t.shape, stiffness)
    )
    f_hz: FloatArray = np.sqrt(np.asarray(k, dtype=float) / frame_mass_kg) / (2 * np.pi)
    return f_hz


def following_resonance(
    t_s: FloatArray,
    amplitude_m_s2: float,
    frame_mass_kg: float,
    stiffness: CoefficientSchedule | float,
    detuning: float = 1.0,
) -> tuple[FloatArray, FloatArray]:
    """A sine at ``detuning`` times the frame's current natural frequency. Returns (a_g, f).

    Parameters
    ----------
    t_s : ndarray, shape (N,)
        Sample times, s.
    amplitude_m_s2 : float
        Table acceleration amplitude, m/s^2.
    frame_mass_kg : float
        The moving mass m_t, kg.
    stiffness : CoefficientSchedule or float
        The frame's stiffness k(t), N/m.
    detuning : float
        Excitation frequency over the frame's current natural frequency.

    Returns
    -------
    a_g : ndarray, shape (N,)
        Table acceleration, m/s^2.
    f : ndarray, shape (N,)
        The instantaneous frequency, Hz.
    """
    f = _positive(detuning, "detuning") * frame_frequency_hz(frame_mass_kg, stiffness, t_s)
    return chirp(t_s, amplitude_m_s2, f)


def band_limited_random(
    t_s: FloatArray,
    rms_m_s2: float,
    low_hz: float,
    high_hz: float,
    seed: int,
) -> tuple[FloatArray, FloatArray]:
    """Gaussian base excitation with a flat one-sided PSD rms^2 / (high - low) (m^2/s^4/Hz)
    on [low_hz, high_hz], zero outside: random phases, Rayleigh amplitudes, on the FFT grid of
    the record, scaled to the exact RMS. Returns (a_g, NaN frequencies).

    Parameters
    ----------
    t_s : ndarray, shape (N,)
        Uniform sample times, s.
    rms_m_s2 : float
        RMS of the table acceleration, m/s^2.
    low_hz, high_hz : float
        The band, Hz (0 < low < high < the Nyquist frequency).
    seed : int
        Seed of the random phases and amplitudes (the same seed, the same record).

    Returns
    -------
    a_g : ndarray, shape (N,)
        Table acceleration, m/s^2.
    f : ndarray, shape (N,)
        NaN: a random record has no instantaneous frequency.
    """
    t = _check_grid(t_s)
    if not 0 < low_hz < high_hz:
        raise ConfigError(f"random band [{low_hz!r}, {high_hz!r}] Hz needs 0 < low < high")
    fs = (t.size - 1) / (t[-1] - t[0])
    if high_hz >= fs / 2:
        raise ConfigError(f"random band high_hz = {high_hz!r} must be below Nyquist {fs / 2:g} Hz")
    rng = np.random.default_rng(seed)
    f = np.fft.rfftfreq(t.size, 1 / fs)
    band = (f >= low_hz) & (f <= high_hz)
    spectrum = np.zeros(f.size, dtype=complex)
    n = int(band.sum())
    if n == 0:
        raise ConfigError(f"random band [{low_hz}, {high_hz}] Hz is narrower than 1 / duration")
    spectrum[band] = rng.normal(size=n) + 1j * rng.normal(size=n)
    values = np.fft.irfft(spectrum, n=t.size)
    values *= _positive(rms_m_s2, "rms_m_s2") / np.sqrt(np.mean(values**2))
    return values, np.full(t.shape, np.nan)
