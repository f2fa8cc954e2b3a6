"""Gross-error removal: a Hampel-type rolling-median filter, in one piece or chunk by chunk.

Definition (held by ``tests/test_signal_outliers.py``): for a window of ``w = 2h + 1`` samples
centred on sample i, ``m_i`` is the window median and ``MAD_i`` the median of ``|x_j - m_i|``
over the same window (the exact per-window MAD, not the rolling median of ``|x - m|``, which
under-estimates the spread and replaces several times more clean samples). Sample i is a gross
error when ``|x_i - m_i| > max(threshold * 1.4826 * MAD_i, floor)`` and it stands out from
its two neighbours, ``|x_i - (x_{i-1} + x_{i+1}) / 2| > ISOLATION |x_i - m_i|`` (a spike one or
two samples wide does; a smooth crest, dip or hump of three or more samples, which real
records hold, does not, and replacing its middle sample alone would cut a notch into it); it
is then replaced by ``m_i``. The ``floor`` (an absolute deviation, unit of ``x``, default 0)
keeps a window whose MAD is tiny (a few samples, a quantised tail, a crest seen by three
samples) from calling ordinary samples gross errors; :mod:`pipeline.signal.cleaning` sets it
from the channel's own noise. At the ends the signal is mirrored (``d c b a | a b c d``), so
every sample has a full window and no output is NaN.

The exact MAD is evaluated only where it can matter. In a sorted window ``s_0 <= ... <= s_2h``
with ``m = s_h``, at least ``h + 1`` samples lie within ``MAD`` of ``m`` and they are contiguous
in sorted order, so ``MAD >= min(s_{h+q} - m, m - s_{h-q})`` with ``q = ceil(h / 2)``. Two rank
filters give that lower bound everywhere; samples it cannot clear (about 2 % of a noisy sine)
get the exact MAD. The result is identical to evaluating the exact MAD at every sample.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike

from pipeline.arrays import BoolArray, FloatArray, IntArray
from pipeline.signal._checks import as_signal, check_positive
from pipeline.signal.streaming import OverlapStream

MAD_TO_SIGMA = 1.4826
"""Consistency factor: 1.4826 x MAD estimates the standard deviation of Gaussian noise."""

MAD_BLOCK_VALUES = 2**21  # window values held at once for the exact MADs (16 MB)
NOISE_RATE_SAMPLES = 2**18
NOISE_RATE_SEED = 20261213
KNOWN_SIGMA_WINDOW = 2001
ISOLATION = 0.4
"""A flagged sample must depart from the mean of its two neighbours by more than this fraction
of its departure from the window median: a gross error one or two samples wide does (1 and
0.5), a crest or dip three or more samples wide does not (a sine's crest seen by 7 samples a
cycle: 0.31)."""


@dataclass(frozen=True)
class HampelResult:
    """Output of the Hampel filter.

    Attributes
    ----------
    cleaned : ndarray
        The signal with flagged samples replaced by the rolling median (same unit as the input).
    outlier : ndarray of bool
        True where a sample was flagged as a gross error.
    """

    cleaned: FloatArray
    outlier: BoolArray

    @property
    def count(self) -> int:
        """Number of flagged samples."""
        return int(np.count_nonzero(self.outlier))


def window_samples(window_s: float, sample_rate_hz: float) -> int:
    """Odd window length in samples for ``window_s``: the odd number in ``(n - 1, n + 1]`` with
    ``n = window_s x sample_rate_hz`` (at least 3).

    Parameters
    ----------
    window_s : float
        Window duration in s.
    sample_rate_hz : float
        Sample rate in Hz.

    Returns
    -------
    int

    Examples
    --------
    >>> from pipeline.signal import window_samples
    >>> window_samples(0.01, 1000.0), window_samples(0.0125, 1280.0)
    (11, 17)
    """
    n = check_positive(window_s, "window_s") * check_positive(sample_rate_hz, "sample_rate_hz")
    return max(3, 2 * int(np.floor(n / 2.0)) + 1)


def roughness_sigma(x: FloatArray, index: IntArray, size: int) -> FloatArray:
    """Robust standard deviation of the second differences of ``x`` over ``size`` samples
    centred on each of ``index``: ``1.4826 median |x_{j-1} - 2 x_j + x_{j+1}| / sqrt(6)``
    (the noise sigma of white noise; large where the signal itself is rough). Ends mirrored.

    Parameters
    ----------
    x : ndarray, shape (n,)
    index : ndarray of int, shape (m,)
        The samples to estimate it at.
    size : int
        Odd window length in samples.

    Returns
    -------
    ndarray, shape (m,)
        In the unit of ``x``.
    """
    xp = np.pad(x, 1, mode="symmetric")
    d2 = np.abs(xp[:-2] - 2.0 * xp[1:-1] + xp[2:])
    windows = np.lib.stride_tricks.sliding_window_view(np.pad(d2, size // 2, mode="symmetric"),
                                                       size)  # fmt: skip
    out = np.empty(index.size)
    block = max(1, MAD_BLOCK_VALUES // size)
    for i in range(0, index.size, block):
        c = index[i : i + block]
        out[i : i + block] = np.median(windows[c], axis=1)
    sigma: FloatArray = out * (MAD_TO_SIGMA / np.sqrt(6.0))
    return sigma


def _hampel_core(
    x: FloatArray,
    w: int,
    threshold: float,
    floor: float = 0.0,
    floor_z: float = 0.0,
    rough_size: int = 0,
) -> tuple[FloatArray, BoolArray]:
    from scipy import ndimage

    h = w // 2
    q = (h + 1) // 2
    med = ndimage.median_filter(x, size=w, mode="reflect")
    lo = ndimage.rank_filter(x, h - q, size=w, mode="reflect")
    hi = ndimage.rank_filter(x, h + q, size=w, mode="reflect")
    limit = threshold * MAD_TO_SIGMA
    # lower bound of the MAD, in place: min(hi - med, med - lo) * limit
    np.subtract(hi, med, out=hi)
    np.subtract(med, lo, out=lo)
    np.minimum(hi, lo, out=hi)
    hi *= limit
    if floor > 0:
        np.maximum(hi, floor, out=hi)
    dev = np.subtract(x, med, out=lo)
    np.abs(dev, out=dev)
    cand = np.flatnonzero(dev > hi)
    outlier = np.zeros(x.size, dtype=bool)
    if cand.size:
        padded = np.pad(x, h, mode="symmetric")  # mirrored ends, as the filters above
        windows = np.lib.stride_tricks.sliding_window_view(padded, w)
        mad = np.empty(cand.size)
        block = max(1, MAD_BLOCK_VALUES // w)  # candidates at a time: bounded memory
        for i in range(0, cand.size, block):
            c = cand[i : i + block]
            mad[i : i + block] = np.partition(np.abs(windows[c] - med[c, None]), h, axis=1)[:, h]
        flagged = cand[dev[cand] > np.maximum(limit * mad, floor)]
        if flagged.size:  # a spike stands out from its neighbours, a crest rides with them
            xp = np.pad(x, 1, mode="symmetric")
            jump = np.abs(x[flagged] - 0.5 * (xp[flagged] + xp[flagged + 2]))
            flagged = flagged[jump > ISOLATION * dev[flagged]]
        if rough_size and flagged.size:  # and beyond what the local roughness explains
            flagged = flagged[dev[flagged] > floor_z * roughness_sigma(x, flagged, rough_size)]
        outlier[flagged] = True
        cleaned = x.copy()
        cleaned[flagged] = med[flagged]
        return cleaned, outlier
    return x.copy(), outlier


def hampel(
    x: ArrayLike,
    window: int,
    threshold: float = 3.0,
    *,
    floor: float = 0.0,
    floor_z: float = 0.0,
    rough_size: int = 0,
) -> HampelResult:
    """Flag and replace gross errors with a centred rolling median (Hampel filter).

    Parameters
    ----------
    x : array_like, shape (n,)
        The signal (any unit; the output has the same unit).
    window : int
        Odd window length in samples, ``3 <= window <= n`` (see :func:`window_samples`).
    threshold : float
        Flag threshold in robust standard deviations (``1.4826 x MAD``).
    floor : float
        Smallest deviation from the window median that is flagged (unit of ``x``; 0: none).
    floor_z, rough_size : float, int
        With ``rough_size`` > 0 (odd), a flagged deviation must also exceed ``floor_z`` times
        :func:`roughness_sigma` over ``rough_size`` samples: a sample inside a rough stretch
        (an impact's ringing) is the signal, not an error.

    Returns
    -------
    HampelResult
        Cleaned signal, boolean outlier mask and count.

    Examples
    --------
    >>> import numpy as np
    >>> x = np.sin(np.linspace(0, 6, 200)); x[50] += 5.0
    >>> r = hampel(x, 7)
    >>> int(np.flatnonzero(r.outlier)[0]), r.count
    (50, 1)
    """
    w = _check_window(window)
    arr = as_signal(x, "x", min_samples=w)
    thr = check_positive(threshold, "threshold")
    cleaned, outlier = _hampel_core(arr, w, thr, _check_floor(floor), floor_z, int(rough_size))
    return HampelResult(cleaned, outlier)


def hampel_halo(window: int, rough_size: int = 0) -> int:
    """Samples each side of a sample that its filtered value depends on.

    Parameters
    ----------
    window : int
        Odd window length in samples.
    rough_size : int
        The roughness window (0: none).

    Returns
    -------
    int
    """
    return max(int(window) // 2, int(rough_size) // 2 + 1 if rough_size else 0)


@lru_cache(maxsize=64)
def noise_flag_rate(window: int, threshold: float = 3.0) -> float:
    """The fraction of samples the filter flags in white Gaussian noise alone: its false-alarm
    rate at this window and threshold.

    A window judges the noise from its own few samples, so the rate is well above the 0.27 % of
    a known sigma at 3 sigma: about 1.2 % for 25 samples, 3.5 % for 9. A signal that changes
    within the window widens its MAD and gets fewer flags (0.1-0.3 % on the stand's frame
    signal). Estimated on ``NOISE_RATE_SAMPLES`` samples of seeded noise (a relative standard
    error of about 2 % at 25 samples and 3 sigma), so the same settings always give the same
    value. A window of over ``KNOWN_SIGMA_WINDOW`` samples knows sigma as well as that estimate
    can tell: its rate is the Gaussian tail, ``2 Phi(-threshold)``.

    Parameters
    ----------
    window : int
        Odd window length in samples (see :func:`window_samples`).
    threshold : float
        Flag threshold in robust standard deviations.

    Returns
    -------
    float
        The fraction of samples flagged, 0 to 1.
    """
    if _check_window(window) > KNOWN_SIGMA_WINDOW:
        from scipy.stats import norm

        return float(2 * norm.sf(check_positive(threshold, "threshold")))
    noise = np.random.default_rng(NOISE_RATE_SEED).standard_normal(NOISE_RATE_SAMPLES)
    return hampel(noise, window, threshold).count / NOISE_RATE_SAMPLES


def _check_floor(floor: float) -> float:
    f = float(floor)
    if not f >= 0 or not np.isfinite(f):
        raise ValueError(f"floor must be a finite deviation >= 0, got {floor!r}")
    return f


def _check_window(window: int) -> int:
    w = int(window)
    if w != window or w < 3 or w % 2 == 0:
        raise ValueError(f"window must be an odd integer >= 3 samples, got {window!r}")
    return w


class HampelStream:
    """The Hampel filter applied chunk by chunk, identical to :func:`hampel` on the whole signal.

    Feed consecutive chunks with :meth:`push` and call :meth:`finish` once at the end; each call
    returns the samples that are final so far (a chunk's last :func:`hampel_halo` samples wait
    for the next chunk). Memory is one chunk plus a window.

    Parameters
    ----------
    window : int
        Odd window length in samples.
    threshold : float
        Flag threshold in robust standard deviations.
    floor : float
        Smallest deviation from the window median that is flagged (unit of the signal).
    """

    def __init__(
        self,
        window: int,
        threshold: float = 3.0,
        *,
        floor: float = 0.0,
        floor_z: float = 0.0,
        rough_size: int = 0,
    ) -> None:
        self.window = _check_window(window)
        self.threshold = check_positive(threshold, "threshold")
        self.floor = _check_floor(floor)
        self.halo = hampel_halo(self.window, rough_size)
        self._stream = OverlapStream(
            self.halo,
            lambda buf: _hampel_core(
                buf, self.window, self.threshold, self.floor, floor_z, int(rough_size)
            ),
            2,
            min_total=self.window,
            what="outlier removal",
        )

    def push(self, chunk: ArrayLike) -> HampelResult:
        """Add the next chunk; return the samples that no later chunk can change."""
        cleaned, outlier = self._stream.push(as_signal(chunk, "chunk", min_samples=0))
        return HampelResult(cleaned, outlier.astype(bool))

    def finish(self) -> HampelResult:
        """Flush the last samples (the true end of the signal is mirrored)."""
        cleaned, outlier = self._stream.finish()
        return HampelResult(cleaned, outlier.astype(bool))
