"""The report's per-channel account of the outlier filter: for every run and channel, whether
the filter ran, how many samples it replaced and when, and why, in a lab engineer's words.

It reads the cleaning spec each clean file stores (``processing.cleaning``: the decision the
process stage took, not recomputed here) and the clean file's ``<channel>_outlier`` column
(which samples were replaced).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pipeline.report.tables import Cell, Table, text_cell
from pipeline.signal.cleaning import MIN_SAMPLES_PER_CYCLE, CleaningSpec

if TYPE_CHECKING:
    from pipeline.report.inputs import ReportInputs
    from pipeline.signal.cleaning import CleaningSpec

MAX_TIMES = 5  # replaced samples listed by time; more are counted


def _flag_times(path: Path, names: list[str]) -> dict[str, np.ndarray]:
    """Times (s) of the replaced samples of each channel, from the clean file (empty when it
    has no such column or cannot be read)."""
    import pyarrow.parquet as pq

    try:
        have = set(pq.read_schema(path).names)
        wanted = [f"{n}_outlier" for n in names if f"{n}_outlier" in have]
        if not wanted:
            return {}
        table = pq.read_table(path, columns=["time_s", *wanted])
    except (OSError, ValueError):
        return {}
    t = table.column("time_s").to_numpy()
    out = {}
    for col in wanted:
        flags = table.column(col).to_numpy(zero_copy_only=False).astype(bool)
        out[col.removesuffix("_outlier")] = t[flags]
    return out


def _times_text(times: np.ndarray) -> str:
    shown = ", ".join(f"{t:.4g}" for t in times[:MAX_TIMES])
    more = f" and {times.size - MAX_TIMES} more" if times.size > MAX_TIMES else ""
    return f"at {shown}{more} s"


def plain_reason(spec: CleaningSpec, times: np.ndarray | None) -> str:
    """What the filter did to a channel and why, in plain words."""
    from pipeline.stages.process import LENGTH_NOT_CLEANED

    if spec.reason == LENGTH_NOT_CLEANED:
        return "left as recorded: a cable-length trace, whose steps are the cable moving"
    need = max(MIN_SAMPLES_PER_CYCLE, 2 * spec.window_samples)
    if not spec.applied:
        spc = spec.samples_per_cycle
        if np.isfinite(spc) and spc < need:
            edge = spec.sample_rate_hz / spc
            return (
                f"left as recorded: the record's typical content (its noise included) reaches "
                f"{edge:.3g} Hz, only "
                f"{spc:.1f} samples per cycle at {spec.sample_rate_hz:.6g} Hz (the filter needs "
                f"{need:g}); at that sampling a real crest is as sharp as a one-sample spike, so "
                "a gross error cannot be told from the signal"
            )
        return f"left as recorded: {spec.reason}"
    if times is None or times.size == 0:
        return (
            f"ran, replaced nothing: no sample departed from the median of its window by more "
            f"than {spec.floor:.3g} (the level the channel's own noise reaches about once per "
            "record) while standing out from its two neighbours"
        )
    count = int(times.size)
    each = "each" if count > 1 else "it"
    return (
        f"ran, replaced {count} sample{'s' if count > 1 else ''} {_times_text(times)} by the "
        f"median of the {spec.window_samples} around it: {each} departed from that median by more "
        f"than {spec.floor:.3g}, beyond the channel's noise, and stood out from its two neighbours "
        "as a spike does (look at the raw signal there)"
    )


def cleaning_table(inputs: ReportInputs) -> Table | None:
    """One row per run and channel: filter applied or not, samples replaced, why."""
    rows = []
    for item in inputs.runs:
        stored = item.processing.get("cleaning") or {}
        if not stored:
            continue
        specs = {name: CleaningSpec.from_metadata(doc) for name, doc in stored.items()}
        times = _flag_times(item.clean_path, [n for n, s in specs.items() if s.applied])
        for name, spec in specs.items():
            flagged = times.get(name)
            count: Cell
            if spec.applied:
                n = 0 if flagged is None else int(flagged.size)
                count = Cell(str(n), float(n), numeric=True)
            else:
                count = Cell("none", 0.0, numeric=True)
            rows.append(
                [
                    text_cell(item.run.id),
                    text_cell(name),
                    text_cell("applied" if spec.applied else "not applied"),
                    count,
                    text_cell(plain_reason(spec, flagged)),
                ]
            )
    if not rows:
        return None
    note = (
        "What the outlier filter did to each recorded channel. A replaced sample takes the median "
        "of its window; a channel left as recorded is analysed exactly as recorded. Amplitudes "
        "in the channel's unit (m/s² for accelerations)."
    )
    columns = ["Run", "Channel", "Outlier filter", "Samples replaced", "What it did, and why"]
    return Table("cleaning", "Outlier filter, per channel", columns, rows, note)
