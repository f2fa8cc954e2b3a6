"""The report's figures, section by section. Signals are read one run at a time and reduced
(envelopes, spectra) before the next run is read, so memory stays bounded by one run.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pipeline.report import figures as fg
from pipeline.report import signals
from pipeline.report.inputs import ReportInputs, RunInputs, read_signals
from pipeline.report.tables import number

DETAIL_S = 1.0
TRANSIENT_MIN_S = 2.0
TRANSIENT_MAX_S = 10.0
OVERLAY_S = 1.0


@dataclass
class FigureEntry:
    key: str
    title: str
    caption: str
    svg: str = ""
    number: int = 0
    axis_labels: list[tuple[str, str]] = field(default_factory=list)


def plain(text: str) -> str:
    """Text for a matplotlib label: a literal '$' must not start mathtext."""
    return text.replace("$", r"\$")


def render(key: str, title: str, caption: str, fig: Any) -> FigureEntry:
    labels = [(ax.get_xlabel(), ax.get_ylabel()) for ax in fig.axes]
    return FigureEntry(key, title, caption, fg.figure_svg(fig, key), axis_labels=labels)


def channel_name(campaign: Any, role: str) -> str | None:
    channel = campaign.channel_for_role(role)
    return channel.name if channel else None


@dataclass
class RunReduction:
    """What the report keeps of one run's signals once they are read."""

    item: RunInputs
    time_history: FigureEntry | None = None
    overlay: FigureEntry | None = None
    spectrum: tuple[str, np.ndarray, np.ndarray] | None = None


def run_label(run: Any) -> str:
    """A short legend label: the run id and its damper setting."""
    if run.pendulum in ("absent", "locked"):
        return plain(f"{run.id} ({run.pendulum})")
    return plain(f"{run.id} ({100 * run.length_m:g} cm)" if run.length_m else run.id)


def _traces(campaign: Any, path: Any) -> tuple[Any, fg.Trace | None, fg.Trace | None]:
    table, frame = channel_name(campaign, "table"), channel_name(campaign, "frame")
    data = read_signals(path, [n for n in (table, frame) if n])
    if data is None:
        return None, None, None
    t = data.time_s
    tr_table = fg.Trace("table", t, data.channels[table]) if table in data.channels else None
    tr_frame = fg.Trace("frame", t, data.channels[frame]) if frame in data.channels else None
    return data, tr_table, tr_frame


def reduce_run(inputs: ReportInputs, item: RunInputs, settling_s: float | None) -> RunReduction:
    """Read one run (cleaned if processed, else raw) and its simulation; build its figures."""
    out = RunReduction(item)
    path = item.signal_path
    if path is None:
        return out
    data, table, frame = _traces(inputs.campaign, path)
    if data is None or (table is None and frame is None):
        return out
    run = item.run
    start_s, end_s = float(data.time_s[0]), float(data.time_s[-1])
    act = min(max(run.activation_s, start_s), end_s)
    span = min(max(TRANSIENT_MIN_S, 1.5 * (settling_s or 0.0)), TRANSIENT_MAX_S)
    fig = fg.styled(
        fg.time_history_figure,
        table,
        frame,
        activation_s=run.activation_s,
        settling_time_s=settling_s,
        transient_s=(max(act - 0.1 * span, start_s), min(act + span, end_s)),
        steady_s=(max(end_s - DETAIL_S, start_s), end_s),
    )
    kind = "cleaned" if path == item.clean_path else "raw (not yet cleaned)"
    caption = (
        f"Run {run.id} ({plain(run.label) or run.pendulum}): table (grey) and frame (blue) "
        f"acceleration, {kind} signal, as a min/max envelope over the whole run; dashed line: "
        f"activation at {run.activation_s:g} s"
        + (f"; shaded: the transient, {settling_s:.2f} s" if settling_s else "")
        + f". Middle: the first seconds after activation; right: the last {DETAIL_S:g} s."
    )
    out.time_history = render(f"th-{run.id}", f"Time histories, run {run.id}", caption, fig)
    rate = data.sample_rate_hz or (1.0 / float(np.median(np.diff(data.time_s))))
    if frame is not None:
        f, a = signals.amplitude_spectrum(frame.values, rate, _spectrum_max_hz(inputs.campaign))
        out.spectrum = (run_label(run), f, a)
        out.overlay = _overlay(inputs, item, frame, end_s)
    return out


def _spectrum_max_hz(campaign: Any) -> float:
    freqs = [r.excitation_hz for r in campaign.runs if r.excitation_hz]
    stand = campaign.stand
    frame_hz = np.sqrt(stand.frame_stiffness_n_per_m / stand.frame_mass_kg) / (2 * np.pi)
    return float(max([3.0 * max(freqs, default=0.0), 2.5 * frame_hz, 10.0]))


def _overlay(
    inputs: ReportInputs, item: RunInputs, measured: fg.Trace, end_s: float
) -> FigureEntry | None:
    if item.sim_meta is None:
        return None
    _, _, sim = _traces(inputs.campaign, item.sim_path)
    if sim is None:
        return None
    run = item.run
    start = max(run.activation_s, float(measured.time_s[0]))
    windows = [(start, start + OVERLAY_S), (max(end_s - OVERLAY_S, start), end_s)]
    fig = fg.styled(
        fg.overlay_figure,
        fg.Trace("measured", measured.time_s, measured.values),
        fg.Trace("model", sim.time_s, sim.values),
        windows,
    )
    caption = (
        f"Run {run.id}: measured (blue) and simulated (orange) frame acceleration, just after "
        f"the activation and at the end of the run."
    )
    return render(f"ov-{run.id}", f"Model against measurement, run {run.id}", caption, fig)


def _table_spectra(inputs: ReportInputs) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """The process stage's Welch PSD of the frame channel, per run in campaign order."""
    df, frame = inputs.spectra, channel_name(inputs.campaign, "frame")
    needed = {"run", "channel", "kind", "frequency_hz", "value"}
    if df is None or frame is None or not needed <= set(df.columns):
        return []
    df = df[(df["channel"] == frame) & (df["kind"] == "psd")]
    out = []
    for run in inputs.campaign.runs:
        part = df[df["run"] == run.id].sort_values("frequency_hz")
        f_hz = part["frequency_hz"].to_numpy()
        keep = (f_hz > 0) & (f_hz <= _spectrum_max_hz(inputs.campaign))
        if keep.any():
            f, v = f_hz[keep], part["value"].to_numpy()[keep]
            out.append((run_label(run), f, v))
    return out


def _peaks_text(campaign: Any, frames: dict[str, Any]) -> str:
    parts = []
    for run in campaign.runs:
        row = frames.get(run.id, {})
        peaks = [number(row.get(k)) for k in ("psd_peak_1_hz", "psd_peak_2_hz")]
        peaks = sorted(p for p in peaks if p is not None)
        if peaks:
            parts.append(f"{run.id} " + " and ".join(f"{p:.2f}" for p in peaks) + " Hz")
    split = any(" and " in p for p in parts)
    return f" Largest PSD peaks of the frame: {'; '.join(parts)}." if split else ""


def spectra_entry(
    inputs: ReportInputs,
    reductions: list[RunReduction],
    model_curves: list[Any],
    frames: dict[str, Any],
) -> FigureEntry | None:
    measured = _table_spectra(inputs)
    from_table = bool(measured)
    if not from_table:
        measured = [r.spectrum for r in reductions if r.spectrum is not None]
    if not measured and not model_curves:
        return None
    freqs = [r.item.run.excitation_hz for r in reductions if r.item.run.excitation_hz]
    excitation = freqs[0] if freqs and len(set(freqs)) == 1 else None
    ylabel = "PSD ((m/s²)²/Hz)" if from_table else "Amplitude (m/s²)"
    fig = fg.styled(fg.spectra_figure, measured, model_curves, excitation, ylabel)
    left = (
        "Welch power spectral density of the measured frame acceleration over each run"
        if from_table
        else "amplitude spectra of the measured frame acceleration over each whole run (Hann "
        "window)"
    )
    caption = (
        f"Left: {left}; the forced response sits at the excitation frequency (dotted), the "
        "transient and the noise show the system's modes. Right: the model's frame/table "
        "transmissibility for each configuration and for the design length: the free pendulum "
        "lowers and reshapes the reference's single resonance peak, splitting it in two when "
        "it is tuned and lightly damped." + _peaks_text(inputs.campaign, frames)
    )
    return render("spectra", "Spectra", caption, fig)


def _activation_of(path: Any, meta: dict[str, Any]) -> float | None:
    for doc in (meta, meta.get("settings") or {}, meta.get("study") or {}):
        value = number(doc.get("activation_s")) if isinstance(doc, dict) else None
        if value is not None:
            return value
    match = re.search(r"(\d+(?:[._p]\d+)?)", path.stem)
    return float(match.group(1).replace("p", ".").replace("_", ".")) if match else None


def study_entries(inputs: ReportInputs) -> list[FigureEntry]:
    """The activation-time study: time histories and spectra for each activation time."""
    frame = channel_name(inputs.campaign, "frame")
    cases, spectra = [], []
    for path in inputs.study_files:
        data = read_signals(path, [frame, "frame_accel_m_s2"] if frame else ["frame_accel_m_s2"])
        if data is None or not data.channels:
            continue
        values = data.channels.get(frame, data.channels.get("frame_accel_m_s2"))
        if values is None:
            continue
        t0 = _activation_of(path, data.meta)
        label = f"activation at {t0:g} s" if t0 is not None else plain(path.stem)
        cases.append((t0 if t0 is not None else np.inf, fg.Trace(label, data.time_s, values)))
        rate = data.sample_rate_hz or 1.0 / float(np.median(np.diff(data.time_s)))
        f, a = signals.amplitude_spectrum(values, rate, _spectrum_max_hz(inputs.campaign))
        spectra.append((t0 if t0 is not None else np.inf, (label, f, a)))
    if not cases:
        return []
    cases.sort(key=lambda c: c[0])
    spectra.sort(key=lambda c: c[0])
    hist = fg.styled(fg.activation_figure, [c[1] for c in cases])
    spec = fg.styled(fg.activation_spectra_figure, [s[1] for s in spectra])
    return [
        render(
            "study-th",
            "Activation-time study: time histories",
            "Simulated frame acceleration when the damper is activated at different times.",
            hist,
        ),
        render(
            "study-spectra",
            "Activation-time study: spectra",
            "Frame spectra for each activation time: one peak while the damper stays inactive, "
            "the split resonance once it acts.",
            spec,
        ),
    ]
