"""``aptmd process``: cleaning, metrics, spectra and model-vs-experiment error."""

from __future__ import annotations

import json
import math
from typing import Annotated, Any

import typer

from pipeline.cli.app import app, state
from pipeline.cli.progress import progress_bar

SUMMARY_COLUMNS = (
    ("run", "run", "{}"),
    ("channel", "channel", "{}"),
    ("excitation_hz_measured", "f Hz", "{:.3f}"),
    ("peak_m_s2", "peak", "{:.3f}"),
    ("steady_amplitude_m_s2", "steady", "{:.3f}"),
    ("reduction_steady_pct", "red. %", "{:.1f}"),
    ("settling_time_s", "settle s", "{:.2f}"),
    ("transmissibility", "|T|", "{:.2f}"),
    ("model_error_pct", "model %", "{:.2f}"),
    ("outliers", "outliers", "{}"),
)


def _cell(value: Any, fmt: str) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    return fmt.format(value)


def _plain(value: Any) -> Any:
    if hasattr(value, "item"):  # numpy scalars
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def records(metrics: Any) -> list[dict[str, Any]]:
    """The metrics table as JSON-ready records (NaN -> null)."""
    return [{k: _plain(v) for k, v in row.items()} for row in metrics.to_dict(orient="records")]


def _print_summary(metrics: Any) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title="Processed runs (accelerations in m/s², non-table channels)")
    for _, title, _ in SUMMARY_COLUMNS:
        table.add_column(title, justify="left" if title in ("run", "channel") else "right")
    for row in metrics[metrics["role"] != "table"].to_dict(orient="records"):
        table.add_row(*(_cell(row[key], fmt) for key, _, fmt in SUMMARY_COLUMNS))
    console = Console()
    if not console.is_terminal:
        console = Console(width=100)
    console.print(table)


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
    remember(camp, layout, ["process", *(f"clean/{rid}" for rid in done)])
    for line in result.warnings:
        st.warn(line)
    if as_json:
        typer.echo(json.dumps(records(result.metrics), indent=2, sort_keys=False))
        return
    if st.verbosity >= 0:
        _print_summary(result.metrics)
        st.info(f"wrote {st.layout().metrics(camp.id)} and {len(result.paths) - 1} other files")
