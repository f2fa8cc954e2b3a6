"""The model's side of the report: frame response against pendulum length over a fine grid,
transmissibility curves (the resonance splitting), and the design length, from the closed-form
frequency response of ``pipeline.model``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.report import figures as fg
from pipeline.report.sections import FigureEntry, plain, render
from pipeline.report.tables import frame_rows, number, table_rows

if TYPE_CHECKING:
    import pandas as pd

    from pipeline.arrays import ComplexArray
    from pipeline.config import Campaign, Run
    from pipeline.model import StandParameters

LENGTH_POINTS = 400
FREQUENCY_POINTS = 1200


@dataclasses.dataclass
class ModelView:
    """The stand parameters used for the model curves and where they came from."""

    params: StandParameters
    source: str
    transmissibility: Callable[..., ComplexArray]  # pipeline.model.transmissibility
    tuned_length_m: float | None


def model_view(
    campaign: Campaign, fitted: dict[str, Any] | None, missing: list[str]
) -> ModelView | None:
    """The model API with the campaign's (or the fitted) stand parameters; None if unavailable
    (among others for a campaign without ``[stand]``, of which the report shows no model)."""
    if campaign.stand is None:
        return None
    try:
        from pipeline.model import StandParameters, transmissibility, tuned_length_m
    except ImportError as exc:
        missing.append(f"The model is not available ({exc}); no model curves are drawn.")
        return None
    values = dataclasses.asdict(campaign.stand)
    source = "the campaign's [stand] parameters"
    fitted_values = _fitted_values(fitted, values)
    if fitted_values:
        values.update(fitted_values)
        source = "the fitted stand parameters"
    try:
        params = StandParameters(**values)
    except Exception as exc:  # a bad fitted file must not stop the report
        missing.append(f"The stand parameters are unusable for the model ({exc}).")
        return None
    try:
        design = float(tuned_length_m(params))
    except Exception:
        design = None
    return ModelView(params, source, transmissibility, design)


def _fitted_values(doc: dict[str, Any] | None, known: dict[str, Any]) -> dict[str, float]:
    """The fitted parameter set (``stand`` of the fit stage's document), known keys only."""
    if not doc or not isinstance(doc.get("stand"), dict):
        return {}
    out = {k: number(v) for k, v in doc["stand"].items() if k in known}
    return {k: v for k, v in out.items() if v is not None}


def _excitation_hz(campaign: Campaign, runs: list[Run], tables: dict[str, Any]) -> float | None:
    found = [number(tables.get(r.id, {}).get("excitation_hz_measured")) for r in runs]
    measured = [m for m in found if m is not None]
    if measured:
        return float(np.median(measured))
    nominal = [r.excitation_hz for r in runs if r.excitation_hz]
    return float(np.median(nominal)) if nominal else None


def main_group(campaign: Campaign) -> list[Run]:
    """The damper runs at the most common nominal excitation frequency (and their reference)."""
    free = [r for r in campaign.runs if r.pendulum == "free" and r.length_m is not None]
    if not free:
        return []
    freqs = [r.excitation_hz for r in free]
    common = max(set(freqs), key=lambda f: (freqs.count(f), f or 0.0))
    return [r for r in free if r.excitation_hz == common]


def _length_m(run: Run) -> float:
    """A main-group run's cable length (each has one: :func:`main_group`)."""
    assert run.length_m is not None
    return run.length_m


def _reference(campaign: Campaign, group: list[Run]) -> Run | None:
    refs = [r.reference for r in group if r.reference]
    return campaign.run(max(set(refs), key=refs.count)) if refs else None


def length_entry(
    campaign: Campaign,
    metrics: pd.DataFrame | None,
    view: ModelView | None,
    origin: str = "measured",
) -> FigureEntry | None:
    """Frame/table transmissibility (± its standard deviation) and steady reduction against
    length: the runs' points (``origin``: measured, virtual stand), the model over a fine
    length grid, the design length."""
    group = main_group(campaign)
    if not group:
        return None
    frames, tables = frame_rows(metrics, campaign), table_rows(metrics)
    ref = _reference(campaign, group)
    measured = []
    for run in sorted(group, key=_length_m):
        row = frames.get(run.id, {})
        trans = number(row.get("transmissibility"))
        if trans is not None:
            std = number(row.get("transmissibility_std"))
            measured.append((_length_m(run), trans, number(row.get("reduction_steady_pct")), std))
    ref_measured = number(frames.get(ref.id, {}).get("transmissibility")) if ref else None
    f_hz = _excitation_hz(campaign, group + ([ref] if ref else []), tables)
    curve, ref_model = None, None
    if view is not None and f_hz is not None:
        curve, ref_model = _length_curve(view, group, ref, f_hz)
    if not measured and curve is None:
        return None
    fig = fg.styled(
        fg.length_figure,
        measured,
        curve,
        (ref_measured, ref_model),
        view.tuned_length_m if view else None,
        origin,
    )
    caption = _length_caption(view, f_hz, ref, origin, any(m[3] is not None for m in measured))
    return render("length", "Frame response against pendulum length", caption, fig)


def _length_curve(
    view: ModelView, group: list[Run], ref: Run | None, f_hz: float
) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray], float | None]:
    lengths = [_length_m(r) for r in group] + ([view.tuned_length_m] if view.tuned_length_m else [])
    grid = np.linspace(0.5 * min(lengths), 1.5 * max(lengths), LENGTH_POINTS)
    trans = np.array([abs(view.transmissibility(view.params, L, f_hz)[0]) for L in grid])
    ref_trans = None
    if ref is not None:
        mode = ref.pendulum if ref.pendulum in ("absent", "locked") else "free"
        ref_trans = float(
            abs(view.transmissibility(view.params, ref.length_m, f_hz, pendulum=mode)[0])
        )
    reduction = 100.0 * (1.0 - trans / ref_trans) if ref_trans else np.full_like(trans, np.nan)
    return (grid, trans, reduction), ref_trans


def _length_caption(
    view: ModelView | None, f_hz: float | None, ref: Run | None, origin: str, bars: bool
) -> str:
    of = "from the virtual stand" if origin == "virtual stand" else origin
    text = (
        f"Points: frame/table transmissibility ({of}) at the excitation frequency (sine fits)"
        + (", error bars ± one standard deviation of the fits" if bars else "")
        + ", and the reduction of the steady frame amplitude against the reference"
    )
    text += f" ({plain(ref.id)}, dashed)" if ref else ""
    if view is not None and f_hz is not None:
        text += (
            f"; curves: the model's closed-form response at {f_hz:.3f} Hz over a fine length "
            f"grid ({view.source})"
        )
    if view is not None and view.tuned_length_m:
        text += f"; dotted: the design length {100 * view.tuned_length_m:.2f} cm (Den Hartog)"
    return text + "."


def transmissibility_curves(
    campaign: Campaign, view: ModelView | None
) -> list[tuple[str, Any, Any]]:
    """|T(f)| for the reference configuration and each distinct damper length."""
    if view is None:
        return []
    runs = campaign.runs
    f_frame = _frame_hz(campaign)
    f = np.linspace(0.4 * f_frame, 1.8 * f_frame, FREQUENCY_POINTS)
    curves, seen = [], set()
    for run in runs:
        mode = run.pendulum if run.pendulum in ("absent", "locked") else "free"
        key = (mode, run.length_m if mode == "free" else None)
        if (mode == "free" and run.length_m is None) or key in seen:
            continue
        seen.add(key)
        label = (
            f"l = {100 * run.length_m:g} cm"
            if mode == "free" and run.length_m is not None
            else mode
        )
        t = view.transmissibility(view.params, run.length_m, f, pendulum=mode)
        curves.append((key, label, f, np.abs(t)))
    curves.sort(key=lambda c: (c[0][0] == "free", c[0][1] or 0.0))
    out = [(label, f, t) for _, label, f, t in curves]
    if view.tuned_length_m and ("free", view.tuned_length_m) not in seen:
        t = view.transmissibility(view.params, view.tuned_length_m, f)
        out.append((f"design l = {100 * view.tuned_length_m:.2f} cm", f, np.abs(t)))
    return out


def _frame_hz(campaign: Campaign) -> float:
    stand = campaign.stand
    assert stand is not None  # a model view exists for a campaign with [stand] only
    return float(np.sqrt(stand.frame_stiffness_n_per_m / stand.frame_mass_kg) / (2 * np.pi))
