"""The report's "Adaptive retuning" section, from the adaptive study's tables.

Reads ``processed/<id>/studies/adaptive/`` (:mod:`pipeline.stages.adaptive`) and builds, per
adaptive study: the length trace (commanded and actual) over the identified and true
frequency, the frame response of each policy against the best fixed length on shared axes,
the steady amplitude per interval, the per-policy table, the robustness distribution and its
table, and one summary sentence: by how much the best identification controller beats the
best fixed length on the steady amplitude after the change (or that it does not).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.integrity import META_KEY
from pipeline.report import figures as fg
from pipeline.report import signals
from pipeline.report.sections import FigureEntry, render
from pipeline.report.tables import Cell, Table, num_cell, text_cell
from pipeline.store import read_table

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

    from pipeline.config import Campaign
    from pipeline.layout import Layout

CONTROLLERS = ("peak-picking", "zero-crossing")
ENVELOPE_S = 0.5  # envelope bins at least this long: a few periods of the response
MOVING = ("oracle", *CONTROLLERS)
LABELS = {
    "none": "no damper", "nominal": "nominal (Den Hartog)", "best-fixed": "best fixed",
    "oracle": "oracle", "peak-picking": "peak picking", "zero-crossing": "zero crossing",
}  # fmt: skip


@dataclass
class AdaptiveView:
    """One adaptive study's part of the report."""

    description: str
    items: list[Any] = field(default_factory=list)  # FigureEntry and Table, in order
    summary: str = ""


def _label(name: str) -> str:
    return LABELS.get(name, name)


def _read(folder: Path, prefix: str) -> dict[str, Any] | None:
    import pyarrow.parquet as pq

    metrics = folder / f"{prefix}metrics.parquet"
    if not metrics.exists():
        return None
    data: dict[str, Any] = {"metrics": read_table(metrics), "series": {}}
    for name in ("intervals", "search", "robustness"):
        path = folder / f"{prefix}{name}.parquet"
        data[name] = read_table(path) if path.exists() else None
    for policy in data["metrics"]["policy"]:
        path = folder / f"{prefix}policy-{policy}.parquet"
        if path.exists():
            data["series"][policy] = read_table(path)
    raw = pq.read_schema(metrics).metadata or {}
    data["meta"] = json.loads(raw.get(META_KEY, b"{}"))
    return data


def _describe(meta: dict[str, Any]) -> str:
    s = meta.get("scenario", {})
    study = meta.get("study", {})
    excitation = {
        "follow": "a sine that follows the frame's current natural frequency",
        "sweep": f"a sweep from {s.get('start_hz'):g} to {s.get('end_hz'):g} Hz",
        "step": f"a sine stepping from {s.get('start_hz'):g} to {s.get('end_hz'):g} Hz",
        "sine": f"a sine at {s.get('start_hz'):g} Hz",
        "random": f"band-limited random excitation ({s.get('low_hz'):g}-{s.get('high_hz'):g} Hz)",
    }.get(s.get("excitation"), "the configured excitation")
    change = s.get("stiffness_change", 0.0)
    drift = (
        f"frame stiffness {100 * change:+g} % ({s.get('drift')} from {s.get('change_s'):g} s "
        f"over {s.get('change_duration_s'):g} s)"
        if change
        else "frame stiffness constant"
    )
    a = meta.get("actuator", {})
    return (
        f"Simulated {study.get('duration_s'):g} s at {_rate(study)}: "
        f"{drift}, table driven by {excitation} ({s.get('amplitude_m_s2'):g} m/s²). Actuator: "
        f"{100 * a.get('min_length_m', 0):g}-{100 * a.get('max_length_m', 0):g} cm, at most "
        f"{1000 * a.get('max_rate_m_s', 0):g} mm/s and {1000 * a.get('max_accel_m_s2', 0):g} "
        f"mm/s², dead band {1000 * a.get('dead_band_m', 0):g} mm, lag {a.get('lag_s'):g} s. "
        f"Controllers update every {study.get('update_s'):g} s from the last "
        f"{study.get('window_s'):g} s of frame acceleration (sensor noise "
        f"{study.get('noise_rms_m_per_s2'):g} m/s² RMS); best fixed length "
        f"{100 * meta.get('best_fixed_m', math.nan):.3f} cm (searched on the "
        f"{study.get('objective')})."
    )


def _rate(study: dict[str, Any]) -> str:
    rate = study.get("sample_rate_hz")
    return f"{rate:g} Hz" if rate else "the campaign's sample rate"


def _length_figure(series: dict[str, Any]) -> Any:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(fg.WIDTH_IN, 4.2))
    top, bottom = fig.subplots(2, 1, sharex=True)
    fg.fit_margins(fig, 2, 1, top_in=0.45)
    for i, name in enumerate(n for n in ("best-fixed", *MOVING) if n in series):
        df = series[name]
        t = df["time_s"].to_numpy()
        colour = fg.PALETTE[i % len(fg.PALETTE)]
        top.plot(t, 100 * df["length_m"].to_numpy(), color=colour, label=f"{_label(name)}")
        if name in MOVING:
            top.plot(t, 100 * df["commanded_length_m"].to_numpy(), color=colour,
                     linestyle=":", linewidth=0.8)  # fmt: skip
        if name in CONTROLLERS:
            bottom.plot(t, df["identified_hz"].to_numpy(), color=colour, label=f"{_label(name)}")
    any_df = next(iter(series.values()))
    t = any_df["time_s"].to_numpy()
    bottom.plot(t, any_df["frame_hz"].to_numpy(), color="black", label="true frame frequency")
    excitation = any_df["excitation_hz"].to_numpy()
    if np.any(np.isfinite(excitation)):
        bottom.plot(t, excitation, color="black", linestyle="--", linewidth=0.8,
                    label="excitation")  # fmt: skip
    top.set_ylabel("Cable length (cm)")
    bottom.set_ylabel("Frequency (Hz)")
    bottom.set_xlabel(fg.TIME)
    handles, labels = top.get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper center", ncols=4, frameon=False)
    fg._legend(bottom, loc="lower left", ncols=2)
    return fig


def _response_figure(series: dict[str, Any]) -> Any:
    from matplotlib.figure import Figure

    names = [n for n in series if n not in ("none", "best-fixed")]
    fig = Figure(figsize=(fg.WIDTH_IN, 0.75 + 0.9 * len(names)))
    axes = fig.subplots(len(names), 1, sharex=True, sharey=True, squeeze=False)[:, 0]
    fg.fit_margins(fig, len(names), 1, top_in=0.2)
    best = series.get("best-fixed")
    t_any = next(iter(series.values()))["time_s"].to_numpy()
    bins = max(20, min(fg.BAND_BINS, int((t_any[-1] - t_any[0]) / ENVELOPE_S)))
    for i, (ax, name) in enumerate(zip(axes, names, strict=True)):
        df = series[name]
        t = df["time_s"].to_numpy()
        if best is not None:
            ax.fill_between(*signals.envelope(best["time_s"].to_numpy(),
                                              best["frame_m_s2"].to_numpy(), bins),
                            color=fg.TABLE_COLOUR, alpha=0.45, linewidth=0)  # fmt: skip
        band = signals.envelope(t, df["frame_m_s2"].to_numpy(), bins)
        ax.plot(band[0], band[2], color=fg.PALETTE[(i + 1) % len(fg.PALETTE)], linewidth=0.8)
        ax.plot(band[0], band[1], color=fg.PALETTE[(i + 1) % len(fg.PALETTE)], linewidth=0.8)
        ax.set_title(f"{_label(name)} (lines) against the best fixed length (grey)", loc="left",
                     fontsize=8)  # fmt: skip
        ax.set_ylabel("a (m/s²)")
    axes[-1].set_xlabel(fg.TIME)
    return fig


def _interval_figure(intervals: pd.DataFrame) -> Figure:
    fig, (ax,) = fg.new_figure(2.6)
    for i, (name, group) in enumerate(intervals.groupby("policy", sort=False)):
        if name == "none":
            continue
        mid = 0.5 * (group["start_s"] + group["end_s"])
        ax.plot(mid, group["amplitude_m_s2"], marker="o", markersize=3,
                color=fg.PALETTE[i % len(fg.PALETTE)], label=_label(name),
                linestyle=fg.LINESTYLES[i % 4])  # fmt: skip
    ax.set(xlabel=fg.TIME, ylabel="Amplitude √2·RMS (m/s²)")
    fg._legend(ax, ncols=3)
    return fig


def _robustness_figure(robustness: pd.DataFrame) -> Figure:
    fig, (left, right) = fg.new_figure(3.0, 2, bottom_in=0.95)
    names = [n for n in robustness["policy"].unique() if n != "none"]
    for i, name in enumerate(names):
        group = robustness[robustness["policy"] == name]
        x = np.full(len(group), i) + np.linspace(-0.15, 0.15, len(group))
        colour = fg.PALETTE[i % len(fg.PALETTE)]
        left.plot(x, group["steady_m_s2"], "o", color=colour, markersize=3)
        left.plot([i - 0.25, i + 0.25], [group["steady_m_s2"].median()] * 2, color=colour)
        right.plot(x, group["vs_best_fixed_pct"], "o", color=colour, markersize=3)
        right.plot([i - 0.25, i + 0.25], [group["vs_best_fixed_pct"].median()] * 2, color=colour)
    for ax in (left, right):
        ax.set_xticks(range(len(names)), [_label(n).replace(" (Den Hartog)", "") for n in names],
                      rotation=30, fontsize=7)  # fmt: skip
        ax.set_xlabel("Policy")
    right.axhline(0.0, color="black", linewidth=0.6)
    left.set_ylabel("Steady amplitude (m/s²)")
    right.set_ylabel("Lower than best fixed (%)")
    return fig


def _metrics_table(metrics: pd.DataFrame, key: str) -> Table:
    columns = ["Policy", "Peak (m/s²)", "RMS (m/s²)", "Steady (m/s²)", "vs none (%)",
               "vs best fixed (%)", "vs oracle (%)", "Retune (s)", "Travel (mm)",
               "Peak speed (mm/s)", "Final length (cm)"]  # fmt: skip
    rows = []
    for row in metrics.to_dict("records"):
        rows.append([
            text_cell(_label(row["policy"])), num_cell(row["peak_m_s2"]),
            num_cell(row["rms_m_s2"]), num_cell(row["steady_m_s2"], 3),
            num_cell(row["vs_none_pct"], 1), num_cell(row["vs_best_fixed_pct"], 2),
            num_cell(row["vs_oracle_pct"], 2), num_cell(row["retune_s"], 1),
            num_cell(row["cable_travel_m"], 2, 1000),
            num_cell(row["peak_cable_speed_m_s"], 2, 1000),
            num_cell(row["final_length_m"], 3, 100),
        ])  # fmt: skip
    note = ("Steady: √2·RMS over the final window. vs X: how much lower the steady amplitude is "
            "than X's (negative: higher). Retune: time after the change begins until the cable "
            "stays within the tolerance of the oracle's length.")  # fmt: skip
    return Table(key, "Adaptive retuning: each policy", columns, rows, note)


def _robustness_table(robustness: pd.DataFrame, key: str) -> Table:
    columns = ["Policy", "Samples", "Steady median (m/s²)", "vs best fixed: min (%)",
               "median (%)", "max (%)", "vs none median (%)"]  # fmt: skip
    rows = []
    for name, group in robustness.groupby("policy", sort=False):
        better = group["vs_best_fixed_pct"]
        rows.append([
            text_cell(_label(name)), Cell(str(len(group)), float(len(group)), numeric=True),
            num_cell(group["steady_m_s2"].median(), 3), num_cell(better.min(), 2),
            num_cell(better.median(), 2), num_cell(better.max(), 2),
            num_cell(group["vs_none_pct"].median(), 1),
        ])  # fmt: skip
    return Table(key, "Adaptive retuning: robustness over the stand sample", columns, rows)


def summary_sentence(metrics: pd.DataFrame, meta: dict[str, Any]) -> str:
    """By how much the best identification controller beats the best fixed length."""
    rows = metrics.set_index("policy")
    controllers = [n for n in CONTROLLERS if n in rows.index]
    if not controllers or "best-fixed" not in rows.index:
        return ""
    best = max(controllers, key=lambda n: rows.loc[n, "vs_best_fixed_pct"])
    margin = float(rows.loc[best, "vs_best_fixed_pct"])
    steady, fixed = rows.loc[best, "steady_m_s2"], rows.loc["best-fixed", "steady_m_s2"]
    oracle = rows.loc["oracle", "vs_best_fixed_pct"] if "oracle" in rows.index else math.nan
    verdict = "beats" if margin > 0 else "does not beat"
    text = (
        f"Adaptive retuning ({_short(meta)}): the best controller, {_label(best)}, {verdict} the "
        f"best fixed length ({100 * meta.get('best_fixed_m', math.nan):.2f} cm) on the steady "
        f"amplitude at the end: {steady:.3f} against {fixed:.3f} m/s², "
        f"{abs(margin):.1f} % {'lower' if margin > 0 else 'higher'}"
    )
    if math.isfinite(oracle):
        text += f" (the oracle: {oracle:.1f} % lower)"
    return text + "."


def _short(meta: dict[str, Any]) -> str:
    s = meta.get("scenario", {})
    change = s.get("stiffness_change", 0.0)
    names = {"follow": "excitation following resonance", "sweep": "sweep",
             "step": "frequency step", "sine": "sine", "random": "random excitation"}  # fmt: skip
    what = names.get(s.get("excitation"), "scenario")
    return f"stiffness {100 * change:+g} %, {what}" if change else what


def adaptive_views(campaign: Campaign, layout: Layout) -> list[AdaptiveView]:
    """One view per adaptive study with results; [] when there are none."""
    indices = [i for i, s in enumerate(campaign.studies) if s.kind == "adaptive"]
    folder = layout.study_dir(campaign.id, "adaptive")
    views = []
    for i in indices:
        prefix = f"{i}-" if len(indices) > 1 else ""
        data = _read(folder, prefix)
        if data is None:
            continue
        meta, series, suffix = data["meta"], data["series"], f"-{i}" if prefix else ""
        view = AdaptiveView(_describe(meta))
        items: list[FigureEntry | Table] = []
        items.append(render(
            f"adaptive-length{suffix}", "Adaptive retuning: cable length and frequency",
            "Top: the cable length each policy produced (solid) and the length it commanded "
            "(dotted). Bottom: the frequency each controller identified against the frame's true "
            "natural frequency (black) and the excitation (dashed).",
            fg.styled(_length_figure, series),
        ))  # fmt: skip
        items.append(render(
            f"adaptive-response{suffix}", "Adaptive retuning: frame response",
            "Frame acceleration (envelope) of each policy, on shared axes, over that of the best "
            "fixed length (grey); without a damper the frame reaches the amplitude in the table. "
            "Differences of a few per cent are read in the amplitude per interval and the table.",
            fg.styled(_response_figure, series),
        ))  # fmt: skip
        if data["intervals"] is not None:
            items.append(render(
                f"adaptive-intervals{suffix}", "Adaptive retuning: amplitude per interval",
                "Steady amplitude √2·RMS of the frame acceleration over each interval of the run.",
                fg.styled(_interval_figure, data["intervals"]),
            ))  # fmt: skip
        items.append(_metrics_table(data["metrics"], f"adaptive{suffix}"))
        robustness = data["robustness"]
        if robustness is not None and len(robustness):
            items.append(render(
                f"adaptive-robustness{suffix}", "Adaptive retuning: robustness",
                "Each dot one stand drawn around [stand] (stiffness and pendulum damping within "
                "the study's spreads), the bar the median; the controllers and fixed lengths keep "
                "the design of [stand], the oracle knows the drawn stand.",
                fg.styled(_robustness_figure, robustness),
            ))  # fmt: skip
            items.append(_robustness_table(robustness, f"adaptive-robustness{suffix}"))
        view.items = items
        view.summary = summary_sentence(data["metrics"], meta)
        views.append(view)
    return views


def adaptive_section(campaign: Campaign, layout: Layout, missing: list[str]) -> list[AdaptiveView]:
    """The section's views; a failure or absent results become statements in ``missing``."""
    if not any(s.kind == "adaptive" for s in campaign.studies):
        return []
    try:
        views = adaptive_views(campaign, layout)
    except MemoryError:  # no fault of the section: the report is not written with a hole
        raise
    except Exception as exc:  # one part of the report failing: stated, the rest goes on
        missing.append(
            f"The adaptive-retuning section could not be made ({type(exc).__name__}: {exc})."
        )
        return []
    if not views:
        missing.append(f"No adaptive-retuning results yet (run `aptmd simulate {campaign.id}`).")
    return views
