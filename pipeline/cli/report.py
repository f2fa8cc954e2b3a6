"""``aptmd report CAMPAIGN [--format html|pdf|all]``: the campaign's report, HTML and PDF."""

from __future__ import annotations

from enum import StrEnum
from typing import Annotated

import typer

from pipeline.cli.app import app, state
from pipeline.cli.progress import progress_bar


class ReportFormat(StrEnum):
    html = "html"
    pdf = "pdf"
    all = "all"


@app.command()
def report(
    ctx: typer.Context,
    campaign: Annotated[str, typer.Argument(help="Campaign file or id under campaigns/.")],
    format: Annotated[
        ReportFormat, typer.Option("--format", "-f", help="Which files to write.")
    ] = ReportFormat.all,
) -> None:
    """Write reports/<campaign>/report.html and report.pdf from raw/ and processed/ data.

    Missing pieces (no simulation yet, no reference, a partial run) are stated in the report.
    The same inputs give byte-identical files. Prints the paths written.

    Example: aptmd report paper-5hz --format pdf
    """
    from pipeline.stages.report import report_campaign

    st = state(ctx)
    camp = st.campaign(campaign)
    with progress_bar(st.show_progress) as tick:
        written = report_campaign(camp, st.layout(), format.value, progress=tick)
    for path in written:
        typer.echo(str(path))
