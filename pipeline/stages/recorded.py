"""Metrics taken on the samples that were recorded, for the process stage.

- An irregularly sampled run is resampled onto its median step for what needs a uniform grid
  (spectra, envelopes, per-cycle peaks, the forced settling time); its peak, peak-to-peak and
  RMS come from the recorded samples (cleaned by the same spec, DC removed alike), and a
  warning states what the grid would have cost.
- A run without steady excitation (no ``excitation_hz``: a release or an impact) gets the
  free-decay analysis of :mod:`pipeline.signal.free_decay` on each non-table channel, on the
  recorded samples. A channel in which that analysis finds no decay (an ambient or random
  response) has ``response_kind = "ambient"`` and no settling time.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.signal._checks import InsufficientSignalError
from pipeline.signal.free_decay import FreeDecay, free_decay
from pipeline.store import iter_run_blocks

if TYPE_CHECKING:
    from pipeline.config import Run
    from pipeline.signal.channel import ChannelSummary
    from pipeline.signal.cleaning import CleaningSpec
    from pipeline.stages.run_data import RunData
    from pipeline.stages.run_source import RunSource

MAX_DECAY_SAMPLES = 1 << 21


def recorded_signal(src: RunSource, spec: CleaningSpec, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(time_s, cleaned and DC-removed values) of a channel on its recorded samples."""
    assert src.recorded is not None and src.recorded_time is not None  # an irregular run
    t, x = src.recorded_time, src.recorded[name]
    y = spec.clean(x).cleaned
    return t, (y - spec.dc_offset if spec.dc_removed else y)


def use_recorded_amplitudes(
    src: RunSource,
    specs: dict[str, CleaningSpec],
    summaries: dict[str, ChannelSummary],
    warnings: list[str],
) -> None:
    """Peak, peak-to-peak and RMS of an irregular run from its recorded samples (in place),
    with a warning saying how much the resampled grid would have lowered them."""
    if src.recorded is None or src.recorded_time is None:
        return
    costs = []
    for name, s in summaries.items():
        _, y = recorded_signal(src, specs[name], name)
        grid_peak, grid_rms = s.peak, s.rms
        s.peak = float(np.max(np.abs(y)))
        s.peak_to_peak = float(y.max() - y.min())
        s.rms = float(np.sqrt(np.mean(y * y)))
        s.crest_factor = s.peak / s.rms if s.rms > 0 else float("nan")
        if s.peak > 0 and s.rms > 0:
            costs.append(
                f"{name} peak {100 * (grid_peak / s.peak - 1):+.1f} %, "
                f"RMS {100 * (grid_rms / s.rms - 1):+.1f} %"
            )
    warnings.append(
        f"irregular sampling: peak, peak-to-peak and RMS are taken on the {src.recorded_time.size} "
        f"recorded samples; on the {src.sample_rate_hz:.6g} Hz grid they would differ by: "
        + "; ".join(costs)
    )


def free_decays(
    run: Run,
    src: RunSource,
    specs: dict[str, CleaningSpec],
    clean_path: Path,
    band: float,
    table: str | None,
    warnings: list[str],
) -> dict[str, FreeDecay]:
    """The free-decay analysis of every non-table channel of a run without excitation."""
    if run.excitation_hz is not None:
        return {}
    names = [n for n in src.names if n != table and src.fields[n].get("role") != "length"]
    if src.recorded is not None:
        signals = {n: recorded_signal(src, specs[n], n) for n in names}
    else:
        parts: dict[str, list[np.ndarray]] = {n: [] for n in ["time_s", *names]}
        limit = round(float(run.activation_s) * src.sample_rate_hz) + MAX_DECAY_SAMPLES + 1
        rows = 0
        for block in iter_run_blocks(clean_path, names):  # no more than the analysis uses
            for n in parts:
                parts[n].append(block[n])
            rows += block["time_s"].size
            if rows > limit:
                break
        t = np.concatenate(parts["time_s"])
        signals = {n: (t, np.concatenate(parts[n])) for n in names}
    out = {}
    for name, (t, y) in signals.items():
        first = int(np.searchsorted(t, float(run.activation_s)))
        if t.size - first > MAX_DECAY_SAMPLES:  # a decay is seconds long; an hour is not one
            warnings.append(
                f"{name}: free decay: analysed over the first {MAX_DECAY_SAMPLES} samples after "
                f"the start ({t[first + MAX_DECAY_SAMPLES] - t[first]:.4g} s) of {t.size}"
            )
            t, y = t[: first + MAX_DECAY_SAMPLES], y[: first + MAX_DECAY_SAMPLES]
        try:
            out[name] = free_decay(t, y, band, start_s=float(run.activation_s))
        except InsufficientSignalError as exc:
            warnings.append(f"{name}: {exc}")
            continue
        warnings.extend(f"{name}: {p}" for p in out[name].problems)
    return out


FREE_DECAY_COLUMNS = (
    "natural_frequency_hz", "natural_frequency_hz_std", "damping_ratio_logdec",
    "damping_ratio_logdec_std", "damping_ratio_envelope", "damping_ratio_envelope_std",
)  # fmt: skip


def decay_columns(data: RunData, name: str, table: str | None) -> dict[str, Any]:
    """The metrics-table columns of the free-decay analysis (NaN where it does not apply),
    and the settling time's resolution (half a period of the envelope, either kind)."""
    decay = data.decays.get(name)
    kind = "forced" if data.excitation_hz is not None else "free_decay"
    if decay is not None and not decay.is_decay:
        kind = "ambient"
    row: dict[str, Any] = {
        "response_kind": kind,
        **{col: float("nan") for col in FREE_DECAY_COLUMNS},
        "settling_time_resolution_s": float("nan"),
        "settling_from_s": float(data.run.activation_s),  # where the settling time starts
    }
    if data.excitation_hz is not None and name != table:
        row["settling_time_resolution_s"] = 0.5 / data.excitation_hz
    if decay is not None:
        row.update({col: getattr(decay, col) for col in FREE_DECAY_COLUMNS})
        row["settling_time_resolution_s"] = decay.settling_time_resolution_s
        if np.isfinite(decay.settling_from_s):
            row["settling_from_s"] = decay.settling_from_s
    return row
