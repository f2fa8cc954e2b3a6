"""``aptmd run``: every stage, incrementally, for the given (default: all) campaigns."""

from __future__ import annotations

import json
import logging
import os
from collections import Counter
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from pipeline.cli.app import State, app, one_line, state
from pipeline.cli.progress import steps_bar

if TYPE_CHECKING:  # the command imports the pipeline when it runs (a quick --help)
    from pipeline.stages.run import StepResult


def _campaign_paths(st: State, campaigns: list[str]) -> list[Path]:
    from pipeline.config import resolve_campaign
    from pipeline.errors import ConfigError

    if campaigns:
        return [resolve_campaign(c, st.root) for c in campaigns]
    found = sorted((st.root / "campaigns").glob("*.toml"))
    if not found:
        raise ConfigError(f"{st.root / 'campaigns'}: no campaign files (*.toml) to run")
    return found


def _tally(steps: list[StepResult]) -> str:
    """How many steps ended each way: ``9 done, 17 skipped``."""
    counts = Counter(s.status for s in steps)
    order = ("done", "skipped", "blocked", "failed")
    return ", ".join(f"{counts[k]} {k}" for k in order if counts[k]) or "nothing to do"


def _shown(path: str) -> str:
    """A path relative to the working folder when it lies inside it."""
    try:
        return str(Path(path).relative_to(Path.cwd()))
    except ValueError:
        return path


@app.command()
def run(
    ctx: typer.Context,
    campaigns: Annotated[
        list[str] | None,
        typer.Argument(help="Campaign files or ids under campaigns/ (default: all of them)."),
    ] = None,
    jobs: Annotated[
        int, typer.Option("--jobs", "-j", min=0, help="Worker processes (0: one per core).")
    ] = 1,
    scheduler: Annotated[
        str | None, typer.Option(help="Address of a Dask scheduler (tcp://host:8786).")
    ] = None,
    force: Annotated[bool, typer.Option(help="Redo every step, changed or not.")] = False,
    acquire: Annotated[
        bool,
        typer.Option(
            "--acquire",
            help="Record missing runs on NI hardware when the campaign names the daqmx backend.",
        ),
    ] = False,
    wait: Annotated[
        float, typer.Option(help="Seconds to wait for another aptmd run on the same campaign.")
    ] = 0.0,
    check: Annotated[
        bool,
        typer.Option(
            help="Regenerate into a temporary folder and fail when a committed report differs."
        ),
    ] = False,
    verify: Annotated[
        bool,
        typer.Option(
            help="Read and hash every input and output in full (not only those whose size, "
            "times or inode changed) and rebuild the derived ones that are damaged."
        ),
    ] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print a JSON summary.")] = False,
) -> None:
    """Run acquire/ingest, simulate, process and report, doing only what changed.

    Each step records the hashes of what it consumed and wrote in processed/<id>/manifest.json;
    a step whose inputs are unchanged and whose outputs are the bytes it wrote is skipped (a
    derived file changed or damaged since is rebuilt; a changed raw file is refused). Exit
    status 1 when any campaign failed (the others still complete).

    Example: aptmd run paper-5hz --jobs 2
    """
    from pipeline.stages.check import check_reports
    from pipeline.stages.run import run_pipeline

    if not wait >= 0:  # NaN too; a negative timeout would wait for ever, unasked
        raise typer.BadParameter(
            f"{wait:g}: must be a number of seconds >= 0 (inf waits as long as it takes)",
            param_hint="--wait",
        )
    from pipeline.errors import AptmdError

    st = state(ctx)
    try:
        paths = _campaign_paths(st, campaigns or [])
    except AptmdError as exc:  # a script reading --json gets JSON, as for any other failure
        if as_json:
            typer.echo(json.dumps({"ok": False, "error": str(exc), "campaigns": []}, indent=2))
        raise
    jobs = jobs or os.cpu_count() or 1
    if check:
        problems, notes = check_reports(paths, st.root, jobs=jobs, scheduler=scheduler)
        for line in notes:
            st.info(line)
        for line in problems:
            typer.echo(f"Error: {line}", err=True)
        if problems:
            raise typer.Exit(1)
        st.info(f"reports are up to date ({len(paths)} campaign(s) regenerated and compared)")
        return
    if st.verbosity > 0:
        logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")

    with steps_bar(st.show_progress and not as_json and st.verbosity == 0) as bar:  # -v logs

        def on_step(cid: str, item: StepResult) -> None:
            if not as_json and st.verbosity >= 0:
                extra = f" in {item.seconds:.2f} s" if item.status == "done" else ""
                typer.echo(f"{cid}: {item.key:<18} {item.status:<8} {item.reason}{extra}")
            if bar and item.status in ("done", "skipped", "failed"):
                bar.step_ended()

        results = run_pipeline(
            paths,
            st.root,
            jobs=jobs,
            scheduler=scheduler,
            force=force,
            acquire_hardware=acquire,
            wait_s=wait,
            verify=verify,
            on_step=on_step,
            on_plan=bar.planned if bar else None,
        )
    if as_json:
        doc = {
            "ok": all(r.status == "ok" for r in results),
            "campaigns": [r.as_dict() for r in results],
        }
        typer.echo(json.dumps(doc, indent=2))
        for r in results:  # on stderr too: the one line a person or a timer's log reads
            if r.status != "ok":
                typer.echo(f"Error: {r.id}: {one_line(r.error)}", err=True)
    else:
        for r in results:
            if r.steps or r.status == "ok":  # a campaign that failed before any step: its error
                st.info(f"{r.id}: {_tally(r.steps)}")
            if r.status == "ok":
                wrote = any(s.key == "report" and s.status == "done" for s in r.steps)
                for path in r.reports:
                    st.info(f"{r.id}: {'wrote' if wrote else 'up to date'} {_shown(path)}")
            else:
                typer.echo(f"Error: {r.id}: {one_line(r.error)}", err=True)
    if any(r.status != "ok" for r in results):
        raise typer.Exit(1)
