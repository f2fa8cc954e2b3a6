"""``aptmd run``: the step graph of many campaigns, incremental, parallel, safe to schedule.

Each campaign is locked and declares its steps (:mod:`pipeline.stages.plan`); one
:class:`graphlib.TopologicalSorter` over all of them says which steps are ready. A ready step's
fingerprint is taken from what it reads as it is now; a step whose fingerprint is the one the
campaign's manifest recorded, and whose outputs exist, is skipped. The others run in this
process, in a process pool (``jobs``) or on a Dask cluster (``scheduler``), as
:class:`concurrent.futures.Executor` futures. A failing campaign is reported and the others
complete.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import (
    FIRST_COMPLETED,
    BrokenExecutor,
    Executor,
    Future,
    ProcessPoolExecutor,
    wait,
)
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field
from graphlib import TopologicalSorter
from multiprocessing.context import BaseContext
from pathlib import Path
from typing import ParamSpec, TypeVar

from pipeline.atomic import cannot_write_here, remove_stale_temporaries
from pipeline.config import Campaign, load_campaign
from pipeline.errors import (
    AptmdError,
    StageError,
    os_error_message,
    out_of_memory,
    out_of_memory_message,
)
from pipeline.incremental import Manifest, output_records
from pipeline.layout import Layout
from pipeline.stages import worker
from pipeline.stages.plan import RECORD, Step, campaign_steps, fingerprint_of

log = logging.getLogger("aptmd.run")
SAVE_EVERY_S = 1.0  # a manifest is saved this often while steps finish (and at the end)
Outcome = tuple[float, dict[str, dict[str, object]], float]
P = ParamSpec("P")
T = TypeVar("T")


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

    def as_dict(self) -> dict[str, object]:
        return {"id": self.id, "path": self.path, "status": self.status, "error": self.error,
                "reports": self.reports, "steps": [s.__dict__ for s in self.steps]}  # fmt: skip


def execute(step: Step) -> Outcome:
    """Run one step (here, in a pool worker or a Dask worker); return its duration, the hash
    records of the files it wrote (hashed where they were written) and when it began."""
    began = time.time()  # one clock for the start and the duration: a step's end is theirs
    step.function()(step.campaign, Layout(step.root), step.run_id, **step.options)
    return time.time() - began, output_records(step.writes), began


@contextmanager
def campaign_lock(layout: Layout, campaign_id: str, wait_s: float) -> Iterator[None]:
    """One aptmd run per campaign at a time: the second waits ``wait_s`` then gives up."""
    from filelock import FileLock, Timeout

    path = layout.lock(campaign_id)
    path.parent.mkdir(parents=True, exist_ok=True)
    lock = FileLock(path, timeout=wait_s)
    try:
        lock.acquire()
    except Timeout:  # a TimeoutError, so an OSError: first
        raise StageError(
            f"campaign {campaign_id!r} is being processed by another aptmd process (lock "
            f"{path}); wait for it to finish, or pass --wait SECONDS"
        ) from None
    except OSError as exc:
        if not cannot_write_here(exc, path.parent):
            raise
        # nothing can be written in processed/ (read-only), by this process or by another
        # through this lock: a run with nothing to do succeeds, a step that must write fails
        log.info("%s: %s cannot be created (%s); going on without it", campaign_id, path, exc)
        yield
        return
    try:
        yield
    finally:
        lock.release()


def _sweep(layout: Layout, cid: str) -> None:
    """Remove the temporary files an aptmd killed while writing left in the campaign's folders
    (under the campaign's lock, so no aptmd run is writing them)."""
    folders = ((layout.raw_dir(cid), False), (layout.processed_dir(cid), True),
               (layout.reports_dir(cid), False))  # fmt: skip
    for folder, recursive in folders:
        count, size = remove_stale_temporaries(folder, recursive=recursive)
        if count:
            log.info("%s: removed %d temporary file(s) of %.1f MB left by a killed process in %s",
                     cid, count, size / 1e6, folder)  # fmt: skip


class _Here(Executor):
    """Each step in this process, as it is submitted (Ctrl-C goes through)."""

    def submit(self, fn: Callable[P, T], /, *args: P.args, **kwargs: P.kwargs) -> Future[T]:
        future: Future[T] = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except Exception as exc:  # recorded against its campaign, the others go on
            future.set_exception(exc)
        return future


class _Pool(Executor):
    """A process pool of ``jobs`` workers, started when the first step is submitted (a run
    with nothing to do starts none). Its fork server imports the steps' libraries once
    (``worker_imports``); on Windows the workers are spawned fresh interpreters."""

    def __init__(self, jobs: int) -> None:
        self.jobs = jobs
        self.pool: ProcessPoolExecutor | None = None

    def submit(self, fn: Callable[P, T], /, *args: P.args, **kwargs: P.kwargs) -> Future[T]:
        if self.pool is None:
            if "forkserver" in multiprocessing.get_all_start_methods():
                server = multiprocessing.get_context("forkserver")
                server.set_forkserver_preload(["pipeline.stages.worker_imports"])
                _start_server()
                ctx: BaseContext = server
            else:
                ctx = multiprocessing.get_context("spawn")
            names = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
            saved = {name: os.environ.get(name) for name in names}
            os.environ.update(dict.fromkeys(names, "1"))  # the pool already uses the cores
            try:
                pool = ProcessPoolExecutor(self.jobs, mp_context=ctx, initializer=worker.init)
                pool.submit(int).result()  # the workers start with this environment
                self.pool = pool
            finally:
                for name, value in saved.items():
                    if value is None:
                        del os.environ[name]
                    else:
                        os.environ[name] = value
        return self.pool.submit(worker.call, fn, *args, **kwargs)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=wait, cancel_futures=cancel_futures)


def _start_server() -> None:
    """Start the fork server and multiprocessing's resource tracker with SIGHUP ignored (the
    tracker ignores SIGINT and SIGTERM itself): when the terminal closes, the workers unwind
    their steps and these helpers end with the run instead of dying noisily first."""
    import signal
    import threading
    from multiprocessing import forkserver

    hangup = getattr(signal, "SIGHUP", None)
    if threading.current_thread() is not threading.main_thread():
        hangup = None
    previous = signal.signal(hangup, signal.SIG_IGN) if hangup else None
    sys.warnoptions.append(worker.TRACKER_QUIET)  # passed to the tracker's interpreter
    try:
        forkserver.ensure_running()  # starts the resource tracker first
    finally:
        sys.warnoptions.remove(worker.TRACKER_QUIET)
        if hangup:
            signal.signal(hangup, previous)


@contextmanager
def executor(jobs: int = 1, scheduler: str | None = None) -> Iterator[tuple[Executor, int]]:
    """Where steps run, and how many at once: here, a process pool, or a Dask cluster."""
    if scheduler:
        try:
            from distributed import Client
        except ImportError:
            raise StageError("--scheduler needs Dask: pip install 'aptmd[dask]'") from None
        try:
            client = Client(scheduler, timeout="10s")  # type: ignore[no-untyped-call]
        except (OSError, TimeoutError) as exc:
            raise StageError(f"cannot reach the Dask scheduler at {scheduler} ({exc})") from None
        except ValueError as exc:  # not an address at all (Dask's own parser says why)
            raise StageError(
                f"--scheduler {scheduler!r}: not a Dask scheduler address ({exc}); give the "
                "scheduler's address, such as tcp://127.0.0.1:8786"
            ) from None
        with client:
            threads = sum(client.nthreads().values())  # type: ignore[no-untyped-call]
            yield client.get_executor(pure=False), max(1, threads)  # type: ignore[no-untyped-call]
        return
    if jobs <= 1:
        yield _Here(), 1
        return
    pool = _Pool(jobs)
    try:
        yield pool, jobs
    except BaseException:  # interrupted: the queued steps must not run on
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def run_pipeline(
    campaign_paths: Iterable[Path],
    root: Path,
    *,
    jobs: int = 1,
    scheduler: str | None = None,
    force: bool = False,
    acquire_hardware: bool = False,
    wait_s: float = 0.0,
    verify: bool = False,
    on_step: Callable[[str, StepResult], None] | None = None,
    on_plan: Callable[[int], None] | None = None,
) -> list[CampaignResult]:
    """Run every campaign's step graph; return one result per campaign (never raises for a
    campaign's failure: it is recorded in its result). ``verify``: hash every input and output
    in full instead of trusting the hashes cached by stat. ``on_plan(steps)`` is told how many
    steps there are once they are declared, ``on_step(campaign_id, result)`` of each step as
    it ends (or is skipped, or cannot run)."""
    began = time.time()
    layout = Layout(root)
    results: dict[str, CampaignResult] = {}
    manifests: dict[str, Manifest] = {}
    graph: dict[Step, set[Step]] = {}

    def note(cid: str, item: StepResult) -> None:
        results[cid].steps.append(item)
        log.info("%s: %s %s (%s)", cid, item.key, item.status, item.reason)
        if on_step:
            on_step(cid, item)

    with ExitStack() as stack:
        for path in campaign_paths:
            result = CampaignResult(id=Path(path).stem, path=str(path))
            try:
                campaign = load_campaign(path)
                result.id = campaign.id
                if campaign.id in manifests:
                    raise StageError(f"{path}: campaign id {campaign.id!r} is used twice")
                stack.enter_context(campaign_lock(layout, campaign.id, wait_s))
                _sweep(layout, campaign.id)
                steps, notices = campaign_steps(campaign, layout, acquire_hardware)
            except AptmdError as exc:
                result.status, result.error = "failed", str(exc)
                results[str(path)] = result
                continue
            results[campaign.id] = result
            manifests[campaign.id] = Manifest(layout.manifest(campaign.id), verify=verify)
            for n in notices:
                note(campaign.id, StepResult(n.key, n.status, n.reason))
            writers = {path: step for step in steps for path in step.writes}
            graph.update({s: {writers[p] for p in s.reads if p in writers} for s in steps})
        if on_plan:
            on_plan(len(graph))
        pool, places = stack.enter_context(executor(jobs, scheduler))
        try:
            _run_graph(graph, pool, places, manifests, results, note, force, began)
        finally:  # interrupted too: the steps that finished are not redone next time
            for manifest in manifests.values():
                manifest.save()
    for cid, result in results.items():
        if result.status == "ok":
            made = (layout.report_html(cid), layout.report_pdf(cid))
            result.reports = [str(p) for p in made if p.exists()]
    return list(results.values())


def _run_graph(
    graph: dict[Step, set[Step]],
    pool: Executor,
    places: int,
    manifests: dict[str, Manifest],
    results: dict[str, CampaignResult],
    note: Callable[[str, StepResult], None],
    force: bool,
    began: float,
) -> None:
    """Start each ready step (or skip it) as places free up, until every step has ended."""
    sorter = TopologicalSorter(graph)
    sorter.prepare()
    ready: list[Step] = []
    running: dict[Future[Outcome], tuple[Step, dict[str, object], str]] = {}
    saved = time.monotonic()
    while sorter.is_active():
        ready = sorted([*ready, *sorter.get_ready()], key=lambda s: s.rank, reverse=True)
        while ready and len(running) < places:
            step = ready.pop()
            cid, manifest = step.campaign.id, manifests[step.campaign.id]
            if results[cid].status != "ok":  # the campaign failed: none of its steps start
                sorter.done(step)
                continue
            inputs = {} if step.kind in RECORD else fingerprint_of(step, manifest)
            reason = "no raw run yet" if step.kind in RECORD else "forced"
            if step.kind not in RECORD and not force:
                stale = manifest.why_stale(step.key, inputs, list(step.writes))
                if stale is None:
                    note(cid, StepResult(step.key, "skipped", "inputs unchanged"))
                    sorter.done(step)
                    continue
                reason = stale
            try:
                running[pool.submit(execute, step)] = (step, inputs, reason)
            except BrokenExecutor as exc:  # a worker died: the pool takes no more steps
                message = _failure(exc)
                results[cid].status, results[cid].error = "failed", f"{step.key}: {message}"
                note(cid, StepResult(step.key, "failed", message))
                sorter.done(step)
                continue
            if isinstance(pool, _Here):
                break  # the sorter may have readied a step that goes first
        if not running:
            continue
        ended, _ = wait(running, return_when=FIRST_COMPLETED)
        for future in sorted(ended, key=lambda f: running[f][0].rank):
            step, inputs, reason = running.pop(future)
            item = _ended(step, future, inputs, reason, manifests, results, began)
            if time.monotonic() - saved >= SAVE_EVERY_S:  # a killed run keeps most of its work
                for manifest in manifests.values():
                    manifest.save()
                saved = time.monotonic()
            note(step.campaign.id, item)
            sorter.done(step)


def _ended(
    step: Step,
    future: Future[Outcome],
    inputs: dict[str, object],
    reason: str,
    manifests: dict[str, Manifest],
    results: dict[str, CampaignResult],
    began: float,
) -> StepResult:
    """Record a step's outcome: in the manifest when it succeeded, against its campaign when
    it failed."""
    cid, manifest = step.campaign.id, manifests[step.campaign.id]
    try:
        seconds, written, started = future.result()
    except Exception as exc:
        message = _failure(exc)
        results[cid].status, results[cid].error = "failed", f"{step.key}: {message}"
        manifest.forget(step.key)
        return StepResult(step.key, "failed", message)
    manifest.remember(written)
    if step.kind not in RECORD:
        manifest.record(step.key, inputs, list(step.writes), written)
    outputs = [str(p) for p in step.writes]
    at = round(started - began, 3)
    return StepResult(step.key, "done", reason, round(seconds, 3), outputs, at)


def _failure(exc: BaseException) -> str:
    """A failed step's message: the stage's own error, or what happened to the worker."""
    if isinstance(exc, AptmdError):
        return str(exc)
    if out_of_memory(exc):
        return out_of_memory_message(exc)
    if isinstance(exc, OSError):
        return os_error_message(exc)  # a full disk, a read-only folder: the path and the fix
    if isinstance(exc, BrokenExecutor):
        return (
            "a worker process died (killed by the system, out of memory?) before this step "
            "finished; the steps that did finish are kept: run aptmd run again"
        )
    return f"{type(exc).__name__}: {exc}"


def remember(campaign: Campaign, layout: Layout, keys: Iterable[str]) -> str | None:
    """Record in the campaign's manifest the steps (by key) that a stage's own command
    (``aptmd process``, ``aptmd simulate``, ``aptmd report``) has just done, as ``aptmd run``
    would have, so that a following ``aptmd run`` does not redo them. Under the campaign's
    lock: while an ``aptmd run`` holds it (and will save its own manifest) nothing is
    recorded, and a note saying so is returned (else None)."""
    wanted = set(keys)
    try:
        with campaign_lock(layout, campaign.id, 0.0):
            manifest = Manifest(layout.manifest(campaign.id))
            steps, _ = campaign_steps(campaign, layout)
            for step in steps:
                if step.key in wanted and all(p.exists() for p in step.writes):
                    written = output_records(step.writes)
                    manifest.remember(written)
                    inputs = fingerprint_of(step, manifest)
                    manifest.record(step.key, inputs, list(step.writes), written)
            manifest.save()
    except StageError:
        return (
            f"not recorded in {layout.manifest(campaign.id)}: another aptmd process holds "
            f"campaign {campaign.id!r} (an aptmd run, or another command recording what it "
            "did); the next aptmd run redoes these steps"
        )
    return None


def stale_results(campaign: Campaign, layout: Layout) -> str | None:
    """Why the processed results a report would show do not follow from the raw files and the
    code as they are now (None when they do, or when no step recorded how they were made)."""
    manifest = Manifest(layout.manifest(campaign.id))
    steps, _ = campaign_steps(campaign, layout)
    for step in steps:
        if (
            step.kind not in ("simulate", "studies", "clean", "process")
            or step.key not in manifest.steps
        ):
            continue
        inputs = fingerprint_of(step, manifest)
        if not manifest.is_fresh(step.key, inputs, list(step.writes)):
            why = manifest.why_stale(step.key, inputs, list(step.writes))
            return (
                f"{step.writes[0]} does not follow from the raw files and code as they are now "
                f"({why}); run `aptmd run {campaign.id}` (step {step.key}) before the report"
            )
    return None
