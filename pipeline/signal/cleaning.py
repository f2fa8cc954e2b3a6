"""The cleaning specification: how one channel of a run is cleaned, decided in one place.

The process stage, the simulate stage (the table channel that drives a matching case) and the
report all use :func:`plan_cleaning` / :class:`CleaningSpec`; the spec is stored in the clean
file's metadata, so that the report states what was done instead of recomputing it.

The rules (held by ``tests/test_signal_cleaning.py`` and ``tests/test_cleaning_real.py``):

- **Window.** ``processing.outlier_window_s`` when the campaign sets it (converted to an odd
  number of samples by :func:`~pipeline.signal.outliers.window_samples`), else
  ``DEFAULT_WINDOW_SAMPLES`` = 7 samples at any rate. A gross error is one sample (or two): a
  7-sample median outvotes up to 3 of them, and any physical feature wider than 3 samples
  survives it, at 19 Hz as at 12.8 kHz.
- **Limit.** Sample i is flagged when ``|x_i - m_i| > max(z * 1.4826 * MAD_i, z_n * sigma_n)``:
  ``m_i`` and ``MAD_i`` are the window's median and exact MAD, ``sigma_n`` the channel's own
  robust noise (from second differences, at least its quantisation step) and ``z_n`` the level
  Gaussian noise exceeds about once in two records of n samples (``2 n Phi(-z_n) = 1/2``: 4.0
  for 10^4 samples, 5.0 for 1.3 10^6). The floor ``z_n * sigma_n`` cannot shrink with the
  window: a crest seen by few samples or a quantised tail stays below it. The deviation must
  also exceed ``z_n`` times the local roughness (the robust sigma of the second differences
  over ``ROUGHNESS_WINDOW`` = 31 samples): inside an impact's ringing a swing is the signal,
  while an isolated spike moves only 3 of those 31 differences. ``z`` is
  ``processing.outlier_threshold`` when set, else ``z_n`` too (a sharp physical transient, whose
  neighbours swing as well, stays within ``z_n`` window spreads).
- **When it is applied.** A single-sample excursion can only be told from the signal when the
  signal is smooth at the sample scale. The filter runs when the window has at least
  ``MIN_WINDOW_SAMPLES`` samples and the channel's spectral edge (the frequency below which
  ``EDGE_POWER_FRACTION`` of its AC power lies, from a median-averaged Welch PSD that the rare
  gross errors cannot move) has at least ``max(MIN_SAMPLES_PER_CYCLE, 2 x window)`` samples per
  cycle: the window then spans at most half a cycle of any content that matters. Otherwise the
  channel passes unchanged and the spec says why (broadband records, impacts sampled near
  their bandwidth, 19 Hz phone records of a 3 Hz decay).
- **DC.** The mean of the cleaned steady window is removed when the channel is declared
  DC-coupled, or when it exceeds ``DC_OFFSET_RATIO`` times the window's AC RMS (an undeclared
  DC sensor, said in a warning); otherwise the signal keeps its mean.

The channel statistics come from the steady window (the last ``steady_window_s`` of the run,
with half a window of context): the same samples in every stage, read once.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from pipeline.signal.noise import EDGE_POWER_FRACTION, ChannelNoise, channel_noise, extreme_z
from pipeline.signal.outliers import HampelResult, HampelStream, hampel, hampel_halo, window_samples

if TYPE_CHECKING:
    from pipeline.config import Processing

DEFAULT_WINDOW_SAMPLES = 7
ROUGHNESS_WINDOW = 31  # samples over which the local roughness (second differences) is judged
MIN_WINDOW_SAMPLES = 5
MIN_SAMPLES_PER_CYCLE = 8
DC_OFFSET_RATIO = 0.5
MIN_PROBE_SAMPLES = 16


@dataclass(frozen=True)
class CleaningSpec:
    """How one channel is cleaned (amplitudes in the signal's unit, m/s^2 for accelerations).

    ``applied`` False means the channel passes unchanged, ``reason`` says why (and, when
    applied, what the window and limit are). ``floor`` is the smallest deviation from the window
    median that is flagged; ``dc_offset`` is subtracted after cleaning when ``dc_removed``.
    """

    applied: bool
    reason: str
    sample_rate_hz: float
    window_samples: int
    window_rule: str
    threshold: float
    threshold_rule: str
    noise_sigma: float
    floor: float
    samples_per_cycle: float
    floor_z: float = 0.0
    roughness_window: int = 0
    dc_rule: str = "kept"
    dc_removed: bool = False
    dc_offset: float = 0.0

    @property
    def halo(self) -> int:
        """Samples each side of a sample that its cleaned value depends on."""
        return hampel_halo(self.window_samples, self.roughness_window)

    @property
    def window_s(self) -> float:
        """The window's duration in s."""
        return self.window_samples / self.sample_rate_hz

    def clean(self, x: ArrayLike) -> HampelResult:
        """The cleaned signal (before DC removal) and the outlier mask."""
        arr = np.asarray(x, dtype=float)
        if not self.applied or arr.size < self.window_samples:
            return HampelResult(arr.copy(), np.zeros(arr.size, dtype=bool))
        return hampel(arr, self.window_samples, self.threshold, floor=self.floor,
                      floor_z=self.floor_z, rough_size=self.roughness_window)  # fmt: skip

    def stream(self) -> CleaningStream:
        """A chunk-by-chunk cleaner identical to :meth:`clean`."""
        return CleaningStream(self)

    def with_dc(self, removed: bool, offset: float, rule: str) -> CleaningSpec:
        """The spec with its DC decision."""
        return dataclasses.replace(self, dc_removed=removed, dc_offset=offset, dc_rule=rule)

    def as_metadata(self) -> dict[str, Any]:
        """A JSON-ready mapping (stored in the clean file's metadata)."""
        out = dataclasses.asdict(self)
        out["window_s"] = self.window_s
        return out

    @classmethod
    def from_metadata(cls, doc: dict[str, Any]) -> CleaningSpec:
        """The spec back from :meth:`as_metadata`."""
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in doc.items() if k in names})

    def describe(self) -> str:
        """One sentence for a report or a log."""
        if not self.applied:
            return f"not applied: {self.reason}"
        return (
            f"{self.window_samples}-sample window ({1000 * self.window_s:.3g} ms, "
            f"{self.window_rule}); a sample is replaced by the window median when it departs "
            f"from it by more than {self.threshold:.3g} window robust σ ({self.threshold_rule}) "
            f"and by more than {self.floor:.3g} (the channel's noise σ {self.noise_sigma:.3g} "
            "times the level noise reaches once per record)"
        )


class CleaningStream:
    """:meth:`CleaningSpec.clean` chunk by chunk. Either way (filter applied or not) the last
    :attr:`CleaningSpec.halo` samples of what was pushed wait for the next chunk, as the filter
    needs, so that callers see the same lag."""

    def __init__(self, spec: CleaningSpec) -> None:
        self.spec = spec
        self._lag = spec.halo
        self._held = np.zeros(0)
        self._hampel = (
            HampelStream(spec.window_samples, spec.threshold, floor=spec.floor,
                         floor_z=spec.floor_z, rough_size=spec.roughness_window)
            if spec.applied
            else None
        )  # fmt: skip

    def push(self, chunk: ArrayLike) -> HampelResult:
        """Add the next chunk; return the samples now final."""
        if self._hampel is not None:
            return self._hampel.push(chunk)
        buf = np.concatenate([self._held, np.asarray(chunk, dtype=float)])
        cut = max(0, buf.size - self._lag)
        self._held = buf[cut:]
        return HampelResult(buf[:cut], np.zeros(cut, dtype=bool))

    def finish(self) -> HampelResult:
        """Flush the last samples."""
        if self._hampel is not None:
            return self._hampel.finish()
        out, self._held = self._held, np.zeros(0)
        return HampelResult(out, np.zeros(out.size, dtype=bool))


def window_for(processing: Processing, sample_rate_hz: float) -> tuple[int, str]:
    """The outlier window in samples and where it comes from.

    Parameters
    ----------
    processing : pipeline.config.Processing
        The campaign's ``outlier_window_s`` (None: the default window).
    sample_rate_hz : float
        The run's sample rate in Hz.

    Returns
    -------
    window : int
        Odd window length in samples.
    rule : str
        Where it comes from, as the cleaning spec quotes it.
    """
    window_s = processing.outlier_window_s
    if window_s is None:
        return DEFAULT_WINDOW_SAMPLES, f"the default {DEFAULT_WINDOW_SAMPLES} samples"
    return window_samples(window_s, sample_rate_hz), f"outlier_window_s = {window_s:g} s"


def halo_for(window: int) -> int:
    """Samples each side that a cleaned sample depends on, for a window of ``window``.

    Parameters
    ----------
    window : int
        Odd window length in samples.

    Returns
    -------
    int
    """
    return hampel_halo(window, ROUGHNESS_WINDOW)


def steady_probe(samples: int, sample_rate_hz: float, steady_window_s: float, window: int) -> int:
    """First row of the samples the channel statistics come from: the steady window (the last
    ``steady_window_s``, the whole run when it is shorter) with the filter's context.

    Parameters
    ----------
    samples : int
        The run's length in samples.
    sample_rate_hz : float
        Its sample rate in Hz.
    steady_window_s : float
        The campaign's steady window, s.
    window : int
        The outlier window in samples (half of it is the context added).

    Returns
    -------
    int
        The first row, 0 for a run shorter than the steady window.
    """
    start = samples - min(samples, round(steady_window_s * sample_rate_hz))
    return max(0, start - halo_for(window))


def cleaning_spec(
    processing: Processing, sample_rate_hz: float, samples: int, noise: ChannelNoise
) -> CleaningSpec:
    """The cleaning spec of a channel of ``samples`` samples at ``sample_rate_hz``.

    Parameters
    ----------
    processing : pipeline.config.Processing
        The campaign's ``outlier_window_s`` and ``outlier_threshold`` (None: the defaults).
    sample_rate_hz : float
        The run's sample rate in Hz.
    samples : int
        The run's length (it sets the extreme-value level ``z_n``).
    noise : ChannelNoise
        The channel's statistics (:func:`channel_noise` of the steady window).

    Returns
    -------
    CleaningSpec
        Whether the filter applies and why, with its window, threshold and floor.
    """
    window, window_rule = window_for(processing, sample_rate_hz)
    z_n = extreme_z(samples)
    threshold = processing.outlier_threshold
    if threshold is None:
        threshold, threshold_rule = z_n, f"the default: noise exceeds it once in {samples} samples"
    else:
        threshold_rule = f"outlier_threshold = {threshold:g}"
    floor = z_n * noise.noise_sigma
    spc = sample_rate_hz / noise.edge_hz if noise.edge_hz > 0 else float("inf")
    need = max(MIN_SAMPLES_PER_CYCLE, 2 * window)
    common: dict[str, Any] = dict(
        sample_rate_hz=float(sample_rate_hz),
        window_samples=window,
        window_rule=window_rule,
        threshold=float(threshold),
        threshold_rule=threshold_rule,
        noise_sigma=noise.noise_sigma,
        floor=floor,
        samples_per_cycle=spc,
        floor_z=z_n,
        roughness_window=ROUGHNESS_WINDOW,
    )
    if window < MIN_WINDOW_SAMPLES:
        reason = (
            f"{window_rule} is a {window}-sample window at {sample_rate_hz:.6g} Hz; the median "
            f"and MAD of fewer than {MIN_WINDOW_SAMPLES} samples cannot tell a gross error from "
            f"the signal (set outlier_window_s >= {MIN_WINDOW_SAMPLES / sample_rate_hz:.2g} s, or "
            "leave it out for the default)"
        )
        return CleaningSpec(False, reason, **common)
    if samples < max(window, MIN_PROBE_SAMPLES):
        reason = f"{samples} samples, too few for a {window}-sample window"
        return CleaningSpec(False, reason, **common)
    if spc < need:
        reason = (
            f"{EDGE_POWER_FRACTION:.0%} of the record's typical power (median Welch: its noise "
            f"included, a brief event left out) lies below {noise.edge_hz:.4g} Hz, "
            f"{spc:.1f} samples per cycle at {sample_rate_hz:.6g} Hz (fewer than {need} for a "
            f"{window}-sample window): single-sample swings are the signal there, the filter "
            "cannot tell gross errors from it"
        )
        return CleaningSpec(False, reason, **common)
    reason = f"{spc:.0f} samples per cycle at the {noise.edge_hz:.4g} Hz spectral edge"
    return CleaningSpec(True, reason, **common)


def dc_decision(coupling: str | None, cleaned_steady: ArrayLike) -> tuple[bool, float, str]:
    """Whether to remove the mean of the cleaned steady window, the mean, and the rule met.

    Parameters
    ----------
    coupling : str or None
        The channel's declared coupling (``"dc"`` removes the mean; None: undeclared).
    cleaned_steady : array_like, shape (n,)
        The cleaned steady window.

    Returns
    -------
    remove : bool
        Whether to remove the mean.
    offset : float
        The window's mean, in the signal's unit.
    rule : str
        The rule met, as the cleaning spec quotes it.
    """
    x = np.asarray(cleaned_steady, dtype=float)
    offset = float(np.mean(x))
    if coupling == "dc":
        return True, offset, "removed (the channel is declared DC-coupled)"
    ac_rms = float(np.std(x))
    if abs(offset) > DC_OFFSET_RATIO * ac_rms and abs(offset) > 0:
        return (
            True,
            offset,
            (
                f"a DC offset of {offset:.4g} (more than {DC_OFFSET_RATIO:g} times the AC RMS "
                f"{ac_rms:.3g}) was removed although the channel is not declared DC-coupled"
            ),
        )
    return False, offset, "kept (not declared DC-coupled, no offset above half the AC RMS)"


def plan_cleaning(
    processing: Processing,
    sample_rate_hz: float,
    samples: int,
    probe: ArrayLike,
    steady_from: int,
    coupling: str | None,
) -> tuple[CleaningSpec, HampelResult]:
    """The spec of one channel and its cleaned steady window.

    Parameters
    ----------
    processing : pipeline.config.Processing
    sample_rate_hz : float
    samples : int
        The run's length.
    probe : ndarray
        The raw rows from :func:`steady_probe` to the end of the run.
    steady_from : int
        Index in ``probe`` where the steady window starts (after the context).
    coupling : str or None
        The channel's declared coupling ("ac", "dc" or unknown).

    Returns
    -------
    (CleaningSpec, HampelResult)
        The spec with its DC decision, and the cleaned steady window (before DC removal).
    """
    arr = np.asarray(probe, dtype=float)
    if arr.size >= MIN_PROBE_SAMPLES:
        noise = channel_noise(arr, sample_rate_hz)
    else:
        noise = ChannelNoise(0.0, 0.0, 0.0)
    spec = cleaning_spec(processing, sample_rate_hz, samples, noise)
    res = spec.clean(arr)
    tail = HampelResult(res.cleaned[steady_from:], res.outlier[steady_from:])
    removed, offset, rule = dc_decision(coupling, tail.cleaned)
    return spec.with_dc(removed, offset if removed else 0.0, rule), tail
