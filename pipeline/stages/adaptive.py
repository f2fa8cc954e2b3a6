"""The adaptive study in the simulate stage: run it and write its tables.

Written to ``processed/<id>/studies/adaptive/`` (``<n>-`` before each name when the campaign
has more than one adaptive study), every file a Parquet table of the store's format
(:func:`pipeline.store.write_table`, the study's settings in its metadata):

- ``policy-<name>.parquet``: per sample time_s, table_m_s2, frame_m_s2 (absolute frame
  acceleration), commanded_length_m, length_m (what the cable did), rate_m_s,
  identified_hz (the controller's estimate, held), excitation_hz and frame_hz (the truth);
- ``metrics.parquet``: one row per policy (:mod:`pipeline.adaptive.metrics`) with the
  reductions against no damper, the best fixed length and the oracle (%, positive: lower);
- ``intervals.parquet``: the steady amplitude per interval and policy;
- ``search.parquet``: the fixed lengths tried by the best-fixed search and their objective;
- ``robustness.parquet``: per robustness sample and policy, the stand's factors and metrics.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.adaptive.study import run_study
from pipeline.model import StandParameters
from pipeline.store import write_table

if TYPE_CHECKING:
    from pipeline.config import Campaign
    from pipeline.config_adaptive import AdaptiveStudy
    from pipeline.layout import Layout

COLUMNS = ("table_m_s2", "frame_m_s2", "commanded_length_m", "length_m", "rate_m_s",
           "identified_hz", "excitation_hz", "frame_hz")  # fmt: skip


def _prefix(campaign: Campaign, index: int) -> str:
    adaptive = [i for i, s in enumerate(campaign.studies) if s.kind == "adaptive"]
    return f"{index}-" if len(adaptive) > 1 else ""


def adaptive_study(
    campaign: Campaign,
    layout: Layout,
    study: AdaptiveStudy,
    index: int,
    progress: Any = None,
    parameters: tuple[StandParameters, dict[str, Any]] | None = None,
) -> list[Path]:
    """Run one adaptive study and write its files; returns them."""
    import pandas as pd

    params, origin = parameters if parameters is not None else (None, {})
    if params is None:
        params = StandParameters.from_stand(campaign.stand)
    folder = layout.study_dir(campaign.id, "adaptive")
    folder.mkdir(parents=True, exist_ok=True)
    prefix = _prefix(campaign, index)
    steps = {"n": 0}

    def tell(what: str) -> None:
        steps["n"] += 1
        if progress is not None:
            progress(f"adaptive: {what}", steps["n"], steps["n"] + 1)

    acq = campaign.acquisition
    assert acq.sample_rate_hz is not None  # a campaign with [stand] records
    result = run_study(params, study, float(acq.sample_rate_hz),
                       acq.virtual.table_accel_amplitude_m_per_s2, tell)  # fmt: skip
    meta = {
        "study": {**dataclasses.asdict(study), "index": index},
        "scenario": result.scenario.describe(),
        "actuator": result.actuator.describe(),
        "stand": params.as_dict(),
        "parameters_source": origin,
        "best_fixed_m": result.best_fixed_m,
    }
    written = []
    for name, run in result.runs.items():
        frame = pd.DataFrame(
            {"time_s": run.time_s, **{c: np.asarray(getattr(run, c), dtype=float) for c in COLUMNS}}
        )
        path = folder / f"{prefix}policy-{name}.parquet"
        stats = {k: v for k, v in run.stats.items() if not k.endswith("_s")}  # no wall times
        written.append(write_table(path, frame, {**meta, "policy": name, "stats": stats}))
    tables = {"metrics": result.metrics, "intervals": result.intervals,
              "search": result.search, "robustness": result.robustness}  # fmt: skip
    for name, rows in tables.items():
        path = folder / f"{prefix}{name}.parquet"
        written.append(write_table(path, pd.DataFrame(rows), meta))
    keep = {p.name for p in written}
    for path in folder.glob(f"{prefix}*.parquet"):
        if path.name not in keep and (prefix or not path.name[:1].isdigit()):
            path.unlink()
    return written
