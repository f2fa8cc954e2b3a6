"""Hampel filter: spikes found, clean samples kept, exact MAD, streaming identical to whole."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.signal import (
    HampelStream,
    InsufficientSignalError,
    hampel,
    noise_flag_rate,
    window_samples,
)
from pipeline.signal.outliers import ISOLATION, MAD_TO_SIGMA

FS = 12800.0
NOISE = 0.02
CLEAN_CHANGED_MAX = 0.01  # stated bound: at most 1 % of clean samples replaced


def _reference_hampel(x: np.ndarray, w: int, threshold: float) -> np.ndarray:
    """Brute force: the exact per-window median and MAD at every sample, mirrored ends; a
    flagged sample stands out from the mean of its two neighbours (ISOLATION)."""
    h = w // 2
    padded = np.pad(x, h, mode="symmetric")
    flags = np.zeros(x.size, dtype=bool)
    for i in range(x.size):
        win = padded[i : i + w]
        m = np.median(win)
        mad = np.median(np.abs(win - m))
        jump = abs(x[i] - 0.5 * (padded[i + h - 1] + padded[i + h + 1]))
        dev = abs(x[i] - m)
        flags[i] = dev > threshold * MAD_TO_SIGMA * mad and jump > ISOLATION * dev
    return flags


def _noisy_sine(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FS
    return 1.7 * np.sin(2 * np.pi * 5.0 * t + 0.3) + NOISE * rng.standard_normal(n)


def test_window_samples_rounds_to_odd() -> None:
    assert window_samples(0.002, 12800) == 25
    assert window_samples(0.002, 1000) == 3
    assert window_samples(0.01, 1000) == 11


def test_a_smooth_crest_or_hump_is_kept_a_spike_is_not() -> None:
    """Three-sample humps as in real records (a shaker table, a tower accelerometer): the
    middle sample departs from the window median but rides with its neighbours; it is kept.
    One- and two-sample spikes of the same height are replaced."""
    x = np.zeros(400)
    x[100:103] = [0.8, 1.0, 0.8]  # a hump: neighbours' mean 0.8, median 0: jump/dev 0.2
    x[200] = 1.0  # a spike: jump/dev 1
    x[300:302] = 1.0  # a two-sample spike: jump/dev 0.5
    x += 0.001 * np.random.default_rng(1).standard_normal(x.size)
    flags = hampel(x, 7).outlier
    assert not flags[99:104].any()
    assert flags[200] and flags[300] and flags[301]


def test_matches_brute_force_exact_mad() -> None:
    rng = np.random.default_rng(3)
    x = rng.standard_t(df=2, size=3000)  # heavy tails: many candidates, many flags
    flags = _reference_hampel(x, 11, 2.5)
    result = hampel(x, 11, 2.5)
    assert flags.sum() > 30
    np.testing.assert_array_equal(result.outlier, flags)


@settings(max_examples=30, deadline=None)
@given(
    positions=st.lists(st.integers(0, 19_999), min_size=1, max_size=25, unique=True),
    magnitudes=st.lists(st.floats(0.5, 50.0), min_size=25, max_size=25),
    signs=st.lists(st.sampled_from([-1.0, 1.0]), min_size=25, max_size=25),
    seed=st.integers(0, 1000),
)
def test_every_injected_spike_found(
    positions: list[int], magnitudes: list[float], signs: list[float], seed: int
) -> None:
    x = _noisy_sine(20_000, seed)
    pos = np.array(sorted(positions))
    # keep spikes isolated: at most one per window
    pos = pos[np.concatenate([[True], np.diff(pos) > 25])]
    spikes = np.array(magnitudes[: pos.size]) * np.array(signs[: pos.size])
    dirty = x.copy()
    dirty[pos] += spikes
    result = hampel(dirty, 25, 3.0)
    assert result.outlier[pos].all()
    clean = np.ones(x.size, dtype=bool)
    clean[pos] = False
    changed = np.count_nonzero(result.cleaned[clean] != x[clean])
    assert changed <= CLEAN_CHANGED_MAX * clean.sum()
    # replaced spikes land near the true signal (within a few noise sigmas)
    assert np.max(np.abs(result.cleaned[pos] - x[pos])) < 10 * NOISE


def test_clean_sample_replacement_rates_as_documented() -> None:
    # the stand's frame signal: under 0.5 % of clean samples replaced
    assert hampel(_noisy_sine(200_000, 7), 25, 3.0).outlier.mean() < 0.005
    # white noise alone: the 25-sample MAD is itself noisy, about 1.2 % are replaced (README)
    noise = np.random.default_rng(8).standard_normal(400_000)
    result = hampel(noise, 25, 3.0)
    assert 0.009 < result.outlier.mean() < 0.015
    # ... each by a value a few noise sigmas away
    moved = np.abs(result.cleaned - noise)[result.outlier]
    assert np.median(moved) < 4.0


def test_noise_flag_rate_is_the_false_alarm_rate_on_white_noise() -> None:
    from scipy.stats import norm

    # a wide window knows sigma: the rate tends to the Gaussian tail beyond 3 sigma (0.27 %)
    tail = 2 * norm.sf(3.0)
    standard_error = np.sqrt(tail / 2**18)
    assert abs(noise_flag_rate(2001, 3.0) - tail) < 4 * standard_error
    assert noise_flag_rate(2003, 3.0) == pytest.approx(tail, rel=1e-12)  # wider: the tail itself
    # a 25-sample window: as fresh noise of another seed gives it (README: about 1.2 %)
    fresh = hampel(np.random.default_rng(99).standard_normal(2**19), 25, 3.0).outlier.mean()
    assert noise_flag_rate(25, 3.0) == pytest.approx(fresh, rel=0.06)
    assert 0.011 < noise_flag_rate(25, 3.0) < 0.013
    # fewer flags for a wider window or a higher threshold; the same value every time
    assert noise_flag_rate(9, 3.0) > noise_flag_rate(25, 3.0) > noise_flag_rate(101, 3.0)
    assert noise_flag_rate(25, 3.0) > noise_flag_rate(25, 4.0)
    assert noise_flag_rate.__wrapped__(25, 3.0) == noise_flag_rate(25, 3.0)
    # the stand's frame signal gets fewer flags than noise alone
    assert hampel(_noisy_sine(200_000, 7), 25, 3.0).outlier.mean() < noise_flag_rate(25, 3.0)


def test_exact_mads_in_blocks_give_the_same_flags(monkeypatch: pytest.MonkeyPatch) -> None:
    from pipeline.signal import outliers

    x = np.random.default_rng(4).standard_t(df=3, size=50_000)
    whole = hampel(x, 101, 3.0)
    monkeypatch.setattr(outliers, "MAD_BLOCK_VALUES", 101 * 7)  # 7 candidates at a time
    blocked = hampel(x, 101, 3.0)
    assert whole.count > 100
    np.testing.assert_array_equal(blocked.outlier, whole.outlier)
    np.testing.assert_array_equal(blocked.cleaned, whole.cleaned)


def test_edges_handled_without_nan() -> None:
    x = _noisy_sine(5000, 1)
    x[0] += 5.0
    x[-1] -= 5.0
    r = hampel(x, 25, 3.0)
    assert np.all(np.isfinite(r.cleaned))
    assert r.outlier[0] and r.outlier[-1]
    assert abs(r.cleaned[0] - x[1]) < 0.1


@settings(max_examples=25, deadline=None)
@given(
    cuts=st.lists(st.integers(1, 3999), min_size=0, max_size=8, unique=True),
    seed=st.integers(0, 100),
)
def test_stream_identical_to_whole(cuts: list[int], seed: int) -> None:
    rng = np.random.default_rng(seed)
    x = _noisy_sine(4000, seed)
    x[rng.integers(0, x.size, 40)] += 3.0
    whole = hampel(x, 25, 3.0)
    stream = HampelStream(25, 3.0)
    parts = []
    for chunk in np.split(x, sorted(cuts)):
        parts.append(stream.push(chunk))
    parts.append(stream.finish())
    np.testing.assert_array_equal(np.concatenate([p.cleaned for p in parts]), whole.cleaned)
    np.testing.assert_array_equal(np.concatenate([p.outlier for p in parts]), whole.outlier)


def test_invalid_inputs_rejected() -> None:
    with pytest.raises(ValueError, match="odd integer"):
        hampel(np.zeros(100), 24)
    with pytest.raises(InsufficientSignalError, match="at least 25"):
        hampel(np.zeros(10), 25)
    with pytest.raises(ValueError, match="NaN"):
        hampel(np.array([0.0, np.nan, 1.0, 2.0]), 3)
    stream = HampelStream(25)
    stream.push(np.zeros(10))
    with pytest.raises(InsufficientSignalError, match="fewer than the 25 needed"):
        stream.finish()
