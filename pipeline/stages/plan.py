"""The steps of ``aptmd run`` for one campaign, each declaring what it reads and writes.

A step is one function of a stage, called as ``fn(campaign, layout, run_id)`` by ``aptmd run``
as by the stage's own command. It names the files it reads, the parts of the campaign it
reads (``sections``), the package modules it runs (``code``) and the files it writes. The
graph follows from these: a step needs the steps that write what it reads. Its fingerprint
(:func:`fingerprint_of`) is taken when those have ended: the content hash of each file read,
a hash of each section, and the fingerprint of the code (:func:`pipeline.code.code_print`).

Raw runs are recorded once: a record step (acquire, ingest, recover) is planned only for a run
with no raw file, and a recording waiting in a journal is finalised first.
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

from pipeline.acquire.journal import journal_lock
from pipeline.acquire.recovery import pending_journals, recovered_run_id
from pipeline.acquire.salvage import NO_MATCHING_CASE, lacks_matching_case
from pipeline.code import code_print
from pipeline.config import Campaign, Run
from pipeline.errors import StageError
from pipeline.incremental import Manifest, fingerprint
from pipeline.layout import Layout

RECORD = ("recover", "acquire", "ingest")
ACQUIRE = "pipeline.stages.acquire:acquire_step"
RECOVER = "pipeline.stages.acquire:recover_step"
INGEST = "pipeline.stages.ingest:ingest_step"
FIGURES = "pipeline.report.figure_files:"
PROCESS = "pipeline.stages.process:"
STUDIES = "pipeline.stages.studies:studies_step"
ORDER = (*RECORD, "studies", "process", "campaign-figures", "report", "simulate", "clean")
"""Which ready step goes first: recordings, then the campaign's long single steps (the tables
and figures end a campaign), then the per-run steps, a run's figures last."""


@dataclass(frozen=True, eq=False)
class Step:
    """One unit of work (compared by identity: a node of the graph)."""

    campaign: Campaign
    root: Path
    kind: str
    fn: str  # "module:function", imported where the step runs
    run_id: str | None = None  # the run; for a studies step, the study kind
    reads: tuple[Path, ...] = ()
    sections: Mapping[str, object] = field(default_factory=dict)
    writes: tuple[Path, ...] = ()
    options: Mapping[str, object] = field(default_factory=dict)

    @property
    def code(self) -> tuple[str, ...]:
        """The modules whose code makes the step's results."""
        return (self.fn.split(":")[0],)

    def function(self) -> Callable[..., object]:
        module, name = self.fn.split(":")
        function: Callable[..., object] = getattr(importlib.import_module(module), name)
        return function

    @property
    def key(self) -> str:
        return f"{self.kind}/{self.run_id}" if self.run_id else self.kind

    @property
    def rank(self) -> tuple[int, int]:
        ids = [r.id for r in self.campaign.runs]
        kind = ORDER.index(self.kind) if self.kind in ORDER else len(ORDER)
        return kind, ids.index(self.run_id) if self.run_id in ids else -1


@dataclass
class Notice:
    """A step that was not planned, with the reason (shown in the summary)."""

    key: str
    status: str  # "blocked"
    reason: str


def _settings(run: Run) -> dict[str, object]:
    doc = dataclasses.asdict(run)
    doc.pop("note", None)
    doc.pop("label", None)
    return doc


def recording_in_progress(folder: Path) -> bool:
    """Whether an aptmd process holds the journal's lock (it records, or finalises, the run)."""
    try:
        with journal_lock(folder):
            return False
    except StageError:
        return True


def campaign_steps(
    campaign: Campaign, layout: Layout, hardware: bool = False
) -> tuple[list[Step], list[Notice]]:
    """Every step of the campaign, and a notice for each run that cannot be recorded now."""
    steps, notices, recorded = _record_steps(campaign, layout, hardware)
    gapped = {r.id for r in recorded if lacks_matching_case(layout.raw_run(campaign.id, r.id))}
    if campaign.simulates:
        notices.extend(Notice(f"simulate/{rid}", "blocked", NO_MATCHING_CASE) for rid in gapped)
    return steps + _derived_steps(campaign, layout, recorded, gapped), notices


def _record_steps(
    campaign: Campaign, layout: Layout, hardware: bool
) -> tuple[list[Step], list[Notice], list[Run]]:
    """The record steps, the notices of runs that cannot be recorded now, and the runs that
    have (or will have) a raw file."""
    cid = campaign.id
    steps, notices, recorded = [], [], []
    others = _other_journals(campaign, layout)
    for run in campaign.runs:
        raw, journal = layout.raw_run(cid, run.id), layout.journal_dir(cid, run.id)
        step = partial(Step, campaign, layout.root, run_id=run.id, writes=(raw,))
        options: dict[str, object] = {}
        if not journal.exists() and run.id in others:  # left under a longer id, recovered
            journal = others.pop(run.id)  # as this one
            options = {"journal": journal.name}
        why = None
        if journal.exists() and recording_in_progress(journal):
            why = f"a recording is in progress ({journal}); run aptmd run again once it has ended"
        elif journal.exists():
            if (
                run.source is None
                and run.has_damper_setting
                and (campaign.acquisition.backend != "daqmx" or hardware)
            ):  # a journal that holds no sample leaves the run to record
                options["backend"] = campaign.acquisition.backend
            steps.append(step("recover", RECOVER, options=options))
        elif raw.exists():
            pass  # recorded once already: a raw file is written once, never again
        elif run.source is not None:
            steps.append(step("ingest", INGEST))
        elif not run.has_damper_setting:
            why = (
                "foreign data with no source: ingest its recording with "
                f"`aptmd ingest {cid} --run {run.id} FILE`"
            )
        elif campaign.acquisition.backend == "daqmx" and not hardware:
            why = (
                "not recorded: the campaign names NI hardware; record it with `aptmd acquire` "
                "or `aptmd run --acquire`"
            )
        else:
            steps.append(
                step("acquire", ACQUIRE, options={"backend": campaign.acquisition.backend})
            )
        if why is not None:
            kind = "ingest" if run.source is not None or not run.has_damper_setting else "acquire"
            notices.append(Notice(f"{kind}/{run.id}", "blocked", why))
        if why is None or raw.exists():
            recorded.append(run)
    for run_id, journal in others.items():  # recordings of runs the campaign lacks: never
        if recording_in_progress(journal):  # hidden (recovered, then the campaign fails)
            why = f"a recording is in progress ({journal}); run aptmd run again once it has ended"
            notices.append(Notice(f"acquire/{run_id}", "blocked", why))
            continue
        raw = layout.raw_run(cid, run_id)
        steps.append(Step(campaign, layout.root, "recover", RECOVER, run_id, writes=(raw,),
                          options={"journal": journal.name}))  # fmt: skip
    return steps, notices, recorded


def _other_journals(campaign: Campaign, layout: Layout) -> dict[str, Path]:
    """The journals not named by a run of the campaign, by the run id each is recovered
    under (:func:`pipeline.acquire.recovery.recovered_run_id`)."""
    ids = {run.id for run in campaign.runs}
    found = [p for p in pending_journals(layout, campaign.id) if p.name not in ids]
    return {recovered_run_id(p): p for p in found}


def _derived_steps(
    campaign: Campaign, layout: Layout, recorded: list[Run], gapped: set[str] | None = None
) -> list[Step]:
    """The steps that derive results from the raw runs: simulations, studies, cleaning, the
    campaign tables, the report's figures and the report."""
    cid = campaign.id
    step = partial(Step, campaign, layout.root)
    fitted = layout.fitted_parameters(cid)
    acq = campaign.acquisition
    model: dict[str, object] = {
        "stand": campaign.stand,
        "acquisition": [acq.sample_rate_hz, acq.duration_s, acq.channels, acq.virtual],
    }
    shown = {"campaign": campaign.sha256}  # labels, notes: everything a figure may show
    simulated = [
        run
        for run in campaign.runs
        if campaign.simulates
        and run.has_damper_setting
        and (run.policy is None or run in recorded)  # a retuned run: from its recorded length
        and run.id
        not in (gapped or set())  # salvaged, measured after a gap: no matching case (said)
    ]
    sims = tuple(layout.sim_run(cid, run.id) for run in simulated)
    proc = campaign.processing
    drive = {  # the measured drive is the table channel cleaned as the clean step cleans it
        "outlier_window_s": proc.outlier_window_s,
        "outlier_threshold": proc.outlier_threshold,
        "steady_window_s": proc.steady_window_s,
        "length_window_s": proc.length_window_s,  # and a retuned cable's measured length
    }
    steps = [
        step(
            "simulate",
            "pipeline.stages.simulate:simulate_step",
            run.id,
            reads=(layout.raw_run(cid, run.id), fitted),
            sections={**model, "run": _settings(run), "drive": drive},
            writes=(layout.sim_run(cid, run.id),),
        )
        for run in simulated
    ]
    kinds = dict.fromkeys(s.kind for s in campaign.studies) if campaign.simulates else {}
    for kind in kinds:  # one step per study folder: the studies of that kind
        study = {**model, "studies": [s for s in campaign.studies if s.kind == kind]}
        steps.append(step("studies", STUDIES, kind, reads=(fitted,),
                          sections=study, writes=(layout.study_dir(cid, kind),)))  # fmt: skip
    summaries: list[Path] = []
    for run in recorded:
        summary = layout.run_summary(cid, run.id)
        summaries.extend(summary)
        raw, clean = layout.raw_run(cid, run.id), layout.clean_run(cid, run.id)
        run_sections: dict[str, object] = {"processing": campaign.processing, "run": _settings(run)}
        steps.append(step("clean", f"{PROCESS}clean_step", run.id, reads=(raw,),
                          sections=run_sections, writes=(clean, *summary)))  # fmt: skip
        reads = (raw, clean, *summary, layout.sim_run(cid, run.id))
        steps.append(step("figures", f"{FIGURES}build_run_figures", run.id, reads=reads,
                          sections=shown, writes=(layout.run_figures(cid, run.id),)))  # fmt: skip
    tables = (layout.metrics(cid), layout.errors(cid), layout.spectra(cid))
    sections: dict[str, object] = {
        "runs": [_settings(r) for r in campaign.runs],
        "processing": campaign.processing,
        "stand": campaign.stand,
    }
    csv = layout.metrics(cid).with_suffix(".csv")
    steps.append(step("process", f"{PROCESS}tables_step", reads=(*summaries, *sims),
                      sections=sections, writes=(*tables, csv)))  # fmt: skip
    drawn = layout.campaign_figures(cid)
    steps.append(step("campaign-figures", f"{FIGURES}build_campaign_figures",
                      reads=(layout.metrics(cid), layout.spectra(cid), fitted),
                      sections=shown, writes=(drawn,)))  # fmt: skip
    everything = [p for s in steps for p in s.writes]
    raws = [layout.raw_run(cid, run.id) for run in campaign.runs]
    reports = (layout.report_html(cid), layout.report_pdf(cid))
    steps.append(step("report", "pipeline.stages.report:report_step",
                      reads=(*raws, *everything, fitted),
                      sections=shown, writes=reports))  # fmt: skip
    return steps


def fingerprint_of(step: Step, manifest: Manifest) -> dict[str, object]:
    """What the step's results follow from: each file it reads (by its path under the root),
    each campaign section, its code and the libraries' versions."""
    root = step.root
    doc: dict[str, object] = {
        str(p.relative_to(root)): manifest.file_hash(p, trust_stat=p.parts[-3] != "raw")
        for p in step.reads
    }
    doc.update({name: fingerprint(value) for name, value in step.sections.items()})
    doc.update(code_print(*step.code) if step.code else {})
    return doc
