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
    A damaged or changed file (a raw file whose hash no longer matches, an unreadable table)
    and results that no longer follow from the raw files or the code (a run recorded again)
    are refused with exit status 1, naming the file and what to do; no report is written.
    The same inputs give byte-identical files. Prints the paths written.

    Example: aptmd report paper-5hz --format pdf
    """
    from pipeline.errors import DataError, StageError
    from pipeline.integrity import verify_raw_run
    from pipeline.stages.report import report_campaign
    from pipeline.stages.run import remember, stale_results

    st = state(ctx)
    camp = st.campaign(campaign)
    for run in camp.runs:  # first: no step to run can mend a damaged raw file
        path = st.layout().raw_run(camp.id, run.id)
        try:
            if path.exists():
                verify_raw_run(path)
        except DataError as exc:
            raise DataError(f"{exc}; no report was written") from None
    stale = stale_results(camp, st.layout())
    if stale is not None:
        raise StageError(stale)
    with progress_bar(st.show_progress) as tick:
        written = report_campaign(camp, st.layout(), format.value, progress=tick)
    drawn = [f"figures/{r.id}" for r in camp.runs] + ["campaign-figures"]
    note = remember(camp, st.layout(), drawn)  # as aptmd run draws them: no need to redo them
    if note:
        st.warn(note)
    for path in written:
        typer.echo(str(path))
