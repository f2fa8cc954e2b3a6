"""Report figures built ahead of the report, so that ``aptmd run`` can draw them in parallel
(a ``figures/<run>`` step per run, and a ``campaign-figures`` step once the campaign tables
are written) and the report step only assembles them.

The figures are the same ones the report would draw itself (:func:`sections.reduce_run`,
:func:`context.campaign_figures`). The run manifest re-runs a step whenever the files it
draws from or the campaign change, so a kept file matches the store; the campaign figures
also carry the fingerprint of the files they were drawn from, and the report draws them
itself when the store's differs. ``aptmd report`` does not use kept figures.
"""

from __future__ import annotations

import pickle
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pipeline.atomic import write_bytes_atomic
from pipeline.report import model_view, sections, tables
from pipeline.report.context import campaign_figures
from pipeline.report.inputs import load_tables, run_inputs


def _settling_s(layout: Any, campaign: Any, run: Any) -> float | None:
    """The frame's settling time from the run's clean-step summary (the row the metrics
    table gets)."""
    summary = layout.clean_summary(campaign.id, run.id)
    if not summary.exists():
        return None
    rows = pickle.loads(summary.read_bytes()).rows
    frame = next((row for row in rows if row.get("role") == "frame"), {})
    return tables.number(frame.get("settling_time_s"))


def build_run_figures(campaign: Any, layout: Any, run_id: str) -> None:
    """Draw one run's figures (the PSDs come from the spectra table) and keep them."""
    run = campaign.run(run_id)
    item = run_inputs(campaign, layout, run, hash_file=None)  # problems: stated by the report
    figures = sections.reduce_run(
        campaign, item, _settling_s(layout, campaign, run), spectrum=False
    )
    write_bytes_atomic(layout.run_figures(campaign.id, run.id), pickle.dumps(figures))


def read_run_figures(campaign: Any, layout: Any) -> dict[str, sections.RunFigures]:
    """The kept figures of the campaign's runs, by run id (unreadable ones are left out: the
    report then draws those runs itself)."""
    out = {}
    for run in campaign.runs:
        path = layout.run_figures(campaign.id, run.id)
        try:
            figures = pickle.loads(path.read_bytes())
        except Exception:  # absent or damaged: the report draws the run itself
            continue
        if isinstance(figures, sections.RunFigures) and figures.run_id == run.id:
            out[run.id] = figures
    return out


@dataclass
class CampaignFigures:
    """The campaign figures drawn from its tables and the model (None: nothing to draw), the
    statements of those that could not be made, and the fingerprint of what they were drawn
    from (:func:`campaign_source`)."""

    source: str
    spectra: sections.FigureEntry | None = None
    length: sections.FigureEntry | None = None
    missing: list[str] = field(default_factory=list)


def campaign_figure_files(campaign: Any, layout: Any) -> tuple[Path, ...]:
    """The files the campaign figures are drawn from, besides the campaign file: the metrics
    and spectra tables and the fitted parameters."""
    cid = campaign.id
    return (layout.metrics(cid), layout.spectra(cid), layout.fitted_parameters(cid))


def campaign_source(campaign: Any, layout: Any) -> str:
    """The fingerprint of what the campaign figures are drawn from: the campaign file, the
    :func:`campaign_figure_files` (small files, hashed here) and the aptmd version."""
    import pipeline
    from pipeline.incremental import fingerprint
    from pipeline.store import sha256_file

    files = campaign_figure_files(campaign, layout)
    return fingerprint(
        {
            "campaign": campaign.sha256,
            "files": [sha256_file(p) if p.exists() else None for p in files],
            "aptmd": pipeline.__version__,
        }
    )


def build_campaign_figures(campaign: Any, layout: Any) -> None:
    """Draw the campaign figures from the tables (the PSDs from the spectra table) and keep
    them."""
    source = campaign_source(campaign, layout)
    inputs = load_tables(campaign, layout)  # what is absent: stated by the report itself
    view = model_view.model_view(campaign, inputs.fitted, [])
    frames = tables.frame_rows(inputs.metrics, campaign)
    missing: list[str] = []
    figures = campaign_figures(inputs, view, [], frames, missing)
    kept = CampaignFigures(source, figures["spectra"], figures["length"], missing)
    write_bytes_atomic(layout.campaign_figures(campaign.id), pickle.dumps(kept))


def read_campaign_figures(campaign: Any, layout: Any) -> CampaignFigures | None:
    """The kept campaign figures, when they were drawn from what the store holds now (None
    when absent, damaged or drawn from other files: the report then draws them itself)."""
    try:
        kept = pickle.loads(layout.campaign_figures(campaign.id).read_bytes())
    except Exception:  # absent or damaged
        return None
    if isinstance(kept, CampaignFigures) and kept.source == campaign_source(campaign, layout):
        return kept
    return None
