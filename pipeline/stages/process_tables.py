"""Campaign-level part of the process stage: reductions, repeat spread, model-vs-experiment
error, and the metrics / errors / spectra tables written to ``processed/<id>/``."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.atomic import atomic_path
from pipeline.errors import DataError
from pipeline.signal._checks import InsufficientSignalError
from pipeline.signal.compare import interval_errors, nrmse, phase_shift_s, shift_signal
from pipeline.signal.metrics import steady_amplitude
from pipeline.signal.spectra import spectral_peaks
from pipeline.signal.streaming import CyclePeakStream
from pipeline.stages.recorded import decay_columns
from pipeline.stages.run_data import MIN_PSD_BINS, ProcessResult
from pipeline.stages.run_source import imposed_drift
from pipeline.store import iter_run_blocks, read_run_schema, write_table

if TYPE_CHECKING:
    import pandas as pd

    from pipeline.config import Campaign
    from pipeline.layout import Layout
    from pipeline.signal.channel import ChannelSummary, SteadyResult
    from pipeline.stages.run_data import RunData

WARNING_SEPARATOR = " | "  # between a run's warnings in the metrics table (they hold "; ")
ERROR_COLUMNS = [
    "run", "channel", "kind", "interval", "start_s", "end_s", "cycles",
    "measured_m_s2", "compared_m_s2", "error_pct", "shift_s",
]  # fmt: skip
MODEL_COLUMNS = [
    "model_error_pct", "model_nrmse_pct", "model_error_max_interval_pct", "repeat_error_pct",
]  # fmt: skip


def write_campaign_tables(
    campaign: Campaign, layout: Layout, done: list[Any], paths: list[Path], skipped: list[str]
) -> ProcessResult:
    """Add the campaign-level columns, write the tables and return a ``ProcessResult``."""
    import pandas as pd

    metrics = pd.DataFrame([row for d in done for row in d.rows])
    for col in ["reduction_peak_pct", "reduction_steady_pct", "damping_change_pct",
                "reduction_settling_pct", *MODEL_COLUMNS]:  # fmt: skip
        metrics[col] = np.nan
    warnings = [f"{d.run.id}: {w}" for d in done for w in d.warnings]
    _reductions(metrics, warnings, _imposed_drifts(campaign, layout, done))
    error_rows = _repeat_errors(metrics)
    for d in done:
        try:
            error_rows += _model_errors(campaign, layout, d, metrics)
        except (InsufficientSignalError, DataError) as exc:
            warnings.append(f"{d.run.id}: model error not computed: {exc}")
    metrics["warnings"] = [
        WARNING_SEPARATOR.join(w.split(": ", 1)[1] for w in warnings if w.startswith(f"{r}: "))
        for r in metrics["run"]
    ]
    errors = pd.DataFrame(error_rows, columns=ERROR_COLUMNS)
    spectra = _spectra_table([piece for d in done for piece in d.spectra])
    meta = {"campaign": campaign.id, "campaign_sha256": campaign.sha256}
    cid = campaign.id
    write_table(layout.metrics(cid), metrics, meta)
    csv_path = layout.metrics(cid).with_suffix(".csv")
    with atomic_path(csv_path) as tmp:
        metrics.to_csv(tmp, index=False)
    write_table(layout.errors(cid), errors, meta)
    write_table(layout.spectra(cid), spectra, meta)
    out = [*paths, layout.metrics(cid), csv_path, layout.errors(cid), layout.spectra(cid)]
    return ProcessResult(metrics, errors, spectra, out, warnings + skipped, skipped)


def _spectra_table(pieces: list[tuple[Any, ...]]) -> Any:
    """One tidy table: run, channel, kind (amplitude | psd), frequency_hz, value, unit."""
    import pandas as pd

    sizes = [p[4].size for p in pieces]
    columns: dict[str, Any] = {}
    for i, key in enumerate(("run", "channel", "kind", "unit")):
        labels = [p[i] for p in pieces]
        columns[key] = pd.Categorical(np.repeat(labels, sizes), categories=sorted(set(labels)))
    columns["frequency_hz"] = np.concatenate([p[4] for p in pieces]) if pieces else []
    columns["value"] = np.concatenate([p[5] for p in pieces]) if pieces else []
    return pd.DataFrame(columns)[["run", "channel", "kind", "frequency_hz", "value", "unit"]]


def _imposed_drifts(campaign: Campaign, layout: Layout, done: list[RunData]) -> dict[str, str]:
    """The runs the virtual stand recorded on a drifting frame, each with its drift in words:
    their frame is not the reference's."""
    drifts = {d.run.id: imposed_drift(campaign, layout, d.run) for d in done}
    return {rid: words for rid, words in drifts.items() if words}


def _reductions(metrics: pd.DataFrame, warnings: list[str], drifts: dict[str, str]) -> None:
    """Each run's reductions against its reference, where the two frames are the same: none
    for a run of the virtual stand whose frame was made to drift (nor against one), since
    its response then differs by the drift as well as by the damper."""
    keys = zip(metrics["run"], metrics["channel"], strict=True)
    index = {key: i for i, key in enumerate(keys)}
    for i, row in metrics.iterrows():
        ref = row["reference"]
        if not ref or row["role"] == "table":
            continue
        if drifts.get(row["run"]) != drifts.get(ref):
            if row["role"] == "frame":
                what = drifts.get(row["run"]) or drifts[ref]
                drifted = row["run"] if row["run"] in drifts else ref
                warnings.append(
                    f"{row['run']}: reduction: not computed against {ref!r}: the virtual "
                    f"stand's frame drifted in run {drifted!r} ({what}) and not in the other, "
                    "so their responses differ by the drift as well as by the damper"
                )
            continue
        j = index.get((ref, row["channel"]))
        if j is None:
            warnings.append(
                f"{row['run']}: reduction: the reference run {ref!r} has no processed channel "
                f"{row['channel']!r} (record or ingest it)"
            )
            continue
        for metric, col in (("peak_m_s2", "reduction_peak_pct"),
                            ("steady_amplitude_m_s2", "reduction_steady_pct")):  # fmt: skip
            ref_value = metrics.at[j, metric]
            if ref_value > 0:
                metrics.at[i, col] = 100.0 * (1.0 - row[metric] / ref_value)
        if not row["response_kind"] == metrics.at[j, "response_kind"] == "free_decay":
            continue
        ts_ref = metrics.at[j, "settling_time_s"]
        if ts_ref > 0:
            metrics.at[i, "reduction_settling_pct"] = 100.0 * (
                1.0 - row["settling_time_s"] / ts_ref
            )
        zeta_ref = metrics.at[j, "damping_ratio_envelope"]
        if zeta_ref > 0:  # the damper's added damping, from the envelope fits
            metrics.at[i, "damping_change_pct"] = 100.0 * (
                row["damping_ratio_envelope"] / zeta_ref - 1.0
            )


def _repeat_errors(metrics: pd.DataFrame) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    frame = metrics[(metrics["role"] == "frame") & (metrics["policy"] == "")]  # retuned: none
    keyed = frame.assign(
        _len=frame["length_m"].fillna(-1.0), _exc=frame["excitation_hz"].fillna(-1.0)
    )
    for _, group in keyed.groupby(["pendulum", "_len", "_exc"], sort=True):
        foreign = (group["pendulum"] == "").all()
        if len(group) < 2 or foreign:  # no damper setting known: nothing says they repeat
            continue
        mean = float(group["steady_amplitude_m_s2"].mean())
        if not mean > 0:
            continue
        for i, row in group.iterrows():
            err = 100.0 * abs(row["steady_amplitude_m_s2"] - mean) / mean
            metrics.at[i, "repeat_error_pct"] = err
            rows.append(_error_row(row["run"], row["channel"], "repeat", measured=row[
                "steady_amplitude_m_s2"], compared=mean, error=err))  # fmt: skip
    return rows


def _error_row(run: str, channel: str, kind: str, **values: Any) -> dict[str, Any]:
    row: dict[str, Any] = dict.fromkeys(ERROR_COLUMNS, np.nan)
    row.update(run=run, channel=channel, kind=kind, interval=0)
    row.update(
        measured_m_s2=values.get("measured", np.nan),
        compared_m_s2=values.get("compared", np.nan),
        error_pct=values.get("error", np.nan),
        shift_s=values.get("shift", np.nan),
    )
    for key in ("interval", "start_s", "end_s", "cycles"):
        if key in values:
            row[key] = values[key]
    return row


def _model_errors(
    campaign: Campaign, layout: Layout, d: RunData, metrics: pd.DataFrame
) -> list[dict[str, Any]]:
    sim_path = layout.sim_run(campaign.id, d.run.id)
    frame = next((r["channel"] for r in d.rows if r["role"] == "frame"), None)
    table = next((r["channel"] for r in d.rows if r["role"] == "table"), None)
    if not sim_path.exists() or d.excitation_hz is None or frame is None:
        return []
    meta, fields = read_run_schema(sim_path)
    sim_fs = (meta.get("sample_rate_hz") or {}).get("actual")
    if sim_fs is None or not math.isclose(sim_fs, d.sample_rate_hz, rel_tol=1e-9):
        raise DataError(
            f"{sim_path}: sampled at {sim_fs} Hz, the measured run at {d.sample_rate_hz} Hz; "
            "re-run 'aptmd simulate'"
        )
    if frame not in fields:
        raise DataError(f"{sim_path}: no column {frame!r}; re-run 'aptmd simulate'")
    fs, f = d.sample_rate_hz, d.excitation_hz
    stream = CyclePeakStream(fs, f)
    sim_cols = [frame] + ([table] if table in fields else [])
    tail: dict[str, list[np.ndarray]] = {c: [] for c in sim_cols}
    seen = 0
    for block in iter_run_blocks(sim_path, sim_cols):
        stream.push(block[frame])
        lo = max(0, d.steady_start - seen)
        for c in sim_cols:
            if lo < block[c].size:
                tail[c].append(block[c][lo:])
        seen += block[frame].size
    meas_peaks = d.summaries[frame].cycle_peaks
    duration = min(seen, d.samples) / fs
    intervals = interval_errors(meas_peaks, stream.peaks(), fs, f, duration,
                                campaign.processing.error_windows)  # fmt: skip
    rows = [
        _error_row(
            d.run.id,
            frame,
            "interval",
            interval=e.index,
            start_s=e.start_s,
            end_s=e.end_s,
            cycles=e.cycles,
            measured=e.measured,
            compared=e.simulated,
            error=e.error_pct,
        )
        for e in intervals
    ]
    sim_steady = {c: np.concatenate(v) for c, v in tail.items()}
    meas_frame = d.steady[frame]
    m = min(meas_frame.size, sim_steady[frame].size)
    shift = 0.0
    if table in sim_steady:
        shift = phase_shift_s(d.steady[table][:m], sim_steady[table][:m], fs, f)
    aligned = shift_signal(sim_steady[frame][:m], shift, fs)
    margin = math.ceil(abs(shift) * fs) + 1
    core = slice(margin, m - margin)
    err_nrmse = 100.0 * nrmse(aligned[core], meas_frame[:m][core])
    a_meas = float(metrics.loc[_row(metrics, d.run.id, frame), "steady_amplitude_m_s2"].iloc[0])
    a_sim = steady_amplitude(sim_steady[frame][:m], fs, f)
    err_amp = 100.0 * abs(a_sim - a_meas) / a_meas
    rows.append(_error_row(d.run.id, frame, "steady_amplitude", measured=a_meas,
                           compared=a_sim, error=err_amp))  # fmt: skip
    rows.append(_error_row(d.run.id, frame, "steady_nrmse", error=err_nrmse, shift=shift))
    sel = _row(metrics, d.run.id, frame)
    metrics.loc[sel, "model_error_pct"] = err_amp
    metrics.loc[sel, "model_nrmse_pct"] = err_nrmse
    metrics.loc[sel, "model_error_max_interval_pct"] = max(e.error_pct for e in intervals)
    return rows


def _row(metrics: pd.DataFrame, run: str, channel: str) -> Any:
    return (metrics["run"] == run) & (metrics["channel"] == channel)


def _nan(value: float | None) -> float:
    return float("nan") if value is None else float(value)


def metrics_row(
    data: RunData,
    name: str,
    fields: dict[str, Any],
    results: dict[str, SteadyResult],
    table: str | None,
) -> dict[str, Any]:
    run, s, r = data.run, data.summaries[name], results[name]
    trans, phase, rel_std = float("nan"), float("nan"), float("nan")
    tfit = results[table].fit if table is not None else None
    if name != table and r.fit is not None and tfit is not None and tfit.amplitude > 0:
        tr = r.fit.phasor / tfit.phasor
        trans = float(abs(tr))
        if r.fit.amplitude > 0:  # a constant channel (a dead sensor) has no phase
            phase = float(np.degrees(np.angle(tr)))
            # white-noise standard uncertainty of the two sine fits, relative (= phase std, rad)
            rel_std = float(np.hypot(r.fit.amplitude_std / r.fit.amplitude,
                                     tfit.amplitude_std / tfit.amplitude))  # fmt: skip
    peaks_hz = _psd_peaks(s, data.spectrum_max_hz)
    return {
        "run": run.id,
        "channel": name,
        "role": fields.get("role", ""),
        "label": run.label,
        "pendulum": run.pendulum if run.has_damper_setting else "",  # foreign: not known
        "length_m": _nan(run.length_m),
        "policy": getattr(run, "policy", None) or "",  # a retuning policy in the loop
        "excitation_hz": _nan(run.excitation_hz),
        "excitation_hz_measured": _nan(data.excitation_hz),
        "activation_s": float(run.activation_s),
        "duration_s": data.samples / data.sample_rate_hz,
        "sample_rate_hz": data.sample_rate_hz,
        "peak_m_s2": s.peak,
        "peak_to_peak_m_s2": s.peak_to_peak,
        "rms_m_s2": s.rms,
        "crest_factor": s.crest_factor,
        "steady_peak_m_s2": r.steady_peak,
        "steady_amplitude_m_s2": r.steady_amplitude,
        "steady_rms_m_s2": r.steady_rms,
        "settling_time_s": s.settling_time_s,
        "settling_kind": "forced" if data.excitation_hz is not None else "free decay",
        "transmissibility": trans,
        "transmissibility_phase_deg": phase,
        "transmissibility_std": trans * rel_std,
        "transmissibility_phase_std_deg": float(np.degrees(rel_std)),
        "steady_fit_amplitude_m_s2": r.fit.amplitude if r.fit is not None else float("nan"),
        "dc_offset_m_s2": r.dc_offset if r.dc_removed else 0.0,
        "outliers": s.outliers,
        "outlier_fraction": s.outliers / max(s.samples, 1),
        "clipped_samples": s.clipped_samples,
        "psd_peak_1_hz": peaks_hz[0],
        "psd_peak_2_hz": peaks_hz[1],
        "reference": run.reference or "",
        **decay_columns(data, name, table),
    }


def _psd_peaks(s: ChannelSummary, max_hz: float) -> tuple[float, float]:
    """The two largest PSD peaks up to ``max_hz``; NaN where the spectrum has too few bins
    there (a short run at a high rate has bins tens of Hz wide)."""
    if s.psd.size < MIN_PSD_BINS:
        return float("nan"), float("nan")
    keep = (s.psd_hz > 2 * s.psd_hz[1]) & (s.psd_hz <= max_hz)
    if np.count_nonzero(keep) < 3:
        return float("nan"), float("nan")
    peaks, _ = spectral_peaks(s.psd_hz[keep], s.psd[keep], max_peaks=2)
    f = [*peaks, float("nan"), float("nan")]
    return float(f[0]), float(f[1])


def spectra_pieces(
    run_id: str, name: str, r: SteadyResult, s: ChannelSummary, max_hz: float
) -> list[tuple[Any, ...]]:
    """(run, channel, kind, unit, frequencies, values) pieces of the tidy spectra table."""
    out = []
    for kind, f, v, unit in (
        ("amplitude", r.spectrum_hz, r.spectrum, "m/s^2"),
        ("psd", s.psd_hz, s.psd, "(m/s^2)^2/Hz"),
    ):
        keep = f <= max_hz
        out.append((run_id, name, kind, unit, f[keep], v[keep]))
    return out
