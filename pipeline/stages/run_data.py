"""What processing one run hands to the campaign tables, and its files.

The clean step of a run measures it (:func:`pipeline.stages.process.process_run`) and keeps
the result as real data beside the cleaned signals: ``processed/<id>/summaries/<run>.json``
(the metrics rows, warnings, whole-run summaries with their PSD up to the highest frequency
the tables use, spectra) and ``<run>.steady.parquet`` (the cleaned steady window, which the
model-vs-experiment error compares). The campaign tables are made from these files, by
``aptmd process`` and ``aptmd run`` alike. Floats go through JSON as Python writes them
(shortest round-trip text; NaN as ``NaN``), so the tables are the same bytes as from the
values in memory.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.atomic import atomic_path, write_bytes_atomic
from pipeline.config import Campaign, Run
from pipeline.errors import DataError
from pipeline.layout import Layout
from pipeline.signal.channel import ChannelSummary
from pipeline.store import READ_OPTIONS

SUMMARY_ARRAYS = ("cycle_peaks", "psd_hz", "psd")
MIN_PSD_BINS = 8  # fewer bins than this give no PSD peaks (process_tables)


SPECTRUM_DEFAULT_MAX_HZ = 1000.0
"""The spectra's default upper end: past the modes of structures (frames, buildings, towers,
bridges, beams), and a bounded table: with 10 s Welch segments a 51.2 kHz run's PSD to its
Nyquist frequency would hold 256,000 bins per channel."""


def spectrum_max_hz(campaign: Campaign, sample_rate_hz: float) -> float:
    """The highest frequency of a run's spectra and PSD peaks: ``[processing]
    spectrum_max_hz`` (default 1 kHz), at most the run's Nyquist frequency."""
    given = campaign.processing.spectrum_max_hz or SPECTRUM_DEFAULT_MAX_HZ
    return min(given, sample_rate_hz / 2)


@dataclass
class RunData:
    """What the campaign-level step needs from one processed run."""

    run: Run
    sample_rate_hz: float
    samples: int
    excitation_hz: float | None
    steady_start: int
    steady: dict[str, np.ndarray]  # cleaned steady window per channel
    rows: list[dict[str, Any]]
    summaries: dict[str, ChannelSummary]
    spectra: list[Any] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    spectrum_max_hz: float = float("inf")  # where the kept PSD ends (spectrum_max_hz)
    # free-decay analysis per channel: its values are in ``rows``, so it is not kept in the files
    decays: dict[str, Any] = field(default_factory=dict)


@dataclass
class ProcessResult:
    """The stage's outputs: tables (pandas), written paths and the warnings met."""

    metrics: Any
    errors: Any
    spectra: Any
    paths: list[Path]
    warnings: list[str]
    skipped: list[str]


def _plain(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON data: {type(value).__name__}")


def _kept(summary: dict[str, Any], max_hz: float) -> dict[str, Any]:
    """A channel summary with its PSD up to ``max_hz`` (and at least MIN_PSD_BINS bins), all
    that the tables read of it. The frequencies ascend, so the bins kept are the first ones."""
    bins = max(MIN_PSD_BINS, int(np.count_nonzero(summary["psd_hz"] <= max_hz)))
    return {**summary, "psd_hz": summary["psd_hz"][:bins], "psd": summary["psd"][:bins]}


def write_run_data(layout: Layout, campaign_id: str, data: RunData) -> tuple[Path, Path]:
    """Keep ``data`` in its two files; return their paths."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    doc = {
        "run": data.run.id,
        "sample_rate_hz": data.sample_rate_hz,
        "samples": data.samples,
        "excitation_hz": data.excitation_hz,
        "steady_start": data.steady_start,
        "rows": data.rows,
        "summaries": {
            k: _kept(dataclasses.asdict(v), data.spectrum_max_hz) for k, v in data.summaries.items()
        },
        "spectra": data.spectra,
        "warnings": data.warnings,
        "spectrum_max_hz": data.spectrum_max_hz,
    }
    summary, steady = layout.run_summary(campaign_id, data.run.id)
    text = json.dumps(doc, default=_plain, separators=(",", ":"))  # rows keep their column order
    write_bytes_atomic(summary, text.encode())
    with atomic_path(steady) as tmp:
        pq.write_table(pa.table(data.steady), tmp, compression="zstd", write_page_checksum=True)
    return summary, steady


def _summary(doc: dict[str, Any]) -> ChannelSummary:
    arrays = {k: np.asarray(doc[k], dtype=float) for k in SUMMARY_ARRAYS}
    return ChannelSummary(**{**doc, **arrays})


def read_run_data(layout: Layout, campaign: Campaign, run: Run) -> RunData | None:
    """The kept :class:`RunData` of ``run`` (None when its clean step has not run)."""
    import pyarrow.parquet as pq

    summary, steady = layout.run_summary(campaign.id, run.id)
    if not summary.exists():
        return None
    try:
        doc = json.loads(summary.read_bytes())
        table = pq.read_table(steady, **READ_OPTIONS)
    except (OSError, ValueError) as exc:
        raise DataError(
            f"{summary}: unreadable ({exc}); run `aptmd process {campaign.id}` again"
        ) from None
    summaries = {name: _summary(s) for name, s in doc["summaries"].items()}
    spectra = [(*piece[:4], np.asarray(piece[4]), np.asarray(piece[5])) for piece in doc["spectra"]]
    return RunData(
        run,
        doc["sample_rate_hz"],
        doc["samples"],
        doc["excitation_hz"],
        doc["steady_start"],
        {name: table.column(name).to_numpy() for name in table.column_names},
        doc["rows"],
        summaries,
        spectra,
        doc["warnings"],
        doc.get("spectrum_max_hz", float("inf")),
    )
