"""What ``aptmd run`` has to do for one campaign: the steps, their inputs and their outputs.

A step is a pure description (picklable, so that it can go to a process pool or a Dask
worker): which stage, which run, the fingerprints of everything it consumes and the files it
writes. Planning reads only small files and cached hashes; the work happens in
:mod:`pipeline.stages.run`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pipeline.code import code_print
from pipeline.config import Campaign, Run
from pipeline.incremental import Manifest, fingerprint
from pipeline.layout import Layout

# Waves run in order; steps within a wave are independent of each other.
WAVES = ("record", "derive", "process", "report")


@dataclass(frozen=True)
class Step:
    """One unit of work: ``kind`` is acquire | ingest | simulate | studies | clean | process |
    figures | campaign-figures | report."""

    campaign_id: str
    campaign_path: Path
    root: Path
    kind: str
    run_id: str | None = None
    backend: str | None = None
    inputs: dict[str, Any] = field(default_factory=dict, compare=False)
    outputs: tuple[Path, ...] = ()

    @property
    def key(self) -> str:
        return f"{self.kind}/{self.run_id}" if self.run_id else self.kind

    @property
    def wave(self) -> str:
        waves = {
            "acquire": "record",
            "ingest": "record",
            "simulate": "derive",
            "studies": "derive",
            "clean": "derive",
            "figures": "process",
            "campaign-figures": "process",
        }
        return waves.get(self.kind, self.kind)


@dataclass
class Notice:
    """A step that was not planned, with the reason (shown in the summary)."""

    key: str
    status: str  # "skipped" | "blocked"
    reason: str


def _settings(run: Run) -> dict[str, Any]:
    doc = dataclasses.asdict(run)
    doc.pop("note", None)
    doc.pop("label", None)
    return doc


def plan_wave(
    wave: str,
    campaign: Campaign,
    layout: Layout,
    manifest: Manifest,
    *,
    acquire_hardware: bool = False,
    force: bool = False,
    planned: set[str] | frozenset[str] = frozenset(),
) -> tuple[list[Step], list[Notice]]:
    """The steps of one wave that must run, and notices for those that need not, leaving out
    the keys ``planned`` already (by :func:`early_steps`).

    Waves are planned one after the other, once the previous wave has run, so that each step's
    fingerprints hash the files the previous wave actually wrote.
    """
    planners = {"record": _record, "derive": _derive, "process": _process, "report": _report}
    steps, notices = planners[wave](campaign, layout, manifest, acquire_hardware)
    steps = [s for s in steps if s.key not in planned]
    return _stale(steps, manifest, force, notices)


def _stale(
    steps: list[Step], manifest: Manifest, force: bool, notices: list[Notice]
) -> tuple[list[Step], list[Notice]]:
    """The steps that must run; a notice for each of the others."""
    todo = []
    for step in steps:
        if (
            step.wave == "record"
            or force
            or not manifest.is_fresh(step.key, step.inputs, list(step.outputs))
        ):
            todo.append(step)
        else:
            notices.append(Notice(step.key, "skipped", "inputs unchanged"))
    return todo, notices


def early_steps(
    wave: str,
    campaign: Campaign,
    layout: Layout,
    manifest: Manifest,
    running: set[str],
    planned: set[str],
    *,
    force: bool = False,
) -> tuple[list[Step], list[Notice]]:
    """Steps of the next wave that can start within ``wave``, now that none of ``running``
    (this wave's steps that have not ended) is one they need, leaving out those ``planned``
    already. During the derive wave:

    - a run's figures once its clean and simulate steps have ended;
    - the campaign tables once every derive step has;
    - the campaign figures once the tables have been written (or found up to date);
    - the report once all of these have ended.

    They fill the cores while other runs (of this campaign or another) are still being
    simulated instead of waiting for the wave's end, and are planned from the files those
    steps wrote, as the next wave would plan them."""
    if wave != "derive":
        return [], []
    if "report" not in planned and "campaign-figures" in planned and not running:
        return _stale(_report(campaign, layout, manifest, False)[0], manifest, force, [])
    steps = []
    if "process" not in planned and not any(k.split("/")[0] in DERIVED for k in running):
        steps.append(_tables_step(campaign, layout, manifest))
    if "campaign-figures" not in planned and "process" in planned and "process" not in running:
        steps.append(_campaign_figures_step(campaign, layout, manifest))
    ready = [
        run
        for run in campaign.runs
        if f"figures/{run.id}" not in planned
        and not {f"clean/{run.id}", f"simulate/{run.id}"} & running
        and layout.raw_run(campaign.id, run.id).exists()
    ]
    steps += [_figure_step(campaign, layout, manifest, run) for run in ready]
    return _stale(steps, manifest, force, [])


DERIVED = ("clean", "simulate", "studies")
"""The derive wave's step kinds, all of which the campaign tables need."""


def _base(campaign: Campaign, layout: Layout) -> dict[str, Any]:
    return {"campaign_id": campaign.id, "campaign_path": campaign.path, "root": layout.root}


def _record(campaign: Campaign, layout: Layout, manifest: Manifest, hardware: bool) -> Any:
    steps, notices = [], []
    acq = campaign.acquisition
    for run in campaign.runs:
        raw = layout.raw_run(campaign.id, run.id)
        if raw.exists():
            continue  # raw runs are recorded once and never re-recorded
        if run.source is not None:
            steps.append(
                Step(**_base(campaign, layout), kind="ingest", run_id=run.id, outputs=(raw,))
            )
        elif not run.has_damper_setting:
            notices.append(
                Notice(
                    f"ingest/{run.id}",
                    "blocked",
                    "foreign data with no source: ingest its recording with "
                    f"`aptmd ingest {campaign.id} --run {run.id} FILE`",
                )
            )
        elif acq.backend == "daqmx" and not hardware:
            notices.append(
                Notice(
                    f"acquire/{run.id}",
                    "blocked",
                    "not recorded: the campaign names NI hardware; record it with "
                    "`aptmd acquire` or `aptmd run --acquire`",
                )
            )
        else:
            steps.append(
                Step(
                    **_base(campaign, layout),
                    kind="acquire",
                    run_id=run.id,
                    backend=acq.backend,
                    outputs=(raw,),
                )
            )
    return steps, notices


def _stand_print(campaign: Campaign, layout: Layout, manifest: Manifest) -> str:
    fitted = manifest.file_hash(layout.fitted_parameters(campaign.id))
    return fingerprint({"stand": campaign.stand, "fitted": fitted})


def _acquisition_print(campaign: Campaign) -> str:
    acq = campaign.acquisition
    return fingerprint(
        {
            "rate": acq.sample_rate_hz,
            "duration": acq.duration_s,
            "channels": acq.channels,
            "virtual": acq.virtual,
        }
    )


def _derive(campaign: Campaign, layout: Layout, manifest: Manifest, _: bool) -> Any:
    """Per-run work on the raw runs: simulations, studies, and cleaning with run metrics."""
    steps = []
    cid = campaign.id
    processing = fingerprint(campaign.processing)
    for run in campaign.runs:
        raw = layout.raw_run(cid, run.id)
        if not raw.exists():
            continue
        inputs = {
            "raw": manifest.file_hash(raw),
            "run": fingerprint(_settings(run)),
            "processing": processing,
            "code": code_print("pipeline.stages.process"),
        }
        steps.append(
            Step(
                **_base(campaign, layout),
                kind="clean",
                run_id=run.id,
                inputs=inputs,
                outputs=(layout.clean_run(cid, run.id), layout.clean_summary(cid, run.id)),
            )
        )
    common = {
        "stand": _stand_print(campaign, layout, manifest),
        "acquisition": _acquisition_print(campaign),
        "code": code_print("pipeline.stages.simulate"),
    }
    for run in campaign.runs:
        if not run.has_damper_setting:
            continue  # foreign data: no damper setting to simulate
        inputs = {
            **common,
            "raw": manifest.file_hash(layout.raw_run(campaign.id, run.id)),
            "run": fingerprint(_settings(run)),
        }
        steps.append(
            Step(
                **_base(campaign, layout),
                kind="simulate",
                run_id=run.id,
                inputs=inputs,
                outputs=(layout.sim_run(campaign.id, run.id),),
            )
        )
    if campaign.studies:
        inputs = {**common, "studies": fingerprint(campaign.studies)}
        study = layout.study_dir(campaign.id, campaign.studies[0].kind)
        steps.append(
            Step(**_base(campaign, layout), kind="studies", inputs=inputs, outputs=(study,))
        )
    return steps, []


def _hash_tree(manifest: Manifest, folder: Path, skip: tuple[Path, ...] = ()) -> str:
    files = sorted(
        p
        for p in folder.rglob("*")
        if p.is_file()
        and p not in skip
        and not any(part.startswith(".") for part in p.relative_to(folder).parts)
    )
    return fingerprint(
        {str(p.relative_to(folder)): manifest.file_hash(p) for p in files}
        if folder.is_dir()
        else {}
    )


def _process(campaign: Campaign, layout: Layout, manifest: Manifest, _: bool) -> Any:
    """The campaign tables, each run's report figures and the campaign figures (these three
    normally join the derive wave, see :func:`early_steps`)."""
    steps = [_tables_step(campaign, layout, manifest), *_figures(campaign, layout, manifest)]
    return [*steps, _campaign_figures_step(campaign, layout, manifest)], []


def _tables_step(campaign: Campaign, layout: Layout, manifest: Manifest) -> Step:
    """The campaign tables: metrics, reductions, model-vs-experiment errors, spectra."""
    cid = campaign.id
    inputs = {
        "raw": fingerprint(
            {r.id: manifest.file_hash(layout.raw_run(cid, r.id)) for r in campaign.runs}
        ),
        "sims": _hash_tree(manifest, layout.processed_dir(cid) / "sim"),
        "runs": fingerprint([_settings(r) for r in campaign.runs]),
        "processing": fingerprint(campaign.processing),
        "stand": _stand_print(campaign, layout, manifest),
        "code": code_print("pipeline.stages.process_tables"),
    }
    tables = (layout.metrics(cid), layout.errors(cid), layout.spectra(cid))
    return Step(
        **_base(campaign, layout),
        kind="process",
        inputs=inputs,
        outputs=(*tables, layout.metrics(cid).with_suffix(".csv")),
    )


def _figures(campaign: Campaign, layout: Layout, manifest: Manifest) -> list[Step]:
    """Each run's report figures, drawn beside the campaign tables (they need only the run's
    own files), so that the report step just assembles them."""
    return [
        _figure_step(campaign, layout, manifest, run)
        for run in campaign.runs
        if layout.raw_run(campaign.id, run.id).exists()
    ]


def _figure_step(campaign: Campaign, layout: Layout, manifest: Manifest, run: Run) -> Step:
    cid = campaign.id
    raw, clean = layout.raw_run(cid, run.id), layout.clean_run(cid, run.id)
    files = (raw, clean, layout.clean_summary(cid, run.id))
    inputs = {
        "campaign": campaign.sha256,
        "files": [manifest.file_hash(p) for p in files],
        "sim": manifest.file_hash(layout.sim_run(cid, run.id)),
        "code": code_print("pipeline.report.cache"),
    }
    return Step(
        **_base(campaign, layout),
        kind="figures",
        run_id=run.id,
        inputs=inputs,
        outputs=(layout.run_figures(cid, run.id),),
    )


def _campaign_figures_step(campaign: Campaign, layout: Layout, manifest: Manifest) -> Step:
    """The campaign figures drawn from the tables (spectra, response against length), so that
    the report step just assembles them."""
    from pipeline.report.cache import campaign_figure_files

    cid = campaign.id
    inputs = {
        "campaign": campaign.sha256,
        "files": [manifest.file_hash(p) for p in campaign_figure_files(campaign, layout)],
        "code": code_print("pipeline.report.cache"),
    }
    return Step(
        **_base(campaign, layout),
        kind="campaign-figures",
        inputs=inputs,
        outputs=(layout.campaign_figures(cid),),
    )


def _report(campaign: Campaign, layout: Layout, manifest: Manifest, _: bool) -> Any:
    cid = campaign.id
    inputs = {
        "campaign": campaign.sha256,
        "raw": _hash_tree(manifest, layout.raw_dir(cid)),
        "processed": _hash_tree(
            manifest, layout.processed_dir(cid), skip=(layout.manifest(cid), layout.lock(cid))
        ),
        "code": code_print("pipeline.stages.report"),
    }
    step = Step(
        **_base(campaign, layout),
        kind="report",
        inputs=inputs,
        outputs=(layout.report_html(cid), layout.report_pdf(cid)),
    )
    return [step], []


def why(step: Step, manifest: Manifest, force: bool) -> str:
    """Why a planned step runs (for logs and the summary)."""
    if step.wave == "record":
        return "no raw run yet"
    if force:
        return "forced"
    return manifest.why_stale(step.key, step.inputs, list(step.outputs))
