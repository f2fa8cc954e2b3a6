"""The process stage: raw runs -> cleaned signals, the metrics table, spectra, model errors.

A run is read (:class:`pipeline.stages.run_source.RunSource`) in two steps, by row groups when
it is long (memory stays bounded for hour-long runs). First its steady window (the last
``steady_window_s``, with the outlier filter's context): the measured excitation frequency, the
DC offsets, the steady amplitudes and the sine fits. Then the whole run, chunk by chunk, through
:class:`pipeline.signal.channel.ChannelStream`, which writes ``processed/<id>/clean/<run>.parquet``
as it goes (the steady window's samples are not cleaned twice). Campaign-level quantities
(reductions against the reference, repeat spread, model-vs-experiment error) come last. Metric
definitions: README, section "Metrics".
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.errors import StageError
from pipeline.signal._checks import InsufficientSignalError
from pipeline.signal.channel import ChannelStream, SteadyResult, steady_analysis
from pipeline.signal.cleaning import (
    CleaningSpec,
    halo_for,
    plan_cleaning,
    steady_probe,
    window_for,
)
from pipeline.signal.outliers import HampelResult
from pipeline.signal.spectra import excitation_frequency_hz
from pipeline.stages.process_tables import metrics_row, spectra_pieces, write_campaign_tables
from pipeline.stages.progress import Advance, Progress, run_progress
from pipeline.stages.recorded import MAX_DECAY_SAMPLES, free_decays, use_recorded_amplitudes
from pipeline.stages.run_data import (
    ProcessResult,
    RunData,
    read_run_data,
    spectrum_max_hz,
    write_run_data,
)
from pipeline.stages.run_source import RunSource, TooShort
from pipeline.store import TIME_COLUMN, RunWriter, read_raw_run, write_run
from pipeline.version import __version__

if TYPE_CHECKING:
    from pipeline.config import Campaign, Processing, Run
    from pipeline.layout import Layout

FLAGS_TO_WARN = 1e-3  # warn when a channel has more than this fraction of its samples flagged
MIN_FLAGS_TO_WARN = 20  # and at least this many: fewer flags are never a pattern


def process_campaign(
    campaign: Campaign, layout: Layout, progress: Progress | None = None
) -> ProcessResult:
    """Process every raw run of ``campaign`` and write the processed outputs: each run's clean
    step (:func:`clean_step`), then the campaign tables (:func:`tables_step`), as
    ``aptmd run`` does them.

    Raises
    ------
    StageError
        When no run of the campaign has a raw file.
    """
    runs = campaign.runs
    for i, run in enumerate(runs):
        if layout.raw_run(campaign.id, run.id).exists():
            clean_step(campaign, layout, run.id, run_progress(progress, run, i, len(runs)))
    if progress is not None:
        progress("", len(runs), len(runs))
    return tables_step(campaign, layout)


def clean_step(
    campaign: Campaign, layout: Layout, run_id: str, advance: Advance | None = None
) -> None:
    """Clean and measure one run: its cleaned signals and its summary files."""
    run = campaign.run(run_id)
    raw, clean = layout.raw_run(campaign.id, run.id), layout.clean_run(campaign.id, run.id)
    try:
        data = process_run(campaign, run, raw, clean, advance)
    except TooShort as short:
        data = unmeasured_run(run, raw, clean, str(short))
    write_run_data(layout, campaign.id, data)


def unmeasured_run(run: Run, raw: Path, clean_path: Path, reason: str) -> RunData:
    """A run too short to measure: its clean file holds the samples as recorded (no filter),
    marked not measured with ``reason``, and it has no metrics, only that warning."""
    recorded = read_raw_run(raw)
    t = recorded.time_s
    rate = (recorded.meta.get("sample_rate_hz") or {}).get("actual")
    fs = float(rate) if rate else (1.0 / float(np.median(np.diff(t))) if t.size > 1 else 1.0)
    meta = dict(recorded.meta)
    meta["processing"] = {"stage": "process", "aptmd_version": __version__, "measured": False,
                          "reason": reason, "cleaning": {}, "sample_rate_hz": fs}  # fmt: skip
    write_run(clean_path, t, recorded.channels, recorded.channel_meta, meta, replace=True)
    return RunData(run, fs, int(t.size), None, int(t.size), {}, [], {}, [], [reason])


def tables_step(campaign: Campaign, layout: Layout, run_id: None = None) -> ProcessResult:
    """The campaign tables from the summaries the runs' clean steps kept."""
    done: list[RunData] = []
    skipped: list[str] = []
    paths: list[Path] = []
    for run in campaign.runs:
        raw = layout.raw_run(campaign.id, run.id)
        data = read_run_data(layout, campaign, run) if raw.exists() else None
        if data is None:
            skipped.append(f"{run.id}: no raw file at {raw}; acquire or ingest it first")
            continue
        done.append(data)
        paths.append(layout.clean_run(campaign.id, run.id))
    if not done:
        raise StageError(
            f"campaign {campaign.id!r}: no raw runs under {layout.raw_dir(campaign.id)}; run "
            "'aptmd acquire' or 'aptmd ingest' first"
        )
    if not any(d.rows for d in done):
        why = "; ".join(
            f"{layout.raw_run(campaign.id, d.run.id)}: {'; '.join(d.warnings)}" for d in done
        )
        raise StageError(f"campaign {campaign.id!r}: no run could be measured ({why})")
    return write_campaign_tables(campaign, layout, done, paths, skipped)


def _steady_window(src: RunSource, steady_s: float, forced: bool, warnings: list[str]) -> int:
    """The first sample of the steady window; a free decay has no steady state to warn about."""
    n, fs = src.samples, src.sample_rate_hz
    steady_n = round(steady_s * fs)
    if steady_n >= n:
        steady_n = n
        if forced:
            warnings.append(
                f"steady window: steady_window_s = {steady_s:g} s is not shorter than the "
                f"{n / fs:.3g} s run; the whole run is used"
            )
    return int(n - steady_n)


def _plan_cleaning(
    src: RunSource, proc: Processing, window: int
) -> tuple[dict[str, CleaningSpec], dict[str, HampelResult]]:
    """Each channel's cleaning spec and cleaned steady window (exact thanks to the context)."""
    n, fs = src.samples, src.sample_rate_hz
    first = steady_probe(n, fs, proc.steady_window_s, window)
    start = n - min(n, round(proc.steady_window_s * fs))
    block = src.rows(first, n)
    specs, tails = {}, {}
    for name in src.names:
        coupling = src.fields[name].get("coupling")
        specs[name], tails[name] = plan_cleaning(proc, fs, n, block[name], start - first, coupling)
        if name in _length_channels(src):
            specs[name] = dataclasses.replace(
                specs[name], applied=False, reason=LENGTH_NOT_CLEANED, dc_removed=False,
                dc_offset=0.0, dc_rule="kept: a cable length",
            )  # fmt: skip
            raw = np.asarray(block[name][start - first :], dtype=float)
            tails[name] = HampelResult(raw, np.zeros(raw.size, dtype=bool))
    return specs, tails


LENGTH_NOT_CLEANED = (
    "a cable-length channel: a slow trace in m, not an accelerometer's; the Hampel filter's "
    "noise model does not fit it (a moving cable is not a gross error), so it is kept as recorded"
)


def _length_channels(src: RunSource) -> list[str]:
    """The channels of role length: cleaned and measured apart from the accelerations."""
    return [n for n in src.names if src.fields[n].get("role") == "length"]


def _measured_frequency(
    run: Run, table: str | None, steady: dict[str, Any], fs: float, warnings: list[str]
) -> float | None:
    if run.excitation_hz is None:
        return None
    if table is None:
        warnings.append(
            f"excitation frequency: no table channel; the nominal {run.excitation_hz:g} Hz is used"
        )
        return float(run.excitation_hz)
    nominal = float(run.excitation_hz)
    try:
        return excitation_frequency_hz(
            steady[table], fs, min_hz=0.6 * nominal, max_hz=min(1.5 * nominal, fs / 2)
        )
    except InsufficientSignalError as exc:
        warnings.append(f"{exc}; the nominal {nominal:g} Hz is used")
        return nominal


def process_run(
    campaign: Campaign, run: Run, raw: Path, clean_path: Path, advance: Advance | None = None
) -> RunData:
    """Clean and measure one run; write its cleaned signals to ``clean_path``.

    ``advance(done, total)``: samples streamed so far, called after each block."""
    proc = campaign.processing_for(run)
    src = RunSource(raw)
    warnings = list(src.warnings)
    if src.meta.get("status") == "partial":
        warnings.append("the raw run is partial (recording interrupted); metrics cover what exists")
    fs = src.sample_rate_hz
    end_s = (src.samples - 1) / fs
    measured_run = run  # its activation time counted from the first sample measured
    if src.first_row or src.start_s:  # a salvaged run's stretch, after a gap
        shifted = run.activation_s - src.start_s
        if not 0 <= shifted < end_s:
            warnings.append(
                f"activation_s = {run.activation_s:g} s is outside the measured stretch "
                f"(t = {src.start_s:.6g}-{src.start_s + end_s:.6g} s): no settling time or "
                "free decay is measured"
            )
            shifted = end_s  # at the stretch's end: nothing to settle
        measured_run = dataclasses.replace(run, activation_s=shifted)
    elif run.activation_s >= end_s:  # an ingested run shorter than its declared activation
        warnings.append(
            f"activation_s = {run.activation_s:g} s is at or after the run's end ({end_s:.6g} s): "
            "no settling time is measured; fix activation_s in the campaign file"
        )
    window, _ = window_for(proc, fs)
    start = _steady_window(src, proc.steady_window_s, run.excitation_hz is not None, warnings)
    specs, tails = _plan_cleaning(src, proc, window)
    lengths = _length_channels(src)
    measured = [n for n in src.names if n not in lengths]  # the acceleration metrics' channels
    for name, spec in specs.items():
        if name in lengths:
            continue  # the reason is in the clean file's cleaning metadata
        if not spec.applied:
            warnings.append(f"{name}: outlier removal not applied: {spec.reason}")
        if spec.dc_removed and src.fields[name].get("coupling") != "dc":
            warnings.append(f"{name}: {spec.dc_rule} (declare coupling = \"dc\" on its "
                            "[[acquisition.channels]] entry if it is)")  # fmt: skip
    steady = {name: res.cleaned for name, res in tails.items()}
    table = _role_channel(src, "table")
    f_exc = _measured_frequency(run, table, steady, fs, warnings)
    results: dict[str, SteadyResult] = {}
    for name in measured:
        remove = specs[name].dc_removed
        results[name] = steady_analysis(steady[name], fs, f_exc, remove_dc=remove)
        warnings.extend(f"{name}: {p}" for p in results[name].problems)
        if remove:
            steady[name] = steady[name] - results[name].dc_offset
    streams = _channel_streams(src, proc, measured_run, f_exc, results, specs, table)
    # the steady window is cleaned already: the filter stops where it starts
    halo = halo_for(window)
    split = start + halo if start > 2 * halo else src.samples
    _stream_to_clean(src, streams, clean_path, specs, window, split, tails, advance)
    summaries = {name: s.summary() for name, s in streams.items() if name in measured}
    use_recorded_amplitudes(src, specs, summaries, warnings)
    decays = (  # the clean file keeps the recorded times: the campaign's activation time
        free_decays(run, src, specs, clean_path, proc.settling_band, table, warnings)
        if measured_run is run or measured_run.activation_s < end_s
        else {}
    )
    for name, decay in decays.items():
        s = summaries[name]
        if not decay.is_decay or decay.band_in_noise:  # no decay, or a band within the noise
            s.settling_time_s = float("nan")
            s.problems = [p for p in s.problems if not p.startswith(("settling", "envelope"))]
            continue
        # the decay analysis's settling time is taken on the recorded samples, with the
        # resolution the metrics table states; the envelope stream's where it did not see all
        whole = src.samples <= MAX_DECAY_SAMPLES
        if np.isfinite(decay.settling_time_s) and (whole or np.isnan(s.settling_time_s)):
            s.settling_time_s = decay.settling_time_s
            s.problems = [p for p in s.problems if not p.startswith(("settling", "envelope"))]
        else:  # the envelope stream's settling time, from the activation
            decays[name] = dataclasses.replace(decay, settling_from_s=float(run.activation_s))
    flat: set[str] = set()
    for name, s in summaries.items():
        warnings.extend(f"{name}: {p}" for p in s.problems)
        flagged = s.outliers / max(src.samples, 1)
        if s.outliers >= MIN_FLAGS_TO_WARN and flagged > FLAGS_TO_WARN:
            warnings.append(
                f"{name}: {flagged:.2%} of the samples flagged as outliers, more than "
                f"{FLAGS_TO_WARN:.1%} (Gaussian noise at the channel's own level gives about one "
                "per record): spikes in bursts, dropouts or non-Gaussian noise? Look at the raw "
                "signal"
            )
        if s.clipped_runs and s.clipped_samples >= src.samples:  # at both extremes: flat
            flat.add(name)
            warnings.append(
                f"{name}: constant: every sample holds the same value (a dead or disconnected "
                "sensor?); its amplitudes are 0 and no phase is measured"
            )
        elif s.clipped_runs:
            warnings.append(
                f"{name}: clipped: {s.clipped_samples} samples in {s.clipped_runs} runs at the "
                "extreme values (sensor or ADC saturated); peaks there are underestimated"
            )
    max_hz = spectrum_max_hz(campaign, fs)
    data = RunData(run, fs, src.samples, f_exc, start, steady, [], summaries, [], warnings,
                   max_hz, decays)  # fmt: skip
    data.rows = [metrics_row(data, name, src.fields[name], results, table) for name in measured]
    for row in data.rows:
        if row["channel"] in flat:  # no motion: the fit's amplitude is rounding, not a phase
            row.update(transmissibility=0.0, transmissibility_std=float("nan"),
                       transmissibility_phase_deg=float("nan"),
                       transmissibility_phase_std_deg=float("nan"))  # fmt: skip
    data.spectra = [
        piece
        for name in measured
        for piece in spectra_pieces(run.id, name, results[name], summaries[name], max_hz)
    ]
    return data


def _channel_streams(
    src: RunSource,
    proc: Processing,
    run: Run,
    f_exc: float | None,
    results: dict[str, SteadyResult],
    specs: dict[str, CleaningSpec],
    table: str | None,
) -> dict[str, ChannelStream]:
    activation = min(src.samples - 1, round(run.activation_s * src.sample_rate_hz))
    streams = {
        name: ChannelStream(
            src.sample_rate_hz,
            specs[name],
            dc_offset=results[name].dc_offset if results[name].dc_removed else 0.0,
            frequency_hz=f_exc,
            steady_amplitude=results[name].steady_amplitude,
            band=proc.settling_band,
            start_index=activation,
            total_samples=src.samples,
            settling=name != table and run.activation_s < (src.samples - 1) / src.sample_rate_hz,
        )
        for name in results
    }
    for name in _length_channels(src):  # passed through to the clean file as recorded
        streams[name] = ChannelStream(src.sample_rate_hz, specs[name], settling=False,
                                      total_samples=src.samples)  # fmt: skip
    return {name: streams[name] for name in src.names}


def _role_channel(src: RunSource, role: str) -> str | None:
    return next((n for n in src.names if src.fields[n].get("role") == role), None)


def _stream_to_clean(
    src: RunSource,
    streams: dict[str, ChannelStream],
    path: Path,
    specs: dict[str, CleaningSpec],
    window: int,
    split: int,
    tails: dict[str, HampelResult],
    advance: Advance | None,
) -> None:
    """Stream the run through the channels' filters into the clean file. Rows from ``split``
    on only feed the clipping check: their cleaned values are ``tails`` (unless ``split`` is
    the end of the run)."""
    import pyarrow as pa

    meta = dict(src.meta)
    meta["processing"] = {
        "stage": "process",
        "aptmd_version": __version__,
        "outlier_window_samples": window,
        "mad": "exact per-window MAD about the window median; ends mirrored",
        "cleaning": {n: specs[n].as_metadata() for n in sorted(specs)},
        "dc_offset_removed_m_s2": {n: specs[n].dc_offset for n in sorted(specs)},
        "sample_rate_hz": src.sample_rate_hz,
    }
    extra = {f"{n}_outlier": pa.bool_() for n in src.names}
    use_tails = split < src.samples
    pending_t: list[np.ndarray] = []
    seen = 0
    with RunWriter(path, src.names, src.fields, meta, replace=True, extra_columns=extra) as w:
        for block in src.blocks():
            size = block[TIME_COLUMN].size
            cut = max(0, min(size, split - seen))
            pending_t.append(block[TIME_COLUMN])
            outs = {n: streams[n].push(block[n][:cut]) for n in src.names}
            for n in src.names:
                if cut < size:
                    streams[n].push_raw_only(block[n][cut:])
            _write_block(w, pending_t, outs)
            seen += size
            if advance is not None:
                advance(seen, src.samples)
        last = {n: streams[n].finish(tails[n] if use_tails else None) for n in src.names}
        _write_block(w, pending_t, last)


def _write_block(writer: RunWriter, pending_t: list[np.ndarray], outs: dict[str, Any]) -> None:
    k = next(iter(outs.values())).cleaned.size
    if k == 0:
        return
    t = np.concatenate(pending_t)
    pending_t[:] = [t[k:]]
    cols: dict[str, np.ndarray] = {TIME_COLUMN: t[:k]}
    for name, res in outs.items():
        cols[name] = res.cleaned
    for name, res in outs.items():
        cols[f"{name}_outlier"] = res.outlier
    writer.write(cols)
