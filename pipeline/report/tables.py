"""The report's tables and headline statements, built from the metrics and error tables.

A cell keeps the number it shows (``value``) beside its text, so the HTML can carry the exact
value (``data-value``) and tests can compare it with the metrics table.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, SupportsFloat, SupportsIndex

if TYPE_CHECKING:
    import pandas as pd

    from pipeline.config import Campaign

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


def number(value: object) -> float | None:
    """A finite float, or None for missing, NaN, NA and non-numbers."""
    if value is None or isinstance(value, bool | str):
        return None
    if not isinstance(value, SupportsFloat | SupportsIndex):  # pandas's NA among others
        return None
    try:
        out = float(value)
    except (TypeError, ValueError):
        return None
    return out if math.isfinite(out) else None


def fmt(value: object, digits: int = 2, scale: float = 1.0) -> str:
    """Fixed-point text with ``digits`` decimals (after ``scale``), or a dash."""
    x = number(value)
    return DASH if x is None else f"{x * scale:.{digits}f}"


def column_digits(
    values: Iterable[object], digits: int, significant: int = 3, most: int = 6
) -> int:
    """Decimals for a column of ``values``: ``digits``, or more where its smallest nonzero
    magnitude would show fewer than ``significant`` figures (a footbridge's 0.0023 m/s² is
    not "0.00"), at most ``most``."""
    sizes = [abs(x) for v in values if (x := number(v))]
    if not sizes:
        return digits
    return min(max(digits, significant - 1 - math.floor(math.log10(min(sizes)))), most)


def num_cell(value: object, digits: int = 2, scale: float = 1.0) -> Cell:
    x = number(value)
    return Cell(fmt(x, digits, scale), x, numeric=True)


def text_cell(text: object) -> Cell:
    return Cell(DASH if text is None or text == "" else str(text))


def frame_rows(metrics: pd.DataFrame | None, campaign: Campaign) -> dict[str, dict[str, Any]]:
    """The metrics table's frame-channel row of each run, as plain dicts keyed by run id."""
    if metrics is None or "run" not in metrics.columns:
        return {}
    if "role" in metrics.columns:
        rows = metrics[metrics["role"] == "frame"]
    else:
        frame = campaign.channel_for_role("frame")
        rows = metrics[metrics["channel"] == (frame.name if frame else "frame")]
    return {str(r["run"]): r for r in rows.to_dict("records")}


def table_rows(metrics: pd.DataFrame | None) -> dict[str, dict[str, Any]]:
    """The metrics table's table-channel row of each run (the excitation)."""
    if metrics is None or "role" not in metrics.columns or "run" not in metrics.columns:
        return {}
    rows = metrics[metrics["role"] == "table"]
    return {str(r["run"]): r for r in rows.to_dict("records")}


def transient_summary(campaign: Campaign, metrics: pd.DataFrame | None) -> dict[str, Any] | None:
    """The longest transient (settling) time among the damper runs."""
    frames = frame_rows(metrics, campaign)
    found = [
        (number(frames[r.id].get("settling_time_s")), r)
        for r in campaign.runs
        if r.id in frames and r.pendulum == "free" and r.length_m is not None
    ]
    unsettled = [r.id for t, r in found if t is None]
    times = [(t, r) for t, r in found if t is not None]
    if not times:
        return None
    worst = max(times, key=lambda item: item[0])
    ref_times = [
        number(frames[r.id].get("settling_time_s"))
        for r in campaign.runs
        if r.id in frames and r.pendulum in ("absent", "locked")
    ]
    refs = [t for t in ref_times if t is not None]
    return {
        "max_s": worst[0],
        "run": worst[1],
        "count": len(times),
        "unsettled": unsettled,  # damper runs whose response never stays in the band
        "reference_s": max(refs) if refs else None,
    }


def model_error_summary(campaign: Campaign, metrics: pd.DataFrame | None) -> dict[str, Any] | None:
    frames = frame_rows(metrics, campaign)
    found = [number(r.get("model_error_pct")) for r in frames.values()]
    errors = sorted(e for e in found if e is not None)
    if not errors:
        return None
    middle = len(errors) // 2
    median = errors[middle] if len(errors) % 2 else 0.5 * (errors[middle - 1] + errors[middle])
    return {"median_pct": median, "min_pct": errors[0], "max_pct": errors[-1], "n": len(errors)}
