"""The report's spectra figure: the process stage's Welch PSD of each run's frame, to where the
figure's peaks, excitations and modes call for, beside the model's transmissibility."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.report import figures as fg
from pipeline.report.inputs import ReportInputs
from pipeline.report.sections import (
    FigureEntry,
    campaign_origin,
    channel_name,
    render,
    run_label,
)
from pipeline.report.tables import frame_rows, number
from pipeline.stages.run_data import SPECTRUM_DEFAULT_MAX_HZ

if TYPE_CHECKING:
    from pipeline.config import Campaign


def _spectrum_max_hz(campaign: Campaign, peaks_hz: list[float] | None = None) -> float:
    """Where the spectra figures end: past the excitations, the stand's frame frequency and
    the measured frames' spectral peaks and natural frequencies (``peaks_hz``), at least 10 Hz."""
    freqs = [r.excitation_hz for r in campaign.runs if r.excitation_hz]
    stand = campaign.stand
    frame_hz = 0.0
    if stand is not None:
        frame_hz = np.sqrt(stand.frame_stiffness_n_per_m / stand.frame_mass_kg) / (2 * np.pi)
    peak_hz = max(peaks_hz or [], default=0.0)
    return float(max([3.0 * max(freqs, default=0.0), 2.5 * frame_hz, 1.5 * peak_hz, 10.0]))


def _measured_peaks_hz(inputs: ReportInputs) -> list[float]:
    """The frames' spectral peaks and natural frequencies in the metrics table."""
    columns = ("psd_peak_1_hz", "psd_peak_2_hz", "natural_frequency_hz")
    rows = frame_rows(inputs.metrics, inputs.campaign).values()
    values = (number(row.get(c)) for row in rows for c in columns)
    return [v for v in values if v is not None]


def table_spectra(inputs: ReportInputs) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """The process stage's Welch PSD of the frame channel, per run in campaign order."""
    df, frame = inputs.spectra, channel_name(inputs.campaign, "frame")
    needed = {"run", "channel", "kind", "frequency_hz", "value"}
    if df is None or frame is None or not needed <= set(df.columns):
        return []
    df = df[(df["channel"] == frame) & (df["kind"] == "psd")]
    out = []
    f_max = _spectrum_max_hz(inputs.campaign, _measured_peaks_hz(inputs))
    for run in inputs.campaign.runs:
        part = df[df["run"] == run.id].sort_values("frequency_hz")
        f_hz = part["frequency_hz"].to_numpy()
        keep = (f_hz > 0) & (f_hz <= f_max)
        if keep.any():
            f, v = f_hz[keep], part["value"].to_numpy()[keep]
            out.append((run_label(run), f, v))
    return out


def _peaks_text(campaign: Campaign, frames: dict[str, Any]) -> str:
    parts = []
    for run in campaign.runs:
        row = frames.get(run.id, {})
        found = [number(row.get(k)) for k in ("psd_peak_1_hz", "psd_peak_2_hz")]
        peaks = sorted(p for p in found if p is not None)
        if peaks:
            parts.append(f"{run.id} " + " and ".join(f"{p:.2f}" for p in peaks) + " Hz")
    split = any(" and " in p for p in parts)
    given = campaign.processing.spectrum_max_hz
    band = f"up to {given or SPECTRUM_DEFAULT_MAX_HZ:g} Hz, or a lower Nyquist frequency"
    return f" Largest PSD peaks of the frame ({band}): {'; '.join(parts)}." if split else ""


def spectra_entry(
    inputs: ReportInputs, model_curves: list[Any], frames: dict[str, Any]
) -> FigureEntry | None:
    measured = table_spectra(inputs)
    if not measured and not model_curves:
        return None
    freqs = [r.excitation_hz for r in inputs.campaign.runs if r.excitation_hz]
    excitation = freqs[0] if freqs and len(set(freqs)) == 1 else None
    origin = campaign_origin(inputs)
    fig = fg.styled(
        fg.spectra_figure, measured, model_curves, excitation, "PSD ((m/s²)²/Hz)", origin
    )
    side = "Left: " if model_curves else ""
    of = "recorded by the virtual stand" if origin == "virtual stand" else origin
    caption = f"{side}Welch power spectral density of the frame acceleration ({of}) over each run"
    if measured and excitation is not None:
        caption += (
            "; the forced response sits at the excitation frequency (dotted), the transient "
            "and the noise show the system's modes."
        )
    elif measured and any(
        str(row.get("response_kind") or "") == "ambient" for row in frames.values()
    ):
        caption += (
            "; in an ambient or random response (no decay in the record) its peaks are the "
            "frame's modes or lines of whatever drives it, which the record cannot tell apart."
        )
    elif measured:
        caption += (
            "; after a release or an impact its peaks are the natural frequencies the event "
            "set ringing: the frame's modes, or those of anything else the sensor moves with."
        )
    else:
        caption = "No run spectra yet."
    if model_curves:
        caption += (
            " Right: the model's frame/table transmissibility for each configuration and for "
            "the design length: the free pendulum lowers and reshapes the reference's single "
            "resonance peak, splitting it in two when it is tuned and lightly damped."
        )
    return render("spectra", "Spectra", caption + _peaks_text(inputs.campaign, frames), fig)
