"""``aptmd run``: every stage for many campaigns, incremental, parallel, safe to schedule.

For each campaign, under a lock: record missing runs (virtual stand, or hardware when asked),
ingest declared sources, simulate, process, report. Each wave is planned after the previous one
ran (:mod:`pipeline.stages.plan`), so a step whose inputs did not change is skipped and the
summary says why. Steps of one wave, over all campaigns, run serially, in a process pool
(``jobs``) or on a Dask cluster (``scheduler``). A failing campaign is reported and the others
complete.
"""

from __future__ import annotations

import logging
import pickle
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pipeline.atomic import write_bytes_atomic
from pipeline.config import Campaign, load_campaign
from pipeline.errors import AptmdError, StageError
from pipeline.incremental import Manifest, output_records
from pipeline.layout import Layout
from pipeline.stages.plan import WAVES, Notice, Step, early_steps, plan_wave, why
from pipeline.stages.pool import Mapper, executor

log = logging.getLogger("aptmd.run")
SAVE_EVERY_S = 1.0  # a manifest is saved this often while steps finish (and after each wave)


@dataclass
class StepResult:
    key: str
    status: str  # done | skipped | blocked | failed
    reason: str
    seconds: float = 0.0
    outputs: list[str] = field(default_factory=list)
    started_s: float | None = None  # when the step began, from the start of the run


@dataclass
class CampaignResult:
    id: str
    path: str
    status: str = "ok"  # ok | failed
    error: str | None = None
    steps: list[StepResult] = field(default_factory=list)
    reports: list[str] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "path": self.path,
            "status": self.status,
            "error": self.error,
            "reports": self.reports,
            "steps": [s.__dict__ for s in self.steps],
        }


def execute_step(step: Step) -> tuple[str, float, dict[str, Any], float]:
    """Run one step (in this process, a pool worker or a Dask worker); return its key, its
    duration, the hash records of the files it wrote (hashed here, in parallel, rather than
    by the planner of the next wave) and when it began (``time.time()``).

    Raises the stage's error, which the caller records against the campaign.
    """
    began = time.time()
    started = time.perf_counter()
    campaign = load_campaign(step.campaign_path)
    layout = Layout(step.root)
    run_ids = [step.run_id] if step.run_id else None
    if step.kind == "acquire":
        from pipeline.stages.acquire import acquire

        summary = acquire(layout, campaign, run_ids=run_ids, backend=step.backend)
        failed = [r for r in summary.recorded if r.error is not None]
        if failed:
            raise StageError(f"{step.key}: {failed[0].error}")
        if summary.stopped:
            raise StageError(f"{step.key}: {summary.stopped}")
    elif step.kind == "ingest":
        from pipeline.stages.ingest import ingest_campaign

        ingest_campaign(campaign, layout, run_ids=run_ids)
    elif step.kind == "simulate":
        from pipeline.stages.simulate import simulate_campaign

        simulate_campaign(campaign, layout, run_ids=run_ids, studies=False)
    elif step.kind == "studies":
        from pipeline.stages.simulate import simulate_studies

        simulate_studies(campaign, layout)
    elif step.kind == "clean":
        from pipeline.stages.process import process_run

        run = campaign.run(step.run_id)
        data = process_run(
            campaign,
            run,
            layout.raw_run(campaign.id, run.id),
            layout.clean_run(campaign.id, run.id),
        )
        write_bytes_atomic(layout.clean_summary(campaign.id, run.id), pickle.dumps(data))
    elif step.kind == "process":
        _write_tables(campaign, layout)
    elif step.kind == "figures":
        from pipeline.report.cache import build_run_figures

        build_run_figures(campaign, layout, step.run_id)
    elif step.kind == "campaign-figures":
        from pipeline.report.cache import build_campaign_figures

        build_campaign_figures(campaign, layout)
    elif step.kind == "report":
        from pipeline.stages.report import report_campaign

        report_campaign(campaign, layout, formats=("html", "pdf"), kept_figures=True)
    else:  # pragma: no cover - plan.py only makes the kinds above
        raise StageError(f"unknown step kind {step.kind!r}")
    written = output_records(step.outputs)
    return step.key, time.perf_counter() - started, written, began


def _write_tables(campaign: Campaign, layout: Layout) -> None:
    """The campaign tables from the per-run summaries the clean steps left."""
    from pipeline.stages.process_tables import write_campaign_tables

    done, paths, skipped = [], [], []
    for run in campaign.runs:
        summary = layout.clean_summary(campaign.id, run.id)
        if not summary.exists():
            skipped.append(f"{run.id}: no raw file; acquire or ingest it first")
            continue
        done.append(pickle.loads(summary.read_bytes()))
        paths.append(layout.clean_run(campaign.id, run.id))
    if not done:
        raise StageError(
            f"campaign {campaign.id!r}: no raw runs under "
            f"{layout.raw_dir(campaign.id)}; acquire or ingest them first"
        )
    write_campaign_tables(campaign, layout, done, paths, skipped)


@contextmanager
def campaign_lock(layout: Layout, campaign_id: str, wait_s: float) -> Iterator[None]:
    """One aptmd run per campaign at a time: the second waits ``wait_s`` then gives up."""
    from filelock import FileLock, Timeout

    path = layout.lock(campaign_id)
    path.parent.mkdir(parents=True, exist_ok=True)
    lock = FileLock(path, timeout=wait_s)
    try:
        lock.acquire()
    except Timeout:
        raise StageError(
            f"campaign {campaign_id!r} is being processed by another aptmd process (lock "
            f"{path}); wait for it to finish, or pass --wait SECONDS"
        ) from None
    try:
        yield
    finally:
        lock.release()


def _sweep(layout: Layout, cid: str) -> None:
    """Remove the temporary files an aptmd killed while writing left in the campaign's folders
    (under the campaign's lock, so no aptmd run is writing them)."""
    from pipeline.atomic import remove_stale_temporaries

    folders = ((layout.raw_dir(cid), False), (layout.processed_dir(cid), True),
               (layout.reports_dir(cid), False))  # fmt: skip
    for folder, recursive in folders:
        count, size = remove_stale_temporaries(folder, recursive=recursive)
        if count:
            log.info("%s: removed %d temporary file(s) of %.1f MB left by a killed process in %s",
                     cid, count, size / 1e6, folder)  # fmt: skip


def run_pipeline(
    campaign_paths: Iterable[Path],
    root: Path,
    *,
    jobs: int = 1,
    scheduler: str | None = None,
    force: bool = False,
    acquire_hardware: bool = False,
    wait_s: float = 0.0,
    on_step: Callable[[str, StepResult], None] | None = None,
    on_wave: Callable[[str, int], None] | None = None,
) -> list[CampaignResult]:
    """Run every stage for each campaign; return one result per campaign (never raises for
    a campaign's failure: it is recorded in its result).

    ``on_wave(wave, steps)`` is told how many steps a wave will run, once it is planned;
    ``on_step(campaign_id, result)`` of each step as it ends (and of each skipped one).
    """
    began = time.time()
    layout = Layout(root)
    results: dict[str, CampaignResult] = {}
    campaigns: dict[str, Campaign] = {}
    manifests: dict[str, Manifest] = {}
    with ExitStack() as stack:
        for path in campaign_paths:
            result = CampaignResult(id=Path(path).stem, path=str(path))
            try:
                campaign = load_campaign(path)
                result.id = campaign.id
                if campaign.id in campaigns:
                    raise StageError(f"{path}: campaign id {campaign.id!r} is used twice")
                stack.enter_context(campaign_lock(layout, campaign.id, wait_s))
                _sweep(layout, campaign.id)
            except AptmdError as exc:
                result.status, result.error = "failed", str(exc)
                results[f"{path}"] = result
                continue
            campaigns[campaign.id] = campaign
            manifests[campaign.id] = Manifest(layout.manifest(campaign.id))
            results[campaign.id] = result
        mapper = stack.enter_context(executor(jobs, scheduler))
        early: dict[str, set[str]] = {cid: set() for cid in campaigns}
        for wave in WAVES:
            try:
                _run_wave(
                    wave,
                    campaigns,
                    layout,
                    manifests,
                    results,
                    mapper,
                    force,
                    acquire_hardware,
                    on_step,
                    on_wave,
                    began,
                    early,
                )
            finally:  # interrupted too: the steps that finished are not redone next time
                for manifest in manifests.values():
                    manifest.save()
        for cid in campaigns:
            if results[cid].status == "ok":
                results[cid].reports = [
                    str(p) for p in (layout.report_html(cid), layout.report_pdf(cid)) if p.exists()
                ]
    return list(results.values())


def _run_wave(
    wave: str,
    campaigns: dict[str, Campaign],
    layout: Layout,
    manifests: dict[str, Manifest],
    results: dict[str, CampaignResult],
    mapper: Mapper,
    force: bool,
    acquire_hardware: bool,
    on_step: Callable[[str, StepResult], None] | None,
    on_wave: Callable[[str, int], None] | None,
    began: float,
    early: dict[str, set[str]],
) -> None:
    """Run one wave's steps, and the next wave's steps that become ready within it
    (``plan.early_steps``; their keys are added to ``early``, which later waves leave out)."""

    def note(cid: str, item: StepResult) -> None:
        results[cid].steps.append(item)
        log.info("%s: %s %s (%s)", cid, item.key, item.status, item.reason)
        if on_step:
            on_step(cid, item)

    running: dict[str, set[str]] = {cid: set() for cid in campaigns}
    reasons: dict[Step, str] = {}

    def planned(cid: str, steps: list[Step], notices: list[Notice]) -> list[Step]:
        for n in notices:
            note(cid, _notice(n))
        for step in steps:
            reasons[step] = why(step, manifests[cid], force)
            running[cid].add(step.key)
        return steps

    def ready(cid: str) -> list[Step]:
        """The next wave's steps of campaign ``cid`` that can start now."""
        if results[cid].status != "ok":
            return []
        steps, notices = early_steps(
            wave, campaigns[cid], layout, manifests[cid], running[cid], early[cid], force=force
        )
        early[cid].update(s.key for s in steps)
        early[cid].update(n.key for n in notices)
        return planned(cid, steps, notices)

    todo: list[Step] = []
    for cid, campaign in campaigns.items():
        if results[cid].status != "ok":
            continue
        steps, notices = plan_wave(
            wave,
            campaign,
            layout,
            manifests[cid],
            acquire_hardware=acquire_hardware,
            force=force,
            planned=early[cid],
        )
        todo.extend(planned(cid, steps, notices))
    for cid in campaigns:
        todo.extend(ready(cid))
    total = len(todo)
    if on_wave:
        on_wave(wave, total)
    saved, unsaved = time.monotonic(), set()
    work = mapper(execute_step, todo)
    for step, outcome in work:
        cid = step.campaign_id
        running[cid].discard(step.key)
        if isinstance(outcome, BaseException):
            message = _failure(outcome)
            note(cid, StepResult(step.key, "failed", message))
            results[cid].status = "failed"
            results[cid].error = f"{step.key}: {message}"
            manifests[cid].forget(step.key)
            continue
        _, seconds, written, started = outcome
        manifests[cid].remember(written)
        manifests[cid].record(step.key, step.inputs, list(step.outputs))
        unsaved.add(cid)
        if time.monotonic() - saved >= SAVE_EVERY_S:  # a killed run keeps most of a long wave
            for name in unsaved:
                manifests[name].save()
            saved, unsaved = time.monotonic(), set()
        outputs = [str(p) for p in step.outputs]
        at = round(started - began, 3)
        note(cid, StepResult(step.key, "done", reasons[step], round(seconds, 3), outputs, at))
        more = ready(cid)
        for follow in more:  # the campaign's tables, figures and report go first: they are
            work.add(follow, first=follow.run_id is None)  # the longest, and end the campaign
        if more and on_wave:
            total += len(more)
            on_wave(wave, total)


def _failure(exc: BaseException) -> str:
    """A failed step's message: the stage's own error, or what happened to the worker."""
    from concurrent.futures.process import BrokenProcessPool

    if isinstance(exc, AptmdError):
        return str(exc)
    if isinstance(exc, BrokenProcessPool):
        return (
            "a worker process died (killed by the system, out of memory?) before this step "
            "finished; the steps that did finish are kept: run aptmd run again"
        )
    return f"{type(exc).__name__}: {exc}"


def _notice(n: Notice) -> StepResult:
    return StepResult(n.key, n.status, n.reason)
