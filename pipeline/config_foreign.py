"""What a campaign file implies beyond its tables: the channels of a campaign of foreign
recordings (declared through its runs' ``columns`` and ``units``), and what a campaign needs for
what it asks (channels, an ``[acquisition]``, a ``[stand]``, the channels and actuator of runs
with a policy), reported with every other problem of the file at once."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from pipeline.config_rules import ID_PATTERN
from pipeline.config_stand import check_policy_needs
from pipeline.config_types import ROLES, Acquisition, Channel
from pipeline.errors import ConfigError

if TYPE_CHECKING:
    from pipeline.config_adaptive import AdaptiveStudy
    from pipeline.config_types import Run, Stand, Study


def acquisition_from_runs(path: Path, items: Any) -> Any:
    """The channels of a campaign without ``[acquisition]``: those the runs' ``columns`` and
    ``units`` name, in order of appearance; a channel named like a role (table, frame,
    pendulum) has that role, any other the role "other"."""
    names: list[str] = []
    for i, item in enumerate(items if isinstance(items, list) else []):
        for what in ("columns", "units"):
            mapping = item.get(what) if isinstance(item, dict) else None
            mapping = mapping if isinstance(mapping, dict) else {}
            for name in mapping:
                if name in names:
                    continue
                if not isinstance(name, str) or not ID_PATTERN.match(name) or name == "time_s":
                    raise ConfigError(
                        f"{path}: runs[{i}].{what}.{name} = {mapping[name]!r}: a channel name "
                        "must match [a-z0-9][a-z0-9_-]* and not be 'time_s'; name the channel "
                        'by its role, e.g. frame = "..."'
                    )
                names.append(name)
    channels = tuple(Channel(n, n if n in ROLES else "other") for n in names)
    return Acquisition(None, None, None, channels, declared=False)


def check_needs(
    path: Path,
    stand: Stand | None,
    acquisition: Acquisition,
    runs: tuple[Run, ...],
    studies: tuple[Study | AdaptiveStudy, ...],
    problems: list[str],
) -> None:
    """What a campaign needs for what it asks: channels; an ``[acquisition]`` for runs aptmd
    records; a ``[stand]`` for the virtual stand and for simulation-only studies."""
    recorded = [r for r in runs if r.source is None]
    if not acquisition.channels:
        problems.append(
            "no channels: a campaign declares its channels with [[acquisition.channels]] blocks "
            'or through its runs\' columns (e.g. columns = { frame = "Acceleration" })'
        )
    if not acquisition.declared:
        for run in recorded:
            i = runs.index(run)
            problems.append(
                f"runs[{i}].source is missing: run {run.id!r} has no recording to ingest and the "
                'campaign has no [acquisition] to record it with; add source = "<file>" '
                "(relative to the campaign file), or an [acquisition] table"
            )
    if stand is None and acquisition.backend == "virtual" and recorded:
        problems.append(
            "stand is missing: the virtual stand simulates the runs it records "
            f"({', '.join(r.id for r in recorded)}) with the model; add a [stand] table "
            "(docs/model.md), or give those runs a source"
        )
    if studies and not acquisition.declared:
        problems.append(
            "acquisition is missing: [[studies]] are simulated at [acquisition]'s sample_rate_hz; "
            "add an [acquisition] table, or remove the [[studies]] blocks"
        )
    check_policy_needs(acquisition, runs, problems)
    if stand is None and studies:
        problems.append(
            "stand is missing: [[studies]] are simulated with the model; add a [stand] table, or "
            "remove the [[studies]] blocks"
        )
