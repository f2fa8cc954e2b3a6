"""Amplitude metrics against closed-form signals."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.signal import (
    InsufficientSignalError,
    crest_factor,
    cycle_peaks,
    detect_clipping,
    detrend_linear,
    envelope,
    hilbert_envelope,
    peak,
    peak_to_peak,
    remove_dc,
    rms,
    steady_amplitude,
)

FS = 12800.0


def _sine(a: float, f: float, seconds: float, phase: float = 0.3) -> np.ndarray:
    t = np.arange(round(seconds * FS)) / FS
    return a * np.sin(2 * np.pi * f * t + phase)


def test_sine_peak_rms_crest() -> None:
    x = _sine(1.8, 5.0, 10.0)
    assert peak(x) == pytest.approx(1.8, rel=1e-6)
    assert peak_to_peak(x) == pytest.approx(3.6, rel=1e-6)
    assert rms(x) == pytest.approx(1.8 / np.sqrt(2), rel=1e-9)
    assert crest_factor(x) == pytest.approx(np.sqrt(2), rel=1e-6)
    assert np.isnan(crest_factor(np.zeros(10)))


def test_cycle_peaks_non_integer_period() -> None:
    f = 4.87  # 2628.3 samples per cycle: bounds must not drift
    x = _sine(2.5, f, 20.0) * (1 + 0.01 * np.sin(2 * np.pi * 0.05 * np.arange(256000) / FS))
    peaks = cycle_peaks(x, FS, f)
    assert peaks.size == int(20.0 * f)
    assert np.all(np.abs(peaks - 2.5) < 0.03)
    assert steady_amplitude(_sine(2.5, f, 20.0), FS, f) == pytest.approx(2.5, rel=1e-6)


def test_steady_amplitude_ignores_a_spike_cycle() -> None:
    x = _sine(1.0, 5.0, 10.0)
    x[1000] = 9.0
    assert steady_amplitude(x, FS, 5.0) == pytest.approx(1.0, rel=1e-6)


def test_steady_amplitude_too_short_or_sparse() -> None:
    with pytest.raises(InsufficientSignalError, match=r"1\.50 cycles of 5 Hz"):
        steady_amplitude(_sine(1.0, 5.0, 0.3), FS, 5.0)
    with pytest.raises(InsufficientSignalError, match="samples per cycle"):
        steady_amplitude(np.zeros(100), 20.0, 5.0)


def test_envelope_of_amplitude_modulated_sine() -> None:
    t = np.arange(round(20 * FS)) / FS
    amp = 1.0 + 0.5 * np.exp(-t / 2.0)
    x = amp * np.sin(2 * np.pi * 5.0 * t)
    env = envelope(x, FS, 5.0)
    inner = slice(round(FS), -round(FS))
    # the one-period window sees the amplitude up to half a period earlier
    assert np.all(env[inner] >= amp[inner] - 1e-6)
    lagged = 1.0 + 0.5 * np.exp(-(t - 0.1) / 2.0)
    assert np.all(env[inner] <= lagged[inner] + 1e-6)
    hil = hilbert_envelope(x)
    assert np.max(np.abs(hil[inner] - amp[inner])) < 1e-2


def test_clipping_detected_on_clipped_sine_only() -> None:
    x = _sine(3.0, 5.0, 2.0)
    assert not detect_clipping(x).clipped
    clipped = np.clip(x, -2.0, 2.0)
    c = detect_clipping(clipped)
    assert c.clipped
    assert c.runs == 20  # 10 cycles, a plateau at each rail per cycle
    expected = np.count_nonzero(np.abs(x) >= 2.0)
    assert c.samples == expected
    assert (c.high, c.low) == (2.0, -2.0)
    one_rail = np.minimum(x, 2.5)
    assert detect_clipping(one_rail).runs == 10


def test_dc_removal_and_detrend() -> None:
    x = _sine(0.5, 5.0, 4.0) + 9.81
    y, mean = remove_dc(x)
    assert mean == pytest.approx(9.81, abs=1e-6)
    assert abs(y.mean()) < 1e-12
    t = np.arange(x.size) / FS
    drift = x + 0.2 * t
    # linear: the offset and the drift go, whatever the sine's own trend component is
    np.testing.assert_allclose(detrend_linear(drift), detrend_linear(x - 9.81), atol=1e-9)
    assert np.max(np.abs(detrend_linear(0.3 + 0.2 * t))) < 1e-9
