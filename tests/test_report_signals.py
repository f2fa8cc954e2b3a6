"""Signal reductions for the report's figures, against closed forms."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.report.signals import amplitude_spectrum, envelope, envelope_line, window


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(min_value=10, max_value=50_000),
    bins=st.integers(min_value=2, max_value=600),
    seed=st.integers(min_value=0, max_value=2**31),
)
def test_envelope_keeps_every_extreme(n: int, bins: int, seed: int) -> None:
    x = np.random.default_rng(seed).normal(size=n)
    t = np.arange(n) / 100.0
    tb, lo, hi = envelope(t, x, bins)
    assert lo.min() == x.min() and hi.max() == x.max()
    assert np.all(lo <= hi) and np.all(np.diff(tb) > 0)
    if n >= 2 * bins:
        assert tb.size == bins
        edges = np.linspace(0, n, bins + 1).astype(int)
        k = bins // 2
        assert lo[k] == x[edges[k] : edges[k + 1]].min()
        assert hi[k] == x[edges[k] : edges[k + 1]].max()


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(min_value=10, max_value=50_000),
    bins=st.integers(min_value=2, max_value=600),
    seed=st.integers(min_value=0, max_value=2**31),
)
def test_envelope_line_is_time_ordered_and_keeps_the_extremes(n, bins, seed) -> None:
    x = np.random.default_rng(seed).normal(size=n)
    t = np.arange(n) * 1e-3
    tl, vl = envelope_line(t, x, bins)
    assert np.all(np.diff(tl) >= 0)
    assert vl.max() == x.max() and vl.min() == x.min()
    assert set(vl) <= set(x)
    if n >= 2 * bins:
        assert tl.size <= 2 * bins + 2


def test_amplitude_spectrum_of_a_sine_peaks_at_its_frequency_and_amplitude() -> None:
    fs, f0, amp = 1000.0, 12.5, 3.7
    t = np.arange(40_000) / fs
    x = 0.8 + amp * np.sin(2 * np.pi * f0 * t + 0.3)
    f, a = amplitude_spectrum(x, fs, max_frequency_hz=100.0)
    assert f[-1] <= 100.0 and f[1] == pytest.approx(fs / t.size)
    k = int(np.argmax(a))
    assert f[k] == pytest.approx(f0)
    assert a[k] == pytest.approx(amp, rel=1e-3)  # f0 on a bin: the Hann window's gain is exact
    assert a[0] < 1e-9  # the mean is removed


def test_window_selects_the_half_open_interval() -> None:
    t = np.arange(10) * 0.5
    tw, vw = window(t, t * 2, 1.0, 3.0)
    assert tw.tolist() == [1.0, 1.5, 2.0, 2.5]
    assert vw.tolist() == [2.0, 3.0, 4.0, 5.0]


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(min_value=6400, max_value=40_000),
    seed=st.integers(min_value=0, max_value=2**31),
    cuts=st.lists(st.integers(min_value=1, max_value=39_999), max_size=12),
)
def test_a_reduction_block_by_block_is_the_whole_signal_reduced(n, seed, cuts) -> None:
    """A long run is read row group by row group: the envelope and the detail windows come
    out exactly as from the whole signal, wherever the blocks are cut (down to one sample)."""
    from pipeline.report.signals import Reduction

    rng = np.random.default_rng(seed)
    x, t = rng.normal(size=n), 3.0 + np.arange(n) / 1000.0
    spans = [(5.0, 6.25), (t[-1] - 1.0, t[-1] + 1e-9), (5.5, 7.0)]  # overlapping, to the end
    reduction = Reduction(n, 400, spans, keep_all_below=6400)
    edges = [0, *sorted({c for c in cuts if c < n}), n]
    for lo, hi in itertools.pairwise(edges):
        reduction.push(t[lo:hi], x[lo:hi])
    for got, expected in zip(reduction.band(), envelope(t, x, 400), strict=True):
        np.testing.assert_array_equal(got, expected)
    kept_t, kept_x = reduction.kept()
    for span in spans:
        for got, expected in zip(window(kept_t, kept_x, *span), window(t, x, *span), strict=True):
            np.testing.assert_array_equal(got, expected)
    assert kept_t.size < n  # only the windows are held


def test_a_short_signal_is_kept_whole() -> None:
    from pipeline.report.signals import Reduction

    t = np.arange(1000) / 100.0
    reduction = Reduction(t.size, 400, [(1.0, 2.0)], keep_all_below=6400)
    reduction.push(t[:10], np.sin(t[:10]))
    reduction.push(t[10:], np.sin(t[10:]))
    assert reduction.band() is None
    np.testing.assert_array_equal(reduction.kept()[1], np.sin(t))
