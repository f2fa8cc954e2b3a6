"""The report's figures drawn ahead of it, as files: SVG images under
``processed/<id>/figures/`` with a JSON description each (title, caption, axis labels), so that
``aptmd run`` draws each run's figures in a step of its own (``figures/<run>``), the campaign
figures once the tables are written (``campaign-figures``), and the report step embeds them.

``aptmd report`` draws them with the same functions (:func:`draw_figures`) before it renders;
the step graph redraws them whenever what they are drawn from changes. A figure that cannot
be drawn is stated in its description (``missing``) and then in the report, never fatal.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.atomic import write_bytes_atomic
from pipeline.config import Campaign
from pipeline.layout import Layout
from pipeline.report import figures as fg
from pipeline.report import model_view, sections, spectra_view, tables
from pipeline.report.inputs import ReportInputs, load_tables, run_inputs
from pipeline.stages.run_data import read_run_data


@dataclasses.dataclass
class CampaignFigures:
    """The campaign figures drawn from its tables and the model (None: nothing to draw) and
    the statements of those that could not be made."""

    spectra: sections.FigureEntry | None = None
    length: sections.FigureEntry | None = None
    missing: list[str] = dataclasses.field(default_factory=list)


DESCRIPTION = "figures.json"
"""The description of a folder's figures (each entry's caption, labels and SVG file)."""


def _write(folder: Path, entries: dict[str, Any], extra: dict[str, Any]) -> None:
    """Each figure entry's SVG in ``folder`` (``<key>.svg``), then the description; files of
    figures no longer drawn are removed (the folder is the step's output, file by file)."""
    doc: dict[str, Any] = dict(extra)
    kept = {DESCRIPTION}
    for name, entry in entries.items():
        if entry is None:
            doc[name] = None
            continue
        svg = folder / f"{name}.svg"
        write_bytes_atomic(svg, entry.svg.encode("utf-8"))
        doc[name] = {**dataclasses.asdict(entry), "svg": svg.name}
        kept.add(svg.name)
    # compact: the C encoder (an indented document goes through the pure-Python one, 2-3x
    # slower on a run's reduced frame signal of some 10^5 numbers)
    text = json.dumps(doc, sort_keys=True, separators=(",", ":")) + "\n"
    write_bytes_atomic(folder / DESCRIPTION, text.encode("utf-8"))
    for old in folder.glob("*.svg"):
        if old.name not in kept:
            old.unlink(missing_ok=True)


def _entry(folder: Path, doc: dict[str, Any] | None) -> sections.FigureEntry | None:
    if doc is None:
        return None
    svg = (folder / doc["svg"]).read_text(encoding="utf-8")
    labels = [tuple(pair) for pair in doc["axis_labels"]]
    return sections.FigureEntry(**{**doc, "svg": svg, "axis_labels": labels})


def build_run_figures(campaign: Campaign, layout: Layout, run_id: str) -> None:
    """Draw one run's figures (its PSD is in the spectra table) and keep them."""
    run = campaign.run(run_id)
    item = run_inputs(campaign, layout, run, hash_file=None)  # problems: stated by the report
    data = read_run_data(layout, campaign, run)
    frame = next((row for row in (data.rows if data else []) if row.get("role") == "frame"), {})
    settling = tables.number(frame.get("settling_time_s"))
    onset = tables.number(frame.get("settling_from_s"))
    missing: list[str] = []
    figures = sections.safely(
        missing, f"figures of run {run.id}", sections.reduce_run, campaign, item, settling, onset
    ) or sections.RunFigures(run.id)
    entries = {"time_history": figures.time_history, "overlay": figures.overlay,
               "length": figures.length}  # fmt: skip
    extra = {"run": run.id, "origin": figures.origin, "frame": _trace_doc(figures.frame),
             "missing": missing}  # fmt: skip
    _write(layout.run_figures(campaign.id, run.id), entries, extra)


def _trace_doc(trace: fg.Trace | None) -> dict[str, Any] | None:
    """A reduced signal as JSON (floats as Python writes them: they come back bit for bit)."""
    if trace is None:
        return None
    band = [b.tolist() for b in trace.band] if trace.band is not None else None
    return {"label": trace.label, "time_s": trace.time_s.tolist(),
            "values": trace.values.tolist(), "band": band}  # fmt: skip


def _trace(doc: dict[str, Any] | None) -> fg.Trace | None:
    if doc is None:
        return None
    band = doc["band"]
    arrays = tuple(np.asarray(b, dtype=float) for b in band) if band is not None else None
    time_s, values = np.asarray(doc["time_s"], dtype=float), np.asarray(doc["values"], dtype=float)
    return fg.Trace(doc["label"], time_s, values, arrays)  # type: ignore[arg-type]


def read_run_figures(campaign: Campaign, layout: Layout) -> dict[str, sections.RunFigures]:
    """The kept figures of the campaign's runs, by run id (absent or unreadable ones are left
    out: the report says they are not drawn)."""
    out = {}
    for run in campaign.runs:
        path = layout.run_figures(campaign.id, run.id)
        try:
            doc = json.loads((path / DESCRIPTION).read_bytes())
            figures = sections.RunFigures(
                run.id,
                _entry(path, doc["time_history"]),
                _entry(path, doc["overlay"]),
                frame=_trace(doc["frame"]),
                origin=doc["origin"],
                missing=list(doc["missing"]),
                length=_entry(path, doc.get("length")),
            )
        except (OSError, ValueError, KeyError, TypeError):
            continue
        if doc.get("run") == run.id:
            out[run.id] = figures
    return out


def campaign_figures(
    inputs: ReportInputs,
    view: model_view.ModelView | None,
    frames: dict[str, Any],
    missing: list[str],
) -> dict[str, sections.FigureEntry | None]:
    """The figures drawn from the campaign tables and the model: the spectra and the response
    against length (None where there is nothing to draw; a failure is stated in ``missing``)."""
    campaign, safely = inputs.campaign, sections.safely
    curves = safely(missing, "model curves", model_view.transmissibility_curves, campaign, view)
    return {
        "spectra": safely(
            missing, "spectra figure", spectra_view.spectra_entry, inputs, curves or [], frames
        ),
        "length": safely(
            missing, "length figure", model_view.length_entry, campaign, inputs.metrics, view,
            sections.campaign_origin(inputs),
        ),
    }  # fmt: skip


def build_campaign_figures(campaign: Campaign, layout: Layout, run_id: None = None) -> None:
    """Draw the campaign figures from the tables (the PSDs from the spectra table) and keep
    them."""
    inputs = load_tables(campaign, layout)  # what is absent: stated by the report itself
    view = model_view.model_view(campaign, inputs.fitted, [])
    frames = tables.frame_rows(inputs.metrics, campaign)
    missing: list[str] = []
    entries = campaign_figures(inputs, view, frames, missing)
    _write(layout.campaign_figures(campaign.id), dict(entries), {"missing": missing})


def draw_figures(
    campaign: Campaign, layout: Layout, progress: Callable[[str], None] | None = None
) -> None:
    """Every figure file of the campaign, as ``aptmd run``'s figure steps draw them: each
    run's, then the campaign's. ``progress(what)`` is told each as it begins."""
    for run in campaign.runs:
        if progress is not None:
            progress(f"figures of run {run.id}")
        build_run_figures(campaign, layout, run.id)
    if progress is not None:
        progress("campaign figures")
    build_campaign_figures(campaign, layout)


def read_campaign_figures(campaign: Campaign, layout: Layout) -> CampaignFigures | None:
    """The kept campaign figures (None when absent or unreadable: the report says they are not
    drawn)."""
    path = layout.campaign_figures(campaign.id)
    try:
        doc = json.loads((path / DESCRIPTION).read_bytes())
        spectra, length = _entry(path, doc["spectra"]), _entry(path, doc["length"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return CampaignFigures(spectra, length, list(doc["missing"]))
