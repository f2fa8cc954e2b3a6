"""Chunked computations give exactly the whole-signal results, wherever the chunks are cut."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.signal import (
    cycle_peaks,
    detect_clipping,
    envelope,
    free_decay_settling_time_s,
    settling_time_s,
)
from pipeline.signal.streaming import (
    ClippingStream,
    CyclePeakStream,
    SettlingTracker,
    SuffixMaxima,
    envelope_stream,
    free_decay_settling_s,
)

FS = 1000.0
N = 6000

cuts_strategy = st.lists(st.integers(1, N - 1), min_size=0, max_size=10, unique=True)


def _signal(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.arange(N) / FS
    x = (1 + np.exp(-t)) * np.sin(2 * np.pi * 4.37 * t) + 0.05 * rng.standard_normal(N)
    return np.clip(x, -1.6, 1.5)


def _chunks(x: np.ndarray, cuts: list[int]) -> list[np.ndarray]:
    return np.split(x, sorted(cuts))


@settings(max_examples=30, deadline=None)
@given(cuts=cuts_strategy, seed=st.integers(0, 50))
def test_envelope_and_settling_stream(cuts: list[int], seed: int) -> None:
    x = _signal(seed)
    whole = envelope(x, FS, 4.37)
    stream = envelope_stream(FS, 4.37)
    tracker = SettlingTracker(1.0, 0.1, start_index=500)
    parts = []
    for chunk in _chunks(x, cuts):
        (env,) = stream.push(chunk)
        tracker.push(env)
        parts.append(env)
    (env,) = stream.finish()
    tracker.push(env)
    parts.append(env)
    np.testing.assert_array_equal(np.concatenate(parts), whole)
    expected = settling_time_s(whole, FS, 1.0, 0.1, start_s=0.5)
    got = tracker.settling_time_s(FS)
    assert (np.isnan(expected) and np.isnan(got)) or got == expected


@settings(max_examples=30, deadline=None)
@given(cuts=cuts_strategy, seed=st.integers(0, 50))
def test_cycle_peaks_stream(cuts: list[int], seed: int) -> None:
    x = _signal(seed)
    stream = CyclePeakStream(FS, 4.37)
    for chunk in _chunks(x, cuts):
        stream.push(chunk)
    np.testing.assert_array_equal(stream.peaks(), cycle_peaks(x, FS, 4.37))


@settings(max_examples=30, deadline=None)
@given(cuts=cuts_strategy, seed=st.integers(0, 50))
def test_clipping_stream(cuts: list[int], seed: int) -> None:
    x = _signal(seed)
    stream = ClippingStream()
    for chunk in _chunks(x, cuts):
        stream.push(chunk)
    whole = detect_clipping(x)
    assert whole.runs > 0
    assert stream.result() == (whole.samples, whole.runs)
    assert (stream.high, stream.low) == (whole.high, whole.low)


def test_settling_tracker_edge_cases() -> None:
    inside = SettlingTracker(1.0, 0.1)
    inside.push(np.ones(50))
    assert inside.settling_time_s(FS) == 0.0
    late = SettlingTracker(1.0, 0.1)
    late.push(np.r_[np.ones(50), 3.0])
    assert np.isnan(late.settling_time_s(FS))


@settings(max_examples=30, deadline=None)
@given(cuts=cuts_strategy, seed=st.integers(0, 50), start=st.integers(0, 3000))
def test_free_decay_settling_from_suffix_maxima(cuts: list[int], seed: int, start: int) -> None:
    rng = np.random.default_rng(seed)
    t = np.arange(N) / FS
    x = np.exp(-1.2 * t) * np.cos(2 * np.pi * 3.1 * t) + 0.002 * rng.standard_normal(N)
    maxima = SuffixMaxima()
    for chunk in _chunks(x, cuts):
        maxima.push(chunk)
    expected = free_decay_settling_time_s(x, FS, 0.05, frequency_hz=3.1, start_s=start / FS)
    got = free_decay_settling_s(maxima, FS, 3.1, 0.05, start_index=start)
    assert (np.isnan(expected) and np.isnan(got)) or got == pytest.approx(expected, abs=1e-12)
    assert maxima.max_from(0) == np.max(np.abs(x))
    assert maxima.last_above(0.5) == np.flatnonzero(np.abs(x) > 0.5)[-1]
