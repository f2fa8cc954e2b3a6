"""One run's report figures built ahead of the report, so that ``aptmd run`` can draw them in
parallel (a ``figures/<run>`` step per run) and the report step only assembles them.

The figures are the same ones the report would draw itself (:func:`sections.reduce_run`); the
run manifest re-runs a run's step whenever its raw, cleaned or simulated file or the campaign
changes, so a kept file always matches the store. ``aptmd report`` does not use them.
"""

from __future__ import annotations

import pickle
from typing import Any

from pipeline.atomic import write_bytes_atomic
from pipeline.report import sections, tables
from pipeline.report.inputs import run_inputs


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
