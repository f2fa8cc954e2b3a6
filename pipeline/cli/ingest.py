"""``aptmd ingest``: recordings into the raw store, declared in the campaign or ad hoc."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from pipeline.cli.app import app, state
from pipeline.cli.progress import progress_bar
from pipeline.errors import AptmdError

if TYPE_CHECKING:
    from pipeline.cli.app import State
    from pipeline.stages.ingest import IngestResult


def _pairs(values: list[str], option: str) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in values:
        key, sep, value = item.partition("=")
        if not sep or not key.strip() or not value.strip():
            raise typer.BadParameter(f"{item!r}: write CHANNEL=VALUE", param_hint=option)
        if key.strip() in out and out[key.strip()] != value.strip():  # the first was dropped
            raise typer.BadParameter(
                f"{key.strip()} is given twice ({out[key.strip()]!r} and {value.strip()!r}): "
                "give each channel once",
                param_hint=option,
            )
        out[key.strip()] = value.strip()
    return out


def _confirmer(yes: bool) -> Callable[[str], bool] | None:
    if yes:
        return None

    def confirm(message: str) -> bool:
        if not sys.stdin.isatty():
            raise AptmdError(f"{message} -- cannot ask (no terminal); pass --yes to go ahead")
        return typer.confirm(message, default=False)

    return confirm


def _check_usage(
    file: Path | None,
    runs: list[str],
    column: list[str] | None,
    unit: list[str] | None,
    sample_rate: float | None,
    time_column: str | None,
) -> None:
    ad_hoc: dict[str, object] = {"--column": column, "--unit": unit, "--sample-rate": sample_rate}
    ad_hoc["--time-column"] = time_column
    if file is None:
        used = [k for k, v in ad_hoc.items() if v]
        if used:
            verb = "needs" if len(used) == 1 else "need"
            raise typer.BadParameter(f"{', '.join(used)} {verb} a FILE", param_hint="FILE")
    elif len(runs) != 1:
        raise typer.BadParameter("an ad-hoc ingest of FILE needs exactly one --run ID")
    from pipeline.config_rules import INGEST_MAX_RATE_HZ, INGEST_MIN_RATE_HZ

    if sample_rate is not None and not INGEST_MIN_RATE_HZ <= sample_rate <= INGEST_MAX_RATE_HZ:
        raise typer.BadParameter(
            f"{sample_rate:g}: must be a rate from {INGEST_MIN_RATE_HZ:g} to "
            f"{INGEST_MAX_RATE_HZ:g} Hz",
            param_hint="--sample-rate",
        )


def _report(st: State, results: list[IngestResult]) -> None:
    for result in results:
        for warning in result.warnings:
            st.warn(f"{result.run_id}: {warning}")
        where = _shown(result.path, st.root)
        if result.action == "kept":
            st.info(f"{result.run_id}: {where} kept (replace not confirmed)")
            continue
        if result.action == "unchanged":
            st.info(f"{result.run_id}: {where} unchanged (already ingested from this file)")
            continue
        hz = result.sample_rate_hz
        rate = "irregular times" if hz is None else f"{hz:g} Hz"
        st.info(
            f"{result.run_id}: {where} written: {', '.join(result.channels)}; "
            f"{result.samples:,} samples at {rate} ({result.status})"
        )


def _shown(path: Path, root: Path) -> str:
    try:
        return str(path.relative_to(root.resolve()))
    except ValueError:
        return str(path)


@app.command()
def ingest(
    ctx: typer.Context,
    campaign: Annotated[str, typer.Argument(help="Campaign file, or a campaign id.")],
    file: Annotated[
        Path | None,
        typer.Argument(help="One recording to ingest ad hoc into the --run given.", dir_okay=False),
    ] = None,
    run: Annotated[
        list[str] | None, typer.Option("--run", help="Run id (repeatable; one with FILE).")
    ] = None,
    column: Annotated[
        list[str] | None,
        typer.Option("--column", help="CHANNEL=SOURCE column, e.g. frame=\"/'Accel'/'ai1'\"."),
    ] = None,
    unit: Annotated[
        list[str] | None, typer.Option("--unit", help="CHANNEL=UNIT, e.g. frame=g.")
    ] = None,
    sample_rate: Annotated[
        float | None,
        typer.Option("--sample-rate", help="Hz, for files without a time column or rate."),
    ] = None,
    time_column: Annotated[
        str | None, typer.Option("--time-column", help="Source column holding time (s).")
    ] = None,
    replace: Annotated[
        bool, typer.Option("--replace", help="Replace a raw run ingested from another source.")
    ] = False,
    yes: Annotated[
        bool, typer.Option("--yes", "-y", help="Never prompt (scripts, CI): assume yes.")
    ] = False,
) -> None:
    """Ingest recordings (TDMS, LVM, CSV) into raw/<campaign>/<run>.parquet.

    Without FILE: every run that declares `source` (or those given with --run). With FILE: that
    file into the one --run, the options overriding the run's columns, units, time column and
    rate. The same source again changes nothing; a raw run from another source is replaced only
    with --replace, confirmed (or --yes).

    Example: aptmd ingest paper-5hz --run old-l050 l050.tdms --column frame="/'Accel'/'ai1'"
    """
    from pipeline.stages.ingest import ingest_campaign, ingest_file

    st = state(ctx)
    runs = run or []
    _check_usage(file, runs, column, unit, sample_rate, time_column)
    columns, units = _pairs(column or [], "--column"), _pairs(unit or [], "--unit")
    camp, layout, confirm = st.campaign(campaign), st.layout(), _confirmer(yes)
    with progress_bar(st.show_progress) as tick:
        if file is not None:
            one = ingest_file(
                camp,
                layout,
                runs[0],
                file,
                columns=columns,
                units=units,
                sample_rate_hz=sample_rate,
                time_column=time_column,
                replace=replace,
                progress=tick,
                confirm=confirm,
            )
            _report(st, [one])
            return
        ids = runs or [r.id for r in camp.runs if r.source is not None]
        if not ids:
            ingest_campaign(camp, layout)  # raises: says what to declare
        for rid in ids:  # run by run: each is reported even if a later one fails
            _report(st, ingest_campaign(camp, layout, [rid], replace, tick, confirm))
