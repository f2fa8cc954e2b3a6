"""The report stage: ``reports/<campaign>/report.html`` and ``report.pdf`` from the store.

Everything the report shows comes from raw/ and processed/ (and the campaign file); a missing
piece is stated in the report, never fatal. Files are written atomically.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from pipeline.atomic import write_bytes_atomic
from pipeline.errors import ConfigError
from pipeline.report.context import build_context
from pipeline.report.figure_files import draw_figures
from pipeline.report.render import render_html, render_pdf

if TYPE_CHECKING:
    from pipeline.config import Campaign
    from pipeline.layout import Layout

FORMATS = ("html", "pdf")


def check_formats(formats: str | tuple[str, ...]) -> tuple[str, ...]:
    """``"all"``, ``"html"``, ``"pdf"`` or a tuple of the last two; returns the tuple."""
    wanted = FORMATS if formats == "all" else (formats,) if isinstance(formats, str) else formats
    bad = [f for f in wanted if f not in FORMATS]
    if bad or not wanted:
        raise ConfigError(f"report format {formats!r}: expected html, pdf or all")
    return tuple(f for f in FORMATS if f in wanted)


def report_campaign(
    campaign: Campaign,
    layout: Layout,
    formats: str | tuple[str, ...] = "all",
    *,
    drawn: bool = False,
    progress: Callable[[str, int, int], None] | None = None,
) -> list[Path]:
    """Render the campaign's report; return the paths written (HTML first).

    The figures are drawn first, as files (:func:`~pipeline.report.figure_files.draw_figures`),
    unless ``drawn``: ``aptmd run``'s figure steps have drawn them. ``progress(step, done,
    total)`` is told each step as it begins (each run's figures, the campaign figures, the
    HTML, the PDF).
    """
    wanted = check_formats(formats)
    total = (0 if drawn else len(campaign.runs) + 1) + 1 + ("pdf" in wanted)  # + HTML (+ PDF)
    done = 0

    def step(what: str) -> None:
        nonlocal done
        if progress is not None:
            progress(what, done, total)
        done += 1

    if not drawn:
        draw_figures(campaign, layout, progress=step)
    step("HTML")
    html = render_html(build_context(campaign, layout))
    written = []
    if "html" in wanted:
        path = layout.report_html(campaign.id)
        write_bytes_atomic(path, html.encode("utf-8"))
        written.append(path)
    if "pdf" in wanted:
        step("PDF")
        path = layout.report_pdf(campaign.id)
        write_bytes_atomic(path, render_pdf(html))
        written.append(path)
    if progress is not None:
        progress("done", total, total)
    return written


def report_step(campaign: Campaign, layout: Layout, run_id: None = None) -> None:
    """``aptmd run``'s report, from the figures its figure steps drew."""
    report_campaign(campaign, layout, formats=("html", "pdf"), drawn=True)
