"""What the report reads from the store, each piece optional: what is absent is recorded, never
fatal; what is there but damaged or changed since it was written (a raw file whose hash no
longer matches, an unreadable table) stops the report with one error naming the file and the
fix, so that no report is drawn around a hole that a reader might not notice. Signals are read
one run at a time by the section builders; this module holds the small pieces (metadata,
tables, file hashes) and the readers.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pipeline.errors import DataError
from pipeline.incremental import Manifest
from pipeline.integrity import DERIVED_FIX, verify_run_file
from pipeline.report.signals import Reduction
from pipeline.store import (
    iter_run_blocks,
    read_raw_run,
    read_run_schema,
    read_table,
    run_rows,
    sha256_file,
)

if TYPE_CHECKING:
    import pandas as pd

    from pipeline.config import Campaign, Run
    from pipeline.layout import Layout
    from pipeline.report.signals import Reduction
    from pipeline.store import RawRun


@dataclass
class RunInputs:
    """One campaign run as the store holds it: raw file, cleaned and simulated counterparts."""

    run: Run
    raw_path: Path
    clean_path: Path
    sim_path: Path
    raw_meta: dict[str, Any] | None = None
    raw_sha256: str | None = None
    clean_meta: dict[str, Any] | None = None
    sim_meta: dict[str, Any] | None = None
    problems: list[str] = field(default_factory=list)

    @property
    def has_raw(self) -> bool:
        return self.raw_meta is not None

    @property
    def processing(self) -> dict[str, Any]:
        """What the process stage recorded in the cleaned run (its cleaning specs, or that it
        could not measure the run); empty before it has run."""
        return dict((self.clean_meta or {}).get("processing") or {})

    @property
    def signal_path(self) -> Path | None:
        """The cleaned run when processed, else the raw run, else None."""
        if self.clean_meta is not None:
            return self.clean_path
        return self.raw_path if self.raw_meta is not None else None


@dataclass
class ReportInputs:
    campaign: Campaign
    layout: Layout
    runs: list[RunInputs]
    metrics: pd.DataFrame | None = None
    errors: pd.DataFrame | None = None
    spectra: pd.DataFrame | None = None
    fitted: dict[str, Any] | None = None
    study_files: list[Path] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)

    def relative(self, path: Path) -> str:
        """A path relative to the project root when inside it (stable across machines)."""
        try:
            return Path(path).resolve().relative_to(self.layout.root).as_posix()
        except ValueError:
            return Path(path).as_posix()


def data_origin(raw_meta: dict[str, Any] | None) -> str:
    """ "virtual stand" for a run recorded from aptmd's simulated stand, else "measured" (a
    recording of hardware, acquired or ingested)."""
    source = (raw_meta or {}).get("source")
    kind = source.get("kind") if isinstance(source, dict) else source
    return "virtual stand" if kind == "virtual" else "measured"


def run_origins(inputs: ReportInputs) -> dict[str, str]:
    """:func:`data_origin` of each recorded run (from the runs' inputs when read, else from
    the raw files' metadata)."""
    known = {item.run.id: item for item in inputs.runs}
    out = {}
    for run in inputs.campaign.runs:
        item = known.get(run.id)
        if item is not None:
            if item.has_raw:
                out[run.id] = data_origin(item.raw_meta)
            continue
        path = inputs.layout.raw_run(inputs.campaign.id, run.id)
        try:
            out[run.id] = data_origin(read_run_schema(path)[0])
        except Exception:  # absent or unreadable: the report says so elsewhere
            continue
    return out


def _schema_meta(path: Path, problems: list[str], what: str) -> dict[str, Any] | None:
    """A run file's metadata document, or None when it is absent.

    Raises
    ------
    DataError
        When the file is unreadable or no longer holds what was written (its hashes), naming
        it and the fix; no report is written then.
    """
    if not path.exists():
        return None
    try:
        meta, _ = read_run_schema(path)
        if what.startswith("raw"):
            verify_run_file(path)
        else:
            verify_run_file(path, what=f"{what} file", fix=DERIVED_FIX)
    except DataError as exc:
        raise DataError(f"{exc}; no report was written") from None
    return meta


def run_inputs(
    campaign: Campaign,
    layout: Layout,
    run: Run,
    *,
    hash_file: Callable[[Path], str | None] | None = sha256_file,
) -> RunInputs:
    """One run's files and their metadata (and, with ``hash_file``, the raw file's SHA-256 for
    the provenance)."""
    item = RunInputs(
        run=run,
        raw_path=layout.raw_run(campaign.id, run.id),
        clean_path=layout.clean_run(campaign.id, run.id),
        sim_path=layout.sim_run(campaign.id, run.id),
    )
    item.raw_meta = _schema_meta(item.raw_path, item.problems, "raw run")
    if item.raw_meta is not None and hash_file is not None:
        item.raw_sha256 = hash_file(item.raw_path)
    item.clean_meta = _schema_meta(item.clean_path, item.problems, "cleaned run")
    item.sim_meta = _schema_meta(item.sim_path, item.problems, "simulated run")
    return item


def _table(path: Path, missing: list[str], what: str, fix: str) -> pd.DataFrame | None:
    if not path.exists():
        missing.append(f"No {what} yet ({fix}).")
        return None
    try:
        return read_table(path)
    except MemoryError:  # memory ran out: the file is not damaged
        raise
    except Exception as exc:  # pyarrow raises several types for a damaged file
        raise DataError(
            f"{path}: damaged {what}, unreadable ({type(exc).__name__}: {exc}); {DERIVED_FIX}; "
            "no report was written"
        ) from None


def _fitted(path: Path, missing: list[str]) -> dict[str, Any] | None:
    if not path.exists():
        return None
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise DataError(
            f"{path}: damaged fitted parameters, unreadable ({exc}); delete the file and run "
            "`aptmd fit` again; no report was written"
        ) from None
    return doc if isinstance(doc, dict) else None


def load_tables(
    campaign: Campaign, layout: Layout, runs: list[RunInputs] | None = None
) -> ReportInputs:
    """The campaign tables and the fitted parameters (``runs``: the runs' inputs, if read)."""
    inputs = ReportInputs(campaign=campaign, layout=layout, runs=runs or [])
    cid = campaign.id
    inputs.metrics = _table(
        layout.metrics(cid), inputs.missing, "metrics table", f"run `aptmd process {cid}`"
    )
    inputs.errors = _table(
        layout.errors(cid),
        inputs.missing if campaign.simulates else [],  # no [stand]: no model to compare
        "model-vs-experiment error table",
        f"run `aptmd simulate {cid}` then `aptmd process {cid}`",
    )
    if layout.spectra(cid).exists():
        inputs.spectra = _table(layout.spectra(cid), inputs.missing, "spectra table", "")
    inputs.fitted = _fitted(layout.fitted_parameters(cid), inputs.missing)
    return inputs


def load_inputs(campaign: Campaign, layout: Layout) -> ReportInputs:
    """Read every small piece the report needs; absent pieces become statements in ``missing``.

    The raw files' hashes come from the campaign's manifest where it has them for the file's
    size and modification time (``aptmd run`` hashed each file when it planned), else from
    reading the file."""
    known = Manifest(layout.manifest(campaign.id))
    runs = [run_inputs(campaign, layout, run, hash_file=known.file_hash) for run in campaign.runs]
    inputs = load_tables(campaign, layout, runs)
    cid = campaign.id
    if campaign.studies:
        folder = layout.study_dir(cid, "activation")
        inputs.study_files = sorted(folder.rglob("*.parquet")) if folder.is_dir() else []
    for item in runs:
        if item.raw_meta is None:
            inputs.missing.append(f"Run {item.run.id}: no recording in raw/ yet.")
        elif item.raw_meta.get("gaps"):
            gaps = item.raw_meta["gaps"]
            lost = sum(int(g.get("samples_lost", 0)) for g in gaps)
            first = item.sim_meta is not None  # measured over its first stretch: simulated
            inputs.missing.append(
                f"Run {item.run.id}: the recording is partial, salvaged from a damaged journal "
                f"with {len(gaps)} gap(s) ({lost} samples per channel lost); its metrics are "
                "measured over its longest intact stretch (the processing warnings say which)"
                + (
                    ", over which its matching case is simulated."
                    if first
                    else ", and it has no simulated matching case: one driven from a stretch "
                    "after a gap would start from rest where the stand was moving."
                )
            )
        elif item.raw_meta.get("status") == "partial":
            inputs.missing.append(f"Run {item.run.id}: the recording is partial.")
        if item.processing.get("measured") is False:
            inputs.missing.append(f"Run {item.run.id}: {item.processing.get('reason')}.")
        if not campaign.simulates:
            pass  # no [stand]: the report shows the recordings only, and says so once
        elif item.has_raw and not item.run.has_damper_setting:
            inputs.missing.append(
                f"Run {item.run.id}: foreign data (no length_m, pendulum not absent or locked), "
                "so the model has no matching case to simulate."
            )
        elif item.has_raw and item.sim_meta is None and not (item.raw_meta or {}).get("gaps"):
            inputs.missing.append(f"Run {item.run.id}: no simulated matching case yet.")
        inputs.missing.extend(f"Run {item.run.id}: {p}" for p in item.problems)
    return inputs


def read_signals(path: Path, names: list[str]) -> RawRun | None:
    """Read the given columns of a run file (those present); None when it cannot be read."""
    try:
        _, fields = read_run_schema(path)
        return read_raw_run(path, columns=[n for n in names if n in fields])
    except DataError:
        return None


def read_reduced(
    path: Path, names: list[str], spans: list[tuple[float, float]], n_bins: int, keep_all_below: int
) -> dict[str, Reduction] | None:
    """The given columns of a run file (those present) reduced in one pass over its row
    groups (:class:`~pipeline.report.signals.Reduction`); None when it cannot be read."""
    try:
        _, fields = read_run_schema(path)
        present = [n for n in names if n in fields]
        samples = run_rows(path)
        out = {n: Reduction(samples, n_bins, spans, keep_all_below) for n in present}
        for block in iter_run_blocks(path, present):
            for name, reduction in out.items():
                reduction.push(block["time_s"], block[name])
    except MemoryError:  # not a damaged file
        raise
    except Exception:  # a damaged file: the report states its problem (run_inputs)
        return None
    return out


def source_date_epoch(inputs: ReportInputs) -> int:
    """The report's pinned timestamp: ``SOURCE_DATE_EPOCH`` when set (the reproducible-builds
    convention), else the newest raw run's start time, else 0 (no date shown)."""
    import os

    override = os.environ.get("SOURCE_DATE_EPOCH", "").strip()
    if override.isdigit():
        return int(override)
    newest = 0
    for item in inputs.runs:
        start = (item.raw_meta or {}).get("start_time")
        if not isinstance(start, str):
            continue
        try:
            moment = datetime.fromisoformat(start.replace("Z", "+00:00"))
        except ValueError:
            continue
        if moment.tzinfo is None:
            moment = moment.replace(tzinfo=UTC)
        newest = max(newest, int(moment.timestamp()))
    return newest
