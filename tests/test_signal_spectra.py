"""Spectra, frequency estimation, sine fits and transmissibility against closed forms."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import welch

from pipeline.signal import (
    InsufficientSignalError,
    WelchStream,
    amplitude_spectrum,
    excitation_frequency_hz,
    interpolated_peak_hz,
    sine_fit,
    spectral_peaks,
    transmissibility,
    welch_psd,
)

FS = 12800.0


def _t(seconds: float, fs: float = FS) -> np.ndarray:
    return np.arange(round(seconds * fs)) / fs


def test_amplitude_spectrum_scaling_on_bin() -> None:
    t = _t(10.0)
    x = 0.7 * np.sin(2 * np.pi * 5.0 * t) + 0.2 * np.cos(2 * np.pi * 12.0 * t) + 3.0
    f, a = amplitude_spectrum(x, FS)
    assert f[1] == pytest.approx(0.1)
    assert a[np.argmin(np.abs(f - 5.0))] == pytest.approx(0.7, rel=1e-6)
    assert a[np.argmin(np.abs(f - 12.0))] == pytest.approx(0.2, rel=1e-6)


@pytest.mark.parametrize("f0", [4.9731, 5.0, 5.0249, 7.31])
def test_interpolated_peak_within_two_percent_of_a_bin(f0: float) -> None:
    x = np.sin(2 * np.pi * f0 * _t(20.0) + 1.0)
    assert interpolated_peak_hz(x, FS) == pytest.approx(f0, abs=0.02 * 0.05)


def test_excitation_frequency_refined_with_noise() -> None:
    rng = np.random.default_rng(0)
    t = _t(20.0)
    x = 0.383 * np.sin(2 * np.pi * 4.9873 * t) + 0.05 * rng.standard_normal(t.size)
    assert excitation_frequency_hz(x, FS) == pytest.approx(4.9873, abs=2e-4)


def test_excitation_frequency_too_short() -> None:
    with pytest.raises(InsufficientSignalError, match="record longer"):
        excitation_frequency_hz(np.sin(np.arange(64) / 3.0), 100.0, min_hz=10.0, max_hz=12.0)


def test_sine_fit_amplitude_phase_offset() -> None:
    t = _t(5.0)
    fit = sine_fit(1.2 * np.sin(2 * np.pi * 5 * t - 0.8) + 0.1, FS, 5.0)
    assert fit.amplitude == pytest.approx(1.2, rel=1e-9)
    assert fit.phase_rad == pytest.approx(-0.8, abs=1e-9)
    assert fit.offset == pytest.approx(0.1, abs=1e-9)
    assert fit.residual_rms < 1e-9


def test_transmissibility_ratio_and_phase() -> None:
    rng = np.random.default_rng(1)
    t = _t(20.0)
    table = 0.383 * np.sin(2 * np.pi * 5.0 * t + 0.2) + 0.02 * rng.standard_normal(t.size)
    frame = 4.8 * np.sin(2 * np.pi * 5.0 * t + 0.2 - 1.3) + 0.02 * rng.standard_normal(t.size)
    tr = transmissibility(frame, table, FS, 5.0)
    assert abs(tr) == pytest.approx(4.8 / 0.383, rel=1e-3)
    assert np.angle(tr) == pytest.approx(-1.3, abs=1e-3)


def test_welch_parseval_and_stream_equals_whole() -> None:
    rng = np.random.default_rng(2)
    x = rng.standard_normal(200_000) * 0.3
    f, p = welch_psd(x, 1000.0, segment_s=4.0)
    assert np.sum(p) * (f[1] - f[0]) == pytest.approx(np.var(x), rel=0.03)
    stream = WelchStream(1000.0, 4000)
    for chunk in np.array_split(x, 7):
        stream.push(chunk)
    fs_, ps = stream.result()
    fr, pr = welch(x, fs=1000.0, nperseg=4000, noverlap=2000)
    np.testing.assert_allclose(fs_, fr)
    np.testing.assert_allclose(ps, pr, rtol=1e-10)
    with pytest.raises(InsufficientSignalError, match="shorter than one"):
        WelchStream(1000.0, 4000).result()


def test_spectral_peaks_of_split_resonance() -> None:
    rng = np.random.default_rng(3)
    t = _t(60.0, 200.0)
    x = np.sin(2 * np.pi * 4.2 * t) + 0.8 * np.sin(2 * np.pi * 5.9 * t)
    x = x + 0.01 * rng.standard_normal(t.size)
    f, a = amplitude_spectrum(x, 200.0)
    pf, pv = spectral_peaks(f, a, max_peaks=2)
    np.testing.assert_allclose(pf, [4.2, 5.9], atol=0.02)
    assert pv[0] > pv[1]
