"""``aptmd process``: cleaning, metrics, spectra and model-vs-experiment error."""

from __future__ import annotations

import json
import math
from typing import TYPE_CHECKING, Annotated, Any

import typer

from pipeline.cli.app import app, state
from pipeline.cli.progress import progress_bar

if TYPE_CHECKING:
    import pandas as pd
    from rich.table import Table

SUMMARY_COLUMNS = (
    ("run", "run", "{}"),
    ("channel", "channel", "{}"),
    ("excitation_hz_measured", "f\nHz", "{:.3f}"),
    ("natural_frequency_hz", "f_n\nHz", "{:.3f}"),
    ("damping_ratio_envelope", "zeta", "{:.4f}"),
    ("peak_m_s2", "peak", "{:.3f}"),
    ("steady_amplitude_m_s2", "steady", "{:.3f}"),
    ("headline_pct", "red.\n%", "{:.1f}"),
    ("headline_basis", "of", "{}"),
    ("settling_time_s", "settling\ns", "{:.2f}"),
    ("transmissibility", "|T|", "{:.2f}"),
    ("model_error_pct", "model\n%", "{:.2f}"),
    ("outliers", "out-\nliers", "{}"),
)
"""(metrics column, title, format); a column no row has a value in is left out. "red. %" is
the report's headline change against the reference (steady amplitude, else peak; for a free
decay the damping ratio increase, else the settling-time reduction, else the peak), and "of"
says which (in the heading when every run has the same)."""


BASIS_SHORT = {"steady amplitude": "steady", "damping ratio": "zeta +", "settling time": "settling"}
WIDTH = 80  # the table's width when stdout is not a terminal


def _cell(value: object, fmt: str) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    return fmt.format(value)


def _plain(value: object) -> object:
    if hasattr(value, "item"):  # numpy scalars
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def records(metrics: pd.DataFrame) -> list[dict[str, Any]]:
    """The metrics table as JSON-ready records (NaN -> null)."""
    return [{k: _plain(v) for k, v in row.items()} for row in metrics.to_dict(orient="records")]


def _print_summary(metrics: pd.DataFrame) -> None:
    from rich.console import Console

    console = Console()
    if not console.is_terminal:
        console = Console(width=WIDTH)
    console.print(summary_table(metrics))


def summary_table(metrics: pd.DataFrame) -> Table:
    """The non-table channels' metrics as a Rich table that fits 80 columns: headings on two
    lines where they would be wide, never cut; long run or channel names fold instead."""
    from rich import box
    from rich.table import Table

    from pipeline.report.headline import headline_reduction
    from pipeline.report.tables import column_digits

    table = Table(
        title="Processed runs (accelerations in m/s², non-table channels)",
        box=box.SIMPLE_HEAD,  # columns one space apart: twelve of them fit 80 columns
        padding=(0, 0),
        show_edge=False,
    )
    rows = metrics[metrics["role"] != "table"].to_dict(orient="records")
    for row in rows:
        head = headline_reduction(row)
        row["headline_pct"] = head.value_pct if head else None
        row["headline_basis"] = BASIS_SHORT.get(head.basis, head.basis) if head else None
    shown = [
        (key, title, fmt)
        for key, title, fmt in SUMMARY_COLUMNS
        if key in ("run", "channel", "peak_m_s2") or any(_cell(r.get(key), fmt) for r in rows)
    ]
    for i, (key, title, _fmt) in enumerate(shown):  # milli-g accelerations keep 3 figures
        if key.endswith("_m_s2"):
            digits = column_digits((r.get(key) for r in rows), 3)
            shown[i] = (key, title, f"{{:.{digits}f}}")
    bases = {row["headline_basis"] for row in rows if row["headline_basis"]}
    if len(bases) == 1:  # one basis for every run: named in the heading, no "of" column
        basis = bases.pop()
        shown = [
            (key, f"red. %\n{basis}" if key == "headline_pct" else title, fmt)
            for key, title, fmt in shown
            if key != "headline_basis"
        ]
    for _, title, _ in shown:
        text = title in ("run", "channel", "of")
        table.add_column(
            title,
            justify="left" if text else "right",
            min_width=max(len(line) for line in title.split("\n")),
            overflow="fold" if text else "ellipsis",
            no_wrap=not text,
        )
    for row in rows:
        table.add_row(*(_cell(row.get(key), fmt) for key, _, fmt in shown))
    return table


@app.command()
def process(
    ctx: typer.Context,
    campaign: Annotated[str, typer.Argument(help="Campaign file, or a campaign id.")],
    as_json: Annotated[bool, typer.Option("--json", help="Print the metrics as JSON.")] = False,
) -> None:
    """Clean every raw run and measure it: metrics, spectra, model-vs-experiment error.

    Writes processed/<id>/clean/<run>.parquet, metrics.parquet and metrics.csv (one row per
    run and channel), spectra.parquet and errors.parquet. Model errors need the matching
    simulations (aptmd simulate) first.

    Example: aptmd process paper-5hz --json
    """
    from pipeline.stages.process import process_campaign
    from pipeline.stages.run import remember

    st = state(ctx)
    camp = st.campaign(campaign)
    layout = st.layout()
    with progress_bar(st.show_progress and not as_json) as tick:
        result = process_campaign(camp, layout, progress=tick)
    done = [r.id for r in camp.runs if layout.raw_run(camp.id, r.id).exists()]
    note = remember(camp, layout, ["process", *(f"clean/{rid}" for rid in done)])
    if note:
        st.warn(note)
    for line in result.warnings:
        st.warn(line)
    if as_json:
        typer.echo(json.dumps(records(result.metrics), indent=2, sort_keys=False))
        return
    if st.verbosity >= 0:
        _print_summary(result.metrics)
        st.info(f"wrote {st.layout().metrics(camp.id)} and {len(result.paths) - 1} other files")
