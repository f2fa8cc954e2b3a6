"""The activation-time study in the report: the simulate stage's cases (one run-format file per
activation time under ``processed/<id>/studies/activation/``, ``activation_s`` in its metadata)
and its spectra table (``spectra.parquet``: activation_s, frequency_hz, amplitude_m_s2)."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.config_types import Study
from pipeline.errors import DataError
from pipeline.report import figures as fg
from pipeline.report import signals, study_figures
from pipeline.report.inputs import ReportInputs, read_signals
from pipeline.report.sections import FigureEntry, _rate_of, channel_name, render
from pipeline.report.spectra_view import _spectrum_max_hz
from pipeline.report.tables import number
from pipeline.store import read_table


@dataclass
class Case:
    index: int
    activation_s: float
    trace: fg.Trace
    spectrum: tuple[np.ndarray, np.ndarray]


def _activation_of(path: Path, meta: dict[str, Any]) -> float | None:
    for doc in (meta, meta.get("study"), meta.get("settings")):
        value = number(doc.get("activation_s")) if isinstance(doc, dict) else None
        if value is not None:
            return value
    match = re.search(r"t0-(\d+(?:p\d+)?)s", path.stem)
    return float(match.group(1).replace("p", ".")) if match else None


def _spectra_table(folder_files: list[Path]) -> dict[str, Any]:
    """Spectra tables by study prefix ("" for a single study, "0-", "1-"... otherwise)."""
    out = {}
    for path in folder_files:
        if path.name.endswith("spectra.parquet"):
            try:
                out[path.name[: -len("spectra.parquet")]] = read_table(path)
            except (DataError, OSError, ValueError):
                continue
    return out


def _case_spectrum(
    tables: dict[str, Any],
    path: Path,
    t0: float,
    values: np.ndarray,
    rate: float,
    f_max: float,
) -> tuple[np.ndarray, np.ndarray]:
    prefix = path.name.split("t0-")[0]
    df = tables.get(prefix)
    needed = {"activation_s", "frequency_hz", "amplitude_m_s2"}
    if df is not None and needed <= set(df.columns):
        part = df[np.isclose(df["activation_s"].to_numpy(), t0)]
        part = part[part["frequency_hz"] <= f_max]
        if len(part):
            return part["frequency_hz"].to_numpy(), part["amplitude_m_s2"].to_numpy()
    return signals.amplitude_spectrum(values, rate, f_max)


def read_cases(inputs: ReportInputs) -> list[Case]:
    frame = channel_name(inputs.campaign, "frame")
    tables = _spectra_table(inputs.study_files)
    f_max = _spectrum_max_hz(inputs.campaign)
    cases = []
    for path in inputs.study_files:
        if path.name.endswith("spectra.parquet") or frame is None:
            continue
        data = read_signals(path, [frame])
        if data is None or frame not in data.channels:
            continue
        t0 = _activation_of(path, data.meta)
        if t0 is None:
            continue
        index = int(number((data.meta.get("study") or {}).get("index")) or 0)
        values = data.channels[frame]
        rate = data.sample_rate_hz or _rate_of(data.time_s)
        label = f"t0 = {t0:g} s" + (" (never within the run)" if t0 >= data.time_s[-1] else "")
        trace = fg.Trace(label, data.time_s, values)
        spectrum = _case_spectrum(tables, path, t0, values, rate, f_max)
        cases.append(Case(index, t0, trace, spectrum))
    return sorted(cases, key=lambda c: (c.index, c.activation_s))


def study_entries(inputs: ReportInputs) -> list[FigureEntry]:
    """Per study: frame time histories for each activation time, then their spectra."""
    cases = read_cases(inputs)
    entries = []
    for index in sorted({c.index for c in cases}):
        group = [c for c in cases if c.index == index]
        listed = inputs.campaign.studies[index] if index < len(inputs.campaign.studies) else None
        study = listed if isinstance(listed, Study) else None  # the activation study written
        what = (
            f"l = {100 * study.length_m:g} cm at {study.excitation_hz:g} Hz, damper inactive (no "
            "pendulum mass) until t0, then released"
            if study
            else "damper released at t0"
        )
        suffix = f"-{index}" if index else ""
        hist = fg.styled(
            study_figures.activation_figure,
            [c.trace for c in group],
            [c.activation_s for c in group],
        )
        spec = fg.styled(
            study_figures.activation_spectra_figure,
            [(c.trace.label, *c.spectrum) for c in group],
            study.excitation_hz if study else None,
        )
        entries.append(
            render(
                f"study-th{suffix}",
                "Activation-time study: time histories",
                f"Simulated frame acceleration ({what}); dashed: the activation time t0.",
                hist,
            )
        )
        entries.append(
            render(
                f"study-spectra{suffix}",
                "Activation-time study: spectra",
                "Amplitude spectra of the simulated frame acceleration over each whole case, "
                "on a log scale (left) and around the excitation frequency (right): the damper "
                "that never acts leaves the single resonance peak at full height; the earlier it "
                "is released, the lower the peak, with the damper's modes beside it.",
                spec,
            )
        )
    return entries
