"""A campaign's simulations on disk: the model's parameters they use (the campaign's ``[stand]``
or ``aptmd fit``'s) and the simulated run file, in the raw format plus the model's states,
shared by the matching cases of runs (:mod:`pipeline.stages.simulate`) and the studies
(:mod:`pipeline.stages.studies`)."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.errors import ConfigError, DataError
from pipeline.model import StandParameters
from pipeline.model.result import SimResult
from pipeline.stages.drive import Drive
from pipeline.store import RunWriter, channel_metadata, run_metadata

if TYPE_CHECKING:
    from pipeline.config import Campaign, Run
    from pipeline.layout import Layout

STATE_COLUMNS = ("x_m", "phi_rad", "xd_m_s", "phid_rad_s")

Piece = tuple[np.ndarray, SimResult]
"""The table acceleration over a stretch of a simulated run and the simulation there."""


PARAMETER_SOURCES = ("auto", "campaign", "fitted")


def require_stand(campaign: Campaign, what: str) -> None:
    """Raise a clear error when a campaign without ``[stand]`` is asked for model work."""
    if campaign.stand is None:
        raise ConfigError(
            f"{campaign.path}: stand is missing: the campaign has no [stand], so {what}; add a "
            "[stand] table with the frame and pendulum parameters (docs/model.md) to use "
            "the model"
        )


def stand_parameters(
    campaign: Campaign, layout: Layout | None = None, source: str = "campaign"
) -> tuple[StandParameters, dict[str, Any]]:
    """Model parameters and where they come from.

    ``"campaign"``: the campaign's ``[stand]``. ``"fitted"``: ``fitted_parameters.json`` from
    ``aptmd fit`` (an error when missing or fitted to another version of the campaign file).
    ``"auto"``: the fitted ones when present and current, else the campaign's.
    """
    import json

    if source not in PARAMETER_SOURCES:
        raise ConfigError(f"parameters = {source!r}; expected one of {PARAMETER_SOURCES}")
    require_stand(campaign, "the model has no parameters")
    configured = StandParameters.from_stand(campaign.stand)
    path = None if layout is None else layout.fitted_parameters(campaign.id)
    if source == "campaign" or path is None or (source == "auto" and not path.exists()):
        return configured, {"source": "campaign [stand]"}
    try:
        doc = json.loads(path.read_text())
        stand = StandParameters(**doc["stand"])
    except FileNotFoundError:
        raise ConfigError(f"{path}: no fitted parameters; run 'aptmd fit' first") from None
    except (ValueError, KeyError, TypeError) as exc:
        message = f"{path}: not a fitted-parameters document ({exc}); re-run 'aptmd fit'"
        raise DataError(message) from None
    if doc.get("campaign_sha256") != campaign.sha256:
        if source == "fitted":
            raise DataError(f"{path}: fitted to another version of {campaign.path}; re-run fit")
        return configured, {
            "source": "campaign [stand]",
            "note": f"{path.name} ignored: fitted to another version of the campaign file",
        }
    return stand, {"source": f"fitted ({path.name}, method {doc.get('method')})"}


def write_simulation(
    path: Path,
    campaign: Campaign,
    run: Run,
    drive: Drive,
    pieces: Iterable[Piece],
    extra_meta: dict[str, Any] | None = None,
) -> Path:
    """Write a simulated run piece by piece in the raw format (channels by role) plus the
    model's states. A piece's last sample is the next piece's first: it is written once, from
    the later piece (which has the pendulum released, at a release on that sample)."""
    import pyarrow as pa

    pieces = iter(pieces)
    table, result = next(pieces)
    channels = [
        c for c in campaign.acquisition.channels if _role_values(c.role, table, result) is not None
    ]
    names = [c.name for c in channels]
    channel_meta = {c.name: channel_metadata(c, source="simulation") for c in channels}
    meta = run_metadata(
        campaign, run, source={"kind": "simulation", "drive": drive.description},
        status="complete", requested_hz=drive.sample_rate_hz, actual_hz=drive.sample_rate_hz,
        start_time=drive.start_time, warnings=list(drive.warnings),
    )  # fmt: skip
    meta["model"] = model_metadata(result)
    meta.update(extra_meta or {})
    states = dict.fromkeys(STATE_COLUMNS, pa.float64())
    with RunWriter(path, names, channel_meta, meta, replace=True, extra_columns=states) as writer:
        while True:
            following = next(pieces, None)
            rows = slice(None, -1 if following is not None else None)
            columns = {"time_s": result.time_s[rows]}
            for channel in channels:
                values = _role_values(channel.role, table, result)
                if values is None:
                    raise DataError(f"{path}: no {channel.role} signal in a later stretch")
                columns[channel.name] = values[rows]
            columns.update({name: getattr(result, name)[rows] for name in STATE_COLUMNS})
            writer.write(columns)
            if following is None:
                return path
            table, result = following


def _role_values(role: str, table: np.ndarray, result: SimResult) -> np.ndarray | None:
    """What a channel of this role reads in the simulation (None: nothing, e.g. the pendulum
    accelerometer of an absent pendulum, or an "other" channel)."""
    values = {
        "table": table,
        "frame": result.frame_accel_m_s2,
        "pendulum": result.pendulum_accel_m_s2,
        "length": result.length_m,
    }.get(role)
    return values if values is not None and np.all(np.isfinite(values)) else None


def model_metadata(result: SimResult) -> dict[str, Any]:
    """Parameters, equations, solver and tolerance of a simulation, JSON-ready."""
    keys = ("parameters", "kind", "pendulum", "equations", "nonlinear", "solver", "tolerance")
    model = {key: result.metadata.get(key) for key in keys}
    model["length"] = result.metadata.get("length")
    model["hold"] = result.metadata.get("excitation", {}).get("hold")
    if "activation" in result.metadata:
        model["activation"] = result.metadata["activation"]
    return model
