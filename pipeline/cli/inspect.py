"""``aptmd inspect FILE``: what a TDMS / LVM / CSV / Parquet file holds."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from pipeline.cli.app import app, state


def _num(value: float | None, fmt: str = ".6g") -> str:
    return "" if value is None else format(value, fmt)


def _render(summary: dict[str, Any]) -> None:
    from rich import box
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    width = None if sys.stdout.isatty() else 80
    console = Console(highlight=False, width=width)
    size = summary["size_bytes"]
    console.print(f"{escape(summary['file'])}: {summary['format']}, {size:,} bytes", soft_wrap=True)
    console.print(f"sha256 {summary['sha256']}")
    start = summary["start_time"] or (
        f"{summary['local_start_time']} (local time, no zone)"
        if summary["local_start_time"]
        else "not given"
    )
    partial = "; PARTIAL (truncated file)" if summary["partial"] else ""
    console.print(f"start: {start}{partial}", soft_wrap=True)
    groups: dict[str, int] = {}
    for ch in summary["channels"]:
        if ch["group"] is not None:
            groups[ch["group"]] = groups.get(ch["group"], 0) + 1
    if groups:
        listed = ", ".join(f"{escape(repr(g))} ({n} channels)" for g, n in groups.items())
        console.print(f"groups: {listed}", soft_wrap=True)
    for t in summary["time_columns"]:
        span = f"{_num(t['start_s'])} .. {_num(t['end_s'])} s"
        name = escape(repr(t["name"]))
        console.print(f"time column {name}: {t['samples']:,} samples, {span}", soft_wrap=True)
    console.print(f"{len(summary['channels'])} channels:")
    table = Table(box=box.SIMPLE_HEAD, collapse_padding=True, show_edge=False)
    table.add_column("channel", overflow="fold")
    for name in ("unit", "samples", "rate Hz", "time s", "min", "max"):
        table.add_column(name, justify="left" if name == "unit" else "right", no_wrap=True)
    for ch in summary["channels"]:
        span = "" if ch["start_s"] is None else f"{_num(ch['start_s'])}..{_num(ch['end_s'])}"
        rate = _num(ch["sample_rate_hz"]) if ch["sample_rate_hz"] else "-"
        table.add_row(
            escape(ch["name"]),
            escape(ch["unit"] or "?"),
            f"{ch['samples']:,}",
            rate,
            span,
            _num(ch["min"], ".5g"),
            _num(ch["max"], ".5g"),
        )
    if not sys.stdout.isatty():  # piped: 80 columns, or wider where a name would fold
        wide = console.options.update_width(10_000)
        console.width = max(80, console.measure(table, options=wide).maximum)
    console.print(table)
    if width is not None:
        console.width = width
    if summary["channels"] and any(ch["sample_rate_hz"] is None for ch in summary["channels"]):
        console.print("rate '-': irregular sampling or no rate in the file")
    for title, items in (("problems", summary["problems"]), ("notes", summary["notes"])):
        if items:
            console.print(f"{title}:")
            for item in items:
                console.print(f"  - {escape(item)}", soft_wrap=True)


@app.command()
def inspect(
    ctx: typer.Context,
    file: Annotated[Path, typer.Argument(help="A TDMS, LVM, CSV/TXT or Parquet file.")],
    as_json: Annotated[bool, typer.Option("--json", help="Machine-readable output.")] = False,
    time_column: Annotated[
        str | None, typer.Option("--time-column", help="Column holding time (s).")
    ] = None,
) -> None:
    """Show what a recording holds: groups, channels, units, rates, lengths, problems.

    Nothing is written. Example: aptmd inspect recordings/l050.tdms
    """
    from pipeline.stages.inspect import inspect_file

    state(ctx)
    summary = inspect_file(file, time_column=time_column)
    if as_json:
        typer.echo(json.dumps(summary, indent=2, sort_keys=True, default=str))
    else:
        _render(summary)
