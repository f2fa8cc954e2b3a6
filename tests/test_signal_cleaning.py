"""The cleaning specification's rules (pipeline/signal/cleaning.py) on synthetic signals."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import norm

from pipeline.config import Processing
from pipeline.signal.cleaning import (
    DEFAULT_WINDOW_SAMPLES,
    CleaningSpec,
    dc_decision,
    plan_cleaning,
)
from pipeline.signal.noise import channel_noise, extreme_z
from pipeline.signal.outliers import HampelStream, hampel

FS = 1000.0


def sine(n: int, f: float = 5.0, noise: float = 0.02, seed: int = 0, fs: float = FS) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.sin(2 * np.pi * f * np.arange(n) / fs) + noise * rng.standard_normal(n)


def spec_of(x: np.ndarray, processing: Processing | None = None, fs: float = FS) -> CleaningSpec:
    spec, _ = plan_cleaning(processing or Processing(), fs, x.size, x, 0, None)
    return spec


def test_extreme_level_is_reached_about_once_in_two_records() -> None:
    for n in (1_000, 20_000, 1_280_000):
        assert 2 * n * norm.sf(extreme_z(n)) == pytest.approx(0.5)
    assert extreme_z(20_000) == pytest.approx(4.215, abs=1e-3)


def test_defaults_window_in_samples_threshold_from_the_record() -> None:
    x = sine(20_000)
    spec = spec_of(x)
    assert spec.applied and spec.window_samples == DEFAULT_WINDOW_SAMPLES
    assert spec.threshold == pytest.approx(extreme_z(20_000))
    assert spec.noise_sigma == pytest.approx(0.02, rel=0.05)  # from second differences
    assert spec.floor == pytest.approx(extreme_z(20_000) * spec.noise_sigma)
    # a window and threshold set by the user are used as given
    user = spec_of(x, Processing(outlier_window_s=0.025, outlier_threshold=3.0))
    assert user.window_samples == 25 and user.threshold == 3.0
    assert "outlier_window_s = 0.025 s" in user.window_rule


def test_noise_alone_is_not_a_gross_error_but_spikes_are() -> None:
    x = sine(200_000, seed=3)
    spikes = np.arange(500, 200_000, 10_007)
    # 75 noise sigmas; beyond what the sine itself spans within a 25-sample window
    x[spikes] += np.where(np.arange(spikes.size) % 2, 1.5, -1.5)
    spec = spec_of(x, Processing(outlier_window_s=0.025, outlier_threshold=3.0))
    res = spec.clean(x)
    assert res.outlier[spikes].all()
    assert res.count - spikes.size <= 2  # the floor: about one false alarm per record
    # without the floor the same 3-sigma Hampel filter calls dozens of noise samples errors
    assert hampel(x, 25, 3.0).count > spikes.size + 30


def test_quantised_tail_and_crests_stay() -> None:
    # a decay into a quantised tail: long runs of equal values, MAD 0 in most windows
    t = np.arange(20_000) / FS
    x = np.round(np.exp(-0.5 * t) * np.sin(2 * np.pi * 5 * t) / 1e-3) * 1e-3
    spec = spec_of(x)
    assert spec.applied and spec.noise_sigma > 0.999e-3  # at least one quantisation step
    assert spec.clean(x).count == 0
    assert hampel(x, 7, 3.0).count > 10  # the bare filter calls the steps gross errors


def test_ringing_is_the_signal_an_isolated_spike_is_not() -> None:
    x = sine(20_000, noise=0.001)
    ring = np.arange(10_000, 10_040)
    x[ring] += 0.5 * (-1.0) ** ring * np.exp(-(ring - ring[0]) / 10)  # near-Nyquist ringing
    x[15_000] += 0.5
    res = spec_of(x).clean(x)
    assert not res.outlier[ring].any()
    assert res.outlier[15_000] and res.count == 1


def test_too_few_samples_per_window_or_cycle_pass_unchanged() -> None:
    x = sine(20_000)
    x[5000] += 5.0
    small = spec_of(x, Processing(outlier_window_s=0.003))
    assert not small.applied and "3-sample window" in small.reason
    np.testing.assert_array_equal(small.clean(x).cleaned, x)
    sparse = sine(600, f=19.0 / 6, noise=0.005, fs=19.0)  # 6 samples per cycle at 19 Hz
    spec = spec_of(sparse, fs=19.0)
    assert not spec.applied and "samples per cycle" in spec.reason
    assert channel_noise(sparse, 19.0).edge_hz == pytest.approx(19.0 / 6, rel=0.15)


def test_streamed_cleaning_equals_the_whole_signal() -> None:
    x = sine(30_000, seed=5)
    x[[100, 7777, 7778, 29_990]] += 1.0
    spec = spec_of(x)
    whole = spec.clean(x)
    stream = HampelStream(spec.window_samples, spec.threshold, floor=spec.floor,
                          floor_z=spec.floor_z, rough_size=spec.roughness_window)  # fmt: skip
    parts = [stream.push(x[i : i + 1234]) for i in range(0, x.size, 1234)] + [stream.finish()]
    np.testing.assert_array_equal(np.concatenate([p.cleaned for p in parts]), whole.cleaned)
    assert whole.outlier[[100, 7777, 7778, 29_990]].all()
    # a spec that is not applied passes the samples through with the same lag
    off = spec_of(x, Processing(outlier_window_s=0.003))
    s = off.stream()
    first = s.push(x[:1000])
    assert first.cleaned.size == 1000 - off.halo
    rest = np.concatenate([first.cleaned, s.push(x[1000:]).cleaned, s.finish().cleaned])
    np.testing.assert_array_equal(rest, x)


def test_metadata_round_trip_and_dc_rule() -> None:
    spec = spec_of(sine(5000))
    again = CleaningSpec.from_metadata(spec.as_metadata())
    assert again == spec and again.as_metadata()["window_s"] == pytest.approx(0.007)
    assert "7-sample window" in spec.describe()
    x = sine(5000) + 9.81
    assert dc_decision("dc", x)[:2] == (True, pytest.approx(9.81, abs=0.01))
    removed, _, rule = dc_decision("ac", x)  # an undeclared DC sensor: removed, and said
    assert removed and "not declared DC-coupled" in rule
    assert dc_decision("ac", sine(5000))[0] is False
