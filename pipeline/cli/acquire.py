"""``aptmd acquire``: record a campaign's runs into raw/ (hardware or virtual stand)."""

from __future__ import annotations

import sys
import time
from enum import StrEnum
from typing import TYPE_CHECKING, Annotated, Any

import typer

from pipeline.cli.app import app, state
from pipeline.errors import AptmdError

if TYPE_CHECKING:
    from rich.console import Group

    from pipeline.acquire.base import Chunk, RunSource
    from pipeline.acquire.recorder import RecordResult
    from pipeline.cli.app import State
    from pipeline.config import Run
    from pipeline.stages.acquire import LiveStats


class Backend(StrEnum):
    daqmx = "daqmx"
    virtual = "virtual"


class RichRunDisplay:
    """A live Rich panel for one run: progress, samples, peak and RMS per channel, clipping."""

    def __init__(self, run: Run, source: RunSource) -> None:
        from rich.console import Console

        self.run, self.source = run, source
        self.names = [c.name for c in source.channels]
        self.console = Console(stderr=True)
        self.total_s = source.total_samples / source.actual_rate_hz
        self.samples = 0
        self.stats: LiveStats | None = None
        self.t0 = time.monotonic()
        self.last_draw = 0.0

    def __enter__(self) -> RichRunDisplay:
        from rich.live import Live

        self.live = Live(self._render(), console=self.console, refresh_per_second=4)
        self.live.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        self.live.update(self._render())
        self.live.__exit__(None, None, None)

    def update(self, chunk: Chunk, samples: int, stats: LiveStats) -> None:
        self.samples, self.stats = samples, stats
        now = time.monotonic()
        if now - self.last_draw >= 0.2:
            self.last_draw = now
            self.live.update(self._render())

    def _render(self) -> Group:
        from rich.console import Group
        from rich.progress_bar import ProgressBar
        from rich.table import Table
        from rich.text import Text

        recorded_s = self.samples / self.source.actual_rate_hz
        wall_s = time.monotonic() - self.t0
        head = Text.assemble(
            (f"run {self.run.id}", "bold"),
            f"  {recorded_s:7.1f} / {self.total_s:.1f} s recorded  ",
            f"{self.samples:,} samples/channel  wall {wall_s:.1f} s",
        )
        bar = ProgressBar(total=max(self.source.total_samples, 1), completed=self.samples, width=60)
        table = Table(box=None, pad_edge=False)
        for column in ("channel", "peak m/s^2", "RMS m/s^2", "clipping"):
            table.add_column(column, justify="left" if column == "channel" else "right")
        for i, name in enumerate(self.names):
            peak = rms = "-"
            clip = ""
            if self.stats is not None and self.source.channels[i].role == "length":
                peak = f"{100 * self.stats.last[i]:.2f} cm now"  # a cable length, not an accel.
                clip = "ok" if not self.stats.overload_reads[i] else "[bold red]OVERLOAD[/]"
            elif self.stats is not None:
                peak, rms = f"{self.stats.peak_m_s2[i]:.3f}", f"{self.stats.rms_m_s2[i]:.3f}"
                reads = int(self.stats.overload_reads[i])
                clip = f"[bold red]OVERLOAD in {reads} reads[/]" if reads else "ok"
            table.add_row(name, peak, rms, clip)
        line = Table.grid()  # a bare ProgressBar ends without a line break
        line.add_row(bar)
        return Group(head, line, table)


def _interactive() -> bool:
    return sys.stdin.isatty()


def _confirmer(yes: bool) -> Any:
    if yes:
        return None

    def confirm(message: str) -> bool:
        if not _interactive():
            raise AptmdError(f"{message} -- cannot ask (no terminal); pass --yes to go ahead")
        return typer.confirm(message, default=True)

    return confirm


def _report(st: State, result: RecordResult) -> None:
    where = f" -> {result.path}" if result.path is not None else ""
    st.info(f"{result.run_id}: {result.status}, {result.samples:,} samples per channel{where}")
    for warning in result.warnings:
        st.warn(f"{result.run_id}: {warning}")
    if result.kept is not None:
        st.info(
            f"{result.run_id}: the damaged journal is kept in {result.kept}; remove it once "
            "the raw run and the journal are backed up"
        )


@app.command()
def acquire(
    ctx: typer.Context,
    campaign: Annotated[str, typer.Argument(help="Campaign file or id under campaigns/.")],
    run: Annotated[
        list[str] | None, typer.Option("--run", help="Record only this run (repeatable).")
    ] = None,
    backend: Annotated[
        Backend | None, typer.Option(help="Override the campaign's acquisition backend.")
    ] = None,
    replace: Annotated[
        bool, typer.Option("--replace", help="Record again runs already in raw/ (confirmed).")
    ] = False,
    realtime: Annotated[
        bool, typer.Option("--realtime", help="Pace the virtual stand by the wall clock.")
    ] = False,
    note: Annotated[str, typer.Option(help="A note stored in each recorded run's metadata.")] = "",
    yes: Annotated[
        bool, typer.Option("--yes", "-y", help="Never prompt (scripts, CI): assume yes.")
    ] = False,
    recover: Annotated[
        bool,
        typer.Option("--recover", help="Finalise journals left by an interrupted recording."),
    ] = False,
    salvage: Annotated[
        bool,
        typer.Option(
            "--salvage",
            help="With --recover: also finalise a journal damaged in its middle, keeping the "
            "intact records before and after the damage (a partial run stating each gap).",
        ),
    ] = False,
) -> None:
    """Record a campaign's runs into raw/ from NI-DAQmx hardware or the virtual stand.

    Every chunk read is journalled and fsynced before the next read; Ctrl-C, SIGTERM or a
    driver error keep what was read as a partial run. Runs already recorded are skipped.

    Example: aptmd acquire campaigns/paper-5hz.toml --backend virtual --yes
    """
    from pipeline.stages import acquire as stage

    if salvage and not recover:
        raise typer.BadParameter("--salvage goes with --recover", param_hint="--salvage")
    st = state(ctx)
    camp = st.campaign(campaign)
    layout = st.layout()
    if recover:
        results = stage.recover(layout, camp, salvage=salvage)
        if not results:
            st.info(f"{camp.id}: no interrupted recording to recover")
        declared = {r.id for r in camp.runs}
        for result in results:
            _report(st, result)
            if result.path is not None and result.run_id not in declared:
                st.warn(
                    f"{result.run_id}: the campaign declares no run {result.run_id!r}: add a "
                    f"run with id = {result.run_id!r} to {camp.path} to process it"
                )
        return
    summary = stage.acquire(
        layout,
        camp,
        run_ids=run or None,
        backend=backend.value if backend is not None else None,
        replace=replace,
        realtime=realtime,
        note=note,
        confirm=_confirmer(yes),
        display=RichRunDisplay if st.show_progress else None,
        on_message=st.info,
        on_result=lambda result: _report(st, result),
    )
    if summary.stopped is not None:
        typer.echo(f"Error: {summary.stopped}", err=True)
        # stopped by a signal: 128 + its number (Ctrl-C 130, SIGTERM 143), as every command
        raise typer.Exit(128 + (summary.signum or 2) if summary.interrupted else 1)
