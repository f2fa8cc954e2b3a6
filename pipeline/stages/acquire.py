"""The acquisition stage: record a campaign's runs into raw/, from the hardware or the virtual
stand, through the one recording path (:mod:`pipeline.acquire.recorder`).

Runs that declare a ``source`` are ingested, not acquired. A run already in raw/ is skipped
(never re-recorded) unless a replace is asked for and confirmed. Ctrl-C and SIGTERM stop the
current run cleanly (kept, marked partial) and end the stage; so does a driver error or a full
disk. :func:`recover` finalises the journals an interrupted process left behind.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from pipeline.acquire.base import Chunk, RunSource, chunk_samples
from pipeline.acquire.daqmx import DaqmxSource
from pipeline.acquire.journal import journal_is_live
from pipeline.acquire.recorder import RecordResult, record_run
from pipeline.acquire.recovery import pending_journals, recover_journal
from pipeline.acquire.virtual import VirtualSource
from pipeline.config import BACKENDS
from pipeline.config_stand import daqmx_channel_keys
from pipeline.errors import AptmdError, ConfigError, StageError
from pipeline.stages.worker import STOPS

if TYPE_CHECKING:
    from pipeline.config import Campaign, Run
    from pipeline.layout import Layout

Confirm = Callable[[str], bool]
UNPACED_READS_PER_S = 1  # the virtual stand's reads when not paced by the wall clock


class RunDisplay(Protocol):
    """What the stage tells a display while a run records (the CLI draws it with Rich)."""

    def update(self, chunk: Chunk, samples: int, stats: LiveStats) -> None: ...

    def __enter__(self) -> RunDisplay: ...

    def __exit__(self, *exc: object) -> None: ...


DisplayFactory = Callable[[Any, RunSource], RunDisplay]


class LiveStats:
    """Peak over the run so far and RMS over the last read, per channel (m/s^2)."""

    def __init__(self, names: list[str]) -> None:
        self.names = names
        self.peak_m_s2 = np.zeros(len(names))
        self.rms_m_s2 = np.zeros(len(names))
        self.overload_reads = np.zeros(len(names), dtype=int)
        self.last = np.full(len(names), np.nan)  # each channel's latest sample (a cable length)

    def add(self, chunk: Chunk) -> None:
        if chunk.samples:
            np.maximum(self.peak_m_s2, np.abs(chunk.data).max(axis=1), out=self.peak_m_s2)
            self.rms_m_s2 = np.sqrt(np.mean(chunk.data**2, axis=1))
            self.last = chunk.data[:, -1].copy()
        for index in chunk.overloaded:
            self.overload_reads[index] += 1


@dataclass
class AcquireSummary:
    """What the stage did: recorded runs, skipped runs (with the reason), and why it stopped."""

    recorded: list[RecordResult] = field(default_factory=list)
    skipped: list[tuple[str, str]] = field(default_factory=list)
    stopped: str | None = None  # set when an interruption or an error ended the stage early
    interrupted: bool = False
    signum: int | None = None  # the signal that interrupted it


class StopEvent(threading.Event):
    """The recording's stop request, with the signal that made it (None: not a signal)."""

    signum: int | None = None


def acquired_runs(campaign: Campaign, run_ids: list[str] | None = None) -> list[Any]:
    """The runs to record: the given ids (checked), or every run without a ``source``."""
    if not run_ids:
        return [run for run in campaign.runs if run.source is None and run.has_damper_setting]
    runs = []
    for rid in run_ids:
        run = campaign.run(rid)
        if run.source is not None:
            raise ConfigError(
                f"{campaign.path}: run {rid!r} is recorded elsewhere (source = {run.source}); "
                f"ingest it with `aptmd ingest {campaign.id} --run {rid}`"
            )
        if not run.has_damper_setting:
            raise ConfigError(
                f"{campaign.path}: run {rid!r} has no damper setting (no length_m, pendulum "
                'not "absent" or "locked"), so it is foreign data; ingest its recording with '
                f"`aptmd ingest {campaign.id} --run {rid} FILE`, or give it length_m = ..."
            )
        runs.append(run)
    return runs


def open_source(
    campaign: Campaign, run: Run, *, backend: str | None = None, realtime: bool = False
) -> RunSource:
    """Configure one run's source: the NI-DAQmx task or the virtual stand."""
    name = backend or campaign.acquisition.backend
    if name not in BACKENDS:
        raise ConfigError(f"backend {name!r}: expected one of {', '.join(BACKENDS)}")
    from pipeline.stages.simulation_files import require_stand

    if name == "daqmx":
        for ch in campaign.acquisition.channels:
            for key in daqmx_channel_keys(ch):
                if getattr(ch, key) is None:
                    raise ConfigError(
                        f"{campaign.path}: acquisition channel {ch.name!r} has no {key}; the "
                        "daqmx backend needs it (add it, or use --backend virtual)"
                    )
        if run.policy is None:
            return DaqmxSource(campaign, run)
        _check_actuator_output(campaign, run)
        require_stand(campaign, f"run {run.id!r}'s policy has no model to tune the length with")
    else:
        require_stand(campaign, "the virtual stand has no model to simulate the run with")
    if run.policy is not None:
        from pipeline.acquire.controlled import controlled_source

        return controlled_source(campaign, run, name, realtime=realtime)
    # Unpaced, the virtual stand hands over a second per read instead of the hardware's tenth:
    # its samples do not depend on the chunk size, and each read costs a journal fsync.
    assert campaign.acquisition.sample_rate_hz is not None  # a campaign that records
    rate_hz = float(campaign.acquisition.sample_rate_hz)
    chunk = None if realtime else chunk_samples(rate_hz, UNPACED_READS_PER_S)
    return VirtualSource(campaign, run, realtime=realtime, chunk=chunk)


def _check_actuator_output(campaign: Campaign, run: Run) -> None:
    """A run with a policy on hardware writes its command to [acquisition.actuator]'s output
    (checked here too: ``--backend daqmx`` may override a virtual campaign's backend)."""
    actuator = campaign.acquisition.actuator
    missing = [k for k in ("physical_channel", "volts_per_m") if getattr(actuator, k, None) is None]
    if missing:
        raise ConfigError(
            f"{campaign.path}: run {run.id!r} has policy = {run.policy!r}, and on the daqmx "
            f"backend its length command goes to an analog output: acquisition.actuator."
            f"{missing[0]} is missing; add [acquisition.actuator] with physical_channel and "
            "volts_per_m, or use --backend virtual"
        )


@contextlib.contextmanager
def stop_on_signals(stop: threading.Event) -> Iterator[None]:
    """While recording, SIGINT, SIGTERM and SIGHUP set ``stop`` (the run ends cleanly at the
    next read); a second SIGINT raises KeyboardInterrupt (the journal still holds every chunk)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        if stop.is_set() and signum == signal.SIGINT:
            raise KeyboardInterrupt
        if isinstance(stop, StopEvent):
            stop.signum = signum
        stop.set()

    previous = {s: signal.signal(s, handler) for s in (signal.SIGINT, *STOPS)}
    try:
        yield
    finally:
        for s, old in previous.items():
            signal.signal(s, old)


def _stand_message(run: Run) -> str:
    parts = [f"pendulum {run.pendulum}"]
    if run.length_m is not None:
        parts.append(f"cable length {run.length_m * 100:g} cm")
    if run.excitation_hz is not None:
        parts.append(f"table at {run.excitation_hz:g} Hz")
    if run.activation_s:
        parts.append(f"release the damper at t = {run.activation_s:g} s")
    if run.policy is not None:
        parts.append(f"cable actuator connected (policy {run.policy} retunes the length)")
    return f"Set the stand for run {run.id!r} ({run.label or 'no label'}): " + ", ".join(parts)


def acquire(
    layout: Layout,
    campaign: Campaign,
    *,
    run_ids: list[str] | None = None,
    backend: str | None = None,
    replace: bool = False,
    realtime: bool = False,
    note: str = "",
    confirm: Confirm | None = None,
    display: DisplayFactory | None = None,
    on_message: Callable[[str], None] | None = None,
    on_result: Callable[[RecordResult], None] | None = None,
) -> AcquireSummary:
    """Record the campaign's runs; see the module docstring for what is skipped and when it
    stops. ``confirm`` (None: never ask) is asked before a replace and, on hardware, before
    each run so the operator can set the stand; a False answer skips the run. ``on_result``
    hears of each run as soon as it is recorded."""
    summary = AcquireSummary()
    say = on_message or (lambda message: None)
    name = backend or campaign.acquisition.backend
    stop = StopEvent()
    for run in acquired_runs(campaign, run_ids):
        reason = _skip_reason(layout, campaign, run, replace, confirm, name)
        if reason is not None:
            summary.skipped.append((run.id, reason))
            say(f"{run.id}: skipped ({reason})")
            continue
        check_disk_space(layout, campaign, run)
        source = open_source(campaign, run, backend=name, realtime=realtime)
        for warning in source.warnings:
            say(f"{run.id}: warning: {warning}")
        result = _record_one(layout, campaign, run, source, replace, note, stop, display)
        summary.recorded.append(result)
        if on_result is not None:
            on_result(result)
        if result.error is not None or stop.is_set():
            summary.interrupted, summary.signum = stop.is_set(), stop.signum
            summary.stopped = f"run {run.id!r} stopped early: {result.stop_reason}"
            if result.stop_reason is None:  # the stop came as the run ended: it is whole
                summary.stopped = (
                    f"interrupted after run {run.id!r} was recorded whole; no further run "
                    "was recorded"
                )
            break
    return summary


def check_disk_space(layout: Layout, campaign: Campaign, run: Run | None = None) -> None:
    """Refuse to start a run the disk cannot hold: its journal and, while it is finalised, its
    raw file (each 8 bytes per sample and channel at most) must fit beside each other."""
    import shutil

    acq = campaign.acquisition
    duration_s = acq.duration_s if run is None else campaign.duration_s(run)
    if duration_s is None or acq.sample_rate_hz is None:
        return  # nothing is recorded: foreign data
    needed = 2 * 8 * (len(acq.channels) + 1) * acq.sample_rate_hz * duration_s
    folder = layout.root
    for candidate in (layout.raw_dir(campaign.id), layout.root / "raw"):
        if candidate.is_dir():
            folder = candidate
            break
    free = shutil.disk_usage(folder).free
    if needed > free:
        raise StageError(
            f"{folder}: a run of {duration_s:g} s at {acq.sample_rate_hz:g} Hz needs about "
            f"{needed / 1e9:.3g} GB (its journal and raw file), but only {free / 1e9:.3g} GB are "
            "free; free disk space, or shorten acquisition.duration_s"
        )


def _skip_reason(
    layout: Layout,
    campaign: Campaign,
    run: Run,
    replace: bool,
    confirm: Confirm | None,
    backend: str | None,
) -> str | None:
    folder = layout.journal_dir(campaign.id, run.id)
    if folder.exists() and journal_is_live(folder):
        return "a recording of this run is in progress in another aptmd process"
    if folder.exists():
        return f"an interrupted recording is waiting: run `aptmd acquire {campaign.id} --recover`"
    raw = layout.raw_run(campaign.id, run.id)
    if raw.exists():
        if not replace:
            return f"already recorded in {raw}; --replace records it again"
        if confirm is not None and not confirm(f"Replace the recorded run {raw}?"):
            return "replace not confirmed"
    if backend == "daqmx" and confirm is not None and not confirm(_stand_message(run)):
        return "the operator declined"
    return None


def _record_one(
    layout: Layout,
    campaign: Campaign,
    run: Run,
    source: RunSource,
    replace: bool,
    note: str,
    stop: threading.Event,
    display: DisplayFactory | None,
) -> RecordResult:
    stats = LiveStats([c.name for c in campaign.acquisition.channels])
    view = display(run, source) if display is not None else contextlib.nullcontext()
    with view as shown, stop_on_signals(stop):

        def on_chunk(chunk: Chunk, samples: int) -> None:
            stats.add(chunk)
            if shown is not None:
                shown.update(chunk, samples, stats)

        return record_run(
            layout,
            campaign,
            run,
            source,
            replace=replace,
            note=note,
            stop=stop,
            on_chunk=on_chunk,
        )


def recover(layout: Layout, campaign: Campaign, *, salvage: bool = False) -> list[RecordResult]:
    """Finalise every journal of the campaign left by an interrupted recording (with
    ``salvage``, those damaged in their middle too, keeping the intact records)."""
    return [
        recover_journal(layout, campaign.id, f, salvage=salvage)
        for f in pending_journals(layout, campaign.id)
    ]


def acquire_step(campaign: Campaign, layout: Layout, run_id: str, backend: str) -> None:
    """``aptmd run``'s recording of one run with no raw file yet."""
    summary = acquire(layout, campaign, run_ids=[run_id], backend=backend)
    if summary.signum is not None and threading.current_thread() is threading.main_thread():
        # Ctrl-C or SIGTERM stopped the recording (what was read is kept): aptmd run now
        # stops as the signal asks, with its own handling of it
        signal.raise_signal(summary.signum)
    failed = [r for r in summary.recorded if r.error is not None]
    if failed or summary.stopped or not summary.recorded:
        why = failed[0].error if failed else summary.stopped or summary.skipped[0][1]
        raise StageError(str(why))  # aptmd run names the step (acquire/<run>) itself


def recover_step(
    campaign: Campaign,
    layout: Layout,
    run_id: str,
    journal: str | None = None,
    backend: str | None = None,
) -> None:
    """``aptmd run``'s finalising of a recording left waiting in its journal (as
    ``aptmd acquire --recover`` does); one that cannot be finalised fails the campaign.
    ``journal``: the journal folder's name when it is not ``run_id`` (a journal left under an
    id that can no longer name a file, recovered as ``run_id``). A recording of a run the
    campaign does not declare is recovered, then fails the campaign once, naming its file. A
    journal that holds no sample (killed before the first read) is removed and the run
    recorded with ``backend`` (when it is None: the campaign fails, saying what to run)."""
    folder = layout.raw_dir(campaign.id) / ".journal" / journal if journal else None
    folder = folder or layout.journal_dir(campaign.id, run_id)
    try:
        result = recover_journal(layout, campaign.id, folder)
    except AptmdError as exc:
        raise StageError(
            f"{folder}: a recording waits there and could not be finalised ({exc}); see "
            f"`aptmd acquire {campaign.id} --recover`"
        ) from None
    if result.error is not None:
        raise StageError(
            f"{folder}: a recording waits there and could not be finalised ({result.error}); "
            f"see `aptmd acquire {campaign.id} --recover`"
        )
    declared = run_id in {r.id for r in campaign.runs}
    if result.path is None and declared and backend is not None:
        acquire_step(campaign, layout, run_id, backend)
    elif result.path is None and declared:
        raise StageError(
            f"{folder}: the interrupted recording of run {run_id!r} held no sample (its "
            f"journal is removed); record the run with `aptmd acquire {campaign.id} --run "
            f"{run_id}`"
        )
    elif result.path is not None and not declared:
        raise StageError(
            f"{result.path}: recovered a recording of run {run_id!r} from {folder}, which the "
            f"campaign does not declare; add a run with id = {run_id!r} to "
            f"{campaign.path} to process it (or move the file away)"
        )
