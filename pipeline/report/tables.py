"""The report's tables and headline statements, built from the metrics and error tables.

A cell keeps the number it shows (``value``) beside its text, so the HTML can carry the exact
value (``data-value``) and tests can compare it with the metrics table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

DASH = "–"


@dataclass(frozen=True)
class Cell:
    text: str
    value: float | None = None
    numeric: bool = False
    css: str = ""


@dataclass
class Table:
    key: str
    title: str
    columns: list[str]
    rows: list[list[Cell]]
    note: str = ""
    number: int = 0
    extra: dict[str, Any] = field(default_factory=dict)


def number(value: Any) -> float | None:
    """A finite float, or None for missing, NaN, NA and non-numbers."""
    if value is None or isinstance(value, bool | str):
        return None
    try:
        out = float(value)
    except (TypeError, ValueError):
        return None
    return out if math.isfinite(out) else None


def fmt(value: Any, digits: int = 2, scale: float = 1.0) -> str:
    """Fixed-point text with ``digits`` decimals (after ``scale``), or a dash."""
    x = number(value)
    return DASH if x is None else f"{x * scale:.{digits}f}"


def num_cell(value: Any, digits: int = 2, scale: float = 1.0) -> Cell:
    x = number(value)
    return Cell(fmt(x, digits, scale), x, numeric=True)


def text_cell(text: Any) -> Cell:
    return Cell(DASH if text is None or text == "" else str(text))


def frame_rows(metrics: Any, campaign: Any) -> dict[str, dict[str, Any]]:
    """The metrics table's frame-channel row of each run, as plain dicts keyed by run id."""
    if metrics is None or "run" not in metrics.columns:
        return {}
    if "role" in metrics.columns:
        rows = metrics[metrics["role"] == "frame"]
    else:
        frame = campaign.channel_for_role("frame")
        rows = metrics[metrics["channel"] == (frame.name if frame else "frame")]
    return {str(r["run"]): r for r in rows.to_dict("records")}


def table_rows(metrics: Any) -> dict[str, dict[str, Any]]:
    """The metrics table's table-channel row of each run (the excitation)."""
    if metrics is None or "role" not in metrics.columns or "run" not in metrics.columns:
        return {}
    rows = metrics[metrics["role"] == "table"]
    return {str(r["run"]): r for r in rows.to_dict("records")}


def _measured_hz(frame: dict[str, Any], table: dict[str, Any]) -> float | None:
    return number(table.get("excitation_hz_measured")) or number(
        frame.get("excitation_hz_measured")
    )


def _length_text(run: Any) -> Cell:
    if run.pendulum in ("absent", "locked"):
        return Cell(f"{run.pendulum}")
    return num_cell(run.length_m, 1, 100.0)


HEADLINE_COLUMNS = [
    "Run",
    "Setting",
    "Length (cm)",
    "Excitation, nominal (Hz)",
    "Excitation, measured (Hz)",
    "Peak frame accel. (m/s²)",
    "Steady frame amplitude (m/s²)",
    "Peak reduction (%)",
    "Steady reduction (%)",
    "Transient time (s)",
    "Model error (%)",
]


def headline_table(campaign: Any, metrics: Any) -> Table:
    """One row per run: the setting and the frame's metrics against the reference."""
    frames, tables = frame_rows(metrics, campaign), table_rows(metrics)
    rows = []
    for run in campaign.runs:
        f, t = frames.get(run.id, {}), tables.get(run.id, {})
        rows.append(
            [
                text_cell(run.id),
                text_cell(run.label or run.pendulum),
                _length_text(run),
                num_cell(run.excitation_hz, 2),
                num_cell(_measured_hz(f, t), 3),
                num_cell(f.get("peak_m_s2"), 2),
                num_cell(f.get("steady_amplitude_m_s2"), 2),
                num_cell(f.get("reduction_peak_pct"), 1),
                num_cell(f.get("reduction_steady_pct"), 1),
                num_cell(f.get("settling_time_s"), 2),
                num_cell(f.get("model_error_pct"), 1),
            ]
        )
    note = (
        "Frame channel. Reductions are 1 − metric(run) / metric(reference) for the peak and the "
        "steady amplitude (median per-cycle peak in the steady window); the transient time runs "
        "from the activation to the last exit of the settling band; the model error is the "
        "frame-amplitude error of the simulated matching case. A dash: not measured or not "
        "applicable."
    )
    return Table(
        "headline", "Runs and their frame-acceleration metrics", HEADLINE_COLUMNS, rows, note
    )


def best_lengths(campaign: Any, metrics: Any) -> list[dict[str, Any]]:
    """Per nominal excitation frequency, the damper run with the largest steady reduction."""
    frames = frame_rows(metrics, campaign)
    best: dict[float | None, dict[str, Any]] = {}
    for run in campaign.runs:
        row = frames.get(run.id)
        if row is None or run.length_m is None or run.pendulum != "free":
            continue
        key = "reduction_steady_pct"
        reduction = number(row.get(key))
        if reduction is None:
            key = "reduction_peak_pct"
            reduction = number(row.get(key))
        if reduction is None:
            continue
        current = best.get(run.excitation_hz)
        if current is None or reduction > current["reduction_pct"]:
            best[run.excitation_hz] = {
                "run": run,
                "row": row,
                "reduction_pct": reduction,
                "basis": "steady amplitude" if key == "reduction_steady_pct" else "peak",
            }
    return [best[k] for k in sorted(best, key=lambda k: (k is None, k or 0.0))]


def transient_summary(campaign: Any, metrics: Any) -> dict[str, Any] | None:
    """The longest transient (settling) time among the damper runs."""
    frames = frame_rows(metrics, campaign)
    times = [
        (number(frames[r.id].get("settling_time_s")), r)
        for r in campaign.runs
        if r.id in frames and r.pendulum == "free"
    ]
    times = [(t, r) for t, r in times if t is not None]
    if not times:
        return None
    worst = max(times, key=lambda item: item[0])
    refs = [
        number(frames[r.id].get("settling_time_s"))
        for r in campaign.runs
        if r.id in frames and r.pendulum in ("absent", "locked")
    ]
    refs = [t for t in refs if t is not None]
    return {
        "max_s": worst[0],
        "run": worst[1],
        "count": len(times),
        "reference_s": max(refs) if refs else None,
    }


def model_error_summary(campaign: Any, metrics: Any) -> dict[str, Any] | None:
    frames = frame_rows(metrics, campaign)
    errors = [number(r.get("model_error_pct")) for r in frames.values()]
    errors = sorted(e for e in errors if e is not None)
    if not errors:
        return None
    middle = len(errors) // 2
    median = errors[middle] if len(errors) % 2 else 0.5 * (errors[middle - 1] + errors[middle])
    return {"median_pct": median, "min_pct": errors[0], "max_pct": errors[-1], "n": len(errors)}
