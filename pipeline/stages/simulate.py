"""The simulate stage: matching cases of a campaign's runs and its simulation-only studies.

Matching case of a run: the model with the run's damper setting (pendulum mode, length,
activation time), driven by the run's measured table acceleration when a raw run exists (its
gross errors removed with the campaign's outlier filter settings), otherwise by the nominal
excitation: a sine at the run's ``excitation_hz`` with the campaign's table amplitude, at the
campaign's sample rate and duration. Written to ``processed/<id>/sim/<run>.parquet`` in the raw
format, column for column with the measured run (the table and frame channels by their names,
the frame column being the absolute acceleration) plus the model's states.

Activation (see :mod:`pipeline.model.activation`): the damper is inactive until the activation
time, then released at its length. In a run (``activation_s > 0``) the pendulum mass is on the
frame, locked, before its release, as on the stand (and in the virtual stand). In the
``activation`` study the inactive damper has no pendulum mass, as in the paper's simulations
(its t0 = 90 s case is "a system without an absorber", resonant before the activation).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pipeline.acquire.salvage import lacks_matching_case
from pipeline.adaptive.scenario import run_drift
from pipeline.errors import ConfigError, DataError
from pipeline.model import Sine, StandParameters, simulate, simulate_activation
from pipeline.stages.drive import Drive, measured_drive, nominal_drive
from pipeline.stages.measured_length import MeasuredLength, SampledLength, measured_length
from pipeline.stages.progress import Advance, Progress, run_progress
from pipeline.stages.run_source import imposed_drift
from pipeline.stages.simulation_files import (
    Piece,
    model_metadata,
    stand_parameters,
    write_simulation,
)
from pipeline.store import read_run_schema

if TYPE_CHECKING:
    from pipeline.config import Campaign, Run
    from pipeline.layout import Layout

RUN_BEFORE_ACTIVATION = "locked"


def simulate_campaign(
    campaign: Campaign,
    layout: Layout,
    run_ids: list[str] | None = None,
    progress: Progress | None = None,
    *,
    parameters: str = "auto",
) -> list[Path]:
    """Simulate the matching case of every run (or of ``run_ids``); return the files written
    (the studies: :func:`pipeline.stages.studies.simulate_studies`).

    ``parameters``: see :func:`stand_parameters` (by default the fitted parameters of
    ``aptmd fit`` when present and current, else the campaign's ``[stand]``).

    Runs of foreign data (no damper setting) and salvaged runs measured after a gap are
    skipped (a salvaged run measured over its first stretch is simulated over it); naming
    one in ``run_ids`` is an error, as is a run with neither a raw file nor an ``excitation_hz``.
    A campaign without ``[stand]`` simulates nothing (``aptmd simulate`` says so before it
    calls this).
    """
    if campaign.stand is None:
        return []
    if run_ids:
        runs = [campaign.run(rid) for rid in run_ids]
        for run in runs:
            if not run.has_damper_setting:
                raise ConfigError(
                    f"{campaign.path}: run {run.id!r} has no damper setting (no length_m and "
                    "pendulum is not 'absent' or 'locked'), so it has no matching case"
                )
    else:  # a salvaged run measured after a gap has none (``aptmd simulate`` says so)
        runs = [
            run
            for run in campaign.runs
            if run.has_damper_setting
            and not lacks_matching_case(layout.raw_run(campaign.id, run.id))
        ]
    written = []
    for i, run in enumerate(runs):
        advance = run_progress(progress, run, i, len(runs))
        path = simulate_run(campaign, layout, run, parameters, advance)
        if path is not None:
            written.append(path)
    if progress is not None:
        progress("", len(runs), len(runs))
    return written


def simulate_run(
    campaign: Campaign,
    layout: Layout,
    run: Run,
    parameters: str = "auto",
    advance: Advance | None = None,
) -> Path | None:
    """Write the matching case of one run; None when nothing can drive it (no raw, no sine).
    ``advance(done, total)``: samples simulated so far, called after each chunk."""
    drive = run_drive(campaign, layout, run)
    if drive is None:
        return None
    length = run_length(campaign, layout, run, drive)
    if length is None and run.pendulum == "free" and (run.length_m is None or run.policy):
        return None  # a policy run not yet recorded: its length is known only once measured
    params, origin = stand_parameters(campaign, layout, parameters)
    path = layout.sim_run(campaign.id, run.id)
    path.parent.mkdir(parents=True, exist_ok=True)
    if drive.samples < 2:  # a nominal drive of a duration shorter than two samples
        raise ConfigError(
            f"{campaign.path}: run {run.id!r} would be simulated over {drive.samples} sample(s) "
            "(duration_s x sample_rate_hz); at least 2 are needed"
        )
    drift = None  # the frame drift a policy run's keys imposed on the virtual stand
    if imposed_drift(campaign, layout, run) is not None:
        drift = run_drift(StandParameters.from_stand(campaign.stand), run)
    case = matching_case(params, run, drive, length, drift)
    pieces = _advancing(case, drive.samples, advance)
    first = next(pieces)
    extra = {"model": case_metadata(params, run, drive, first), "parameters_source": origin}
    if length is not None:
        extra["measured_length"] = length.description
    if drift is not None and length is not None and length.schedule is not None:
        extra["imposed_drift"] = drift.describe()
    return write_simulation(path, campaign, run, drive, itertools.chain([first], pieces), extra)


def run_drive(campaign: Campaign, layout: Layout, run: Run) -> Drive | None:
    """The measured table acceleration of the raw run, else the nominal sine (None if neither)."""
    raw_path = layout.raw_run(campaign.id, run.id)
    table = campaign.channel_for_role("table")
    if raw_path.exists() and table is not None:
        return measured_drive(campaign, run, raw_path, table.name)
    acq = campaign.acquisition
    if run.excitation_hz is None or acq.sample_rate_hz is None or acq.duration_s is None:
        return None
    fs = float(acq.sample_rate_hz)
    sine = Sine(campaign.table_amplitude_m_s2(run), float(run.excitation_hz))
    warnings: tuple[str, ...] = ()
    if raw_path.exists():
        warnings = ("the campaign declares no table channel: driven by the nominal sine",)
    return nominal_drive(sine, fs, round(acq.duration_s * fs), warnings)


def run_length(campaign: Campaign, layout: Layout, run: Run, drive: Drive) -> MeasuredLength | None:
    """The measured cable length of a recorded run with a length channel, smoothed
    (:mod:`pipeline.stages.measured_length`); None without one, for a pendulum that is not
    free, or without a measured drive (or with a resampled one). A run whose damper is
    released later (``activation_s > 0``) is simulated at one length: the measured one when
    the cable stood still, and a :class:`DataError` when it moved."""
    channel = campaign.channel_for_role("length")
    raw_path = layout.raw_run(campaign.id, run.id)
    if channel is None or not raw_path.exists() or run.pendulum != "free":
        return None
    if drive.sine is not None or drive.resampled:
        return None  # no measured drive, or a resampled one
    _, fields = read_run_schema(raw_path)
    if channel.name not in fields:
        return None
    window = campaign.processing.length_window_s
    length = measured_length(raw_path, channel.name, drive.sample_rate_hz, window, drive.samples)
    if run.activation_s and length.schedule is not None:
        moved_mm = 1e3 * float(length.description["moved_m"])
        raise DataError(
            f"{raw_path}: run {run.id!r} is released at activation_s = {run.activation_s:g} s, "
            f"and its length channel {channel.name!r} departs from its median by up to "
            f"{moved_mm:.1f} mm; the matching case of a release holds one cable length, so "
            "this run has none: remove activation_s if the damper swung from the start"
        )
    return length


def matching_case(
    params: StandParameters,
    run: Run,
    drive: Drive,
    length: MeasuredLength | None = None,
    drift: Any = None,
) -> Iterator[Piece]:
    """Simulate one run's damper setting under its drive, chunk by chunk: each chunk continues
    from the state the one before ended in (consecutive chunks share their boundary sample).
    ``length``: the measured cable length, which replaces ``run.length_m``; ``drift``: the
    frame's k(t), c(t) that a policy run imposed on the virtual stand (with a moving cable)."""
    if length is not None and length.schedule is not None:
        yield from _measured_length_case(params, drive, length.schedule, drift)
        return
    if length is not None:
        run = dataclasses.replace(run, length_m=length.constant_m)
    state = None
    released = None
    for t, table in drive.chunks():
        excitation = drive.excitation(t, table)
        if released is None:
            released = run.pendulum == "free" and float(run.activation_s or 0.0) > t[0]
        if released:
            assert run.length_m is not None  # a free pendulum has its length (at load)
            result = simulate_activation(
                params, t, excitation=excitation, length_m=run.length_m,
                activation_s=run.activation_s, before=RUN_BEFORE_ACTIVATION, initial_state=state,
            )  # fmt: skip
        else:
            result = simulate(params, t, excitation=excitation, length=run.length_m,
                              pendulum=run.pendulum, initial_state=state)  # fmt: skip
        state = result.final_state()
        yield table, result


def _measured_length_case(
    params: StandParameters, drive: Drive, schedule: SampledLength, drift: Any
) -> Iterator[Piece]:
    """The matching case through the variable-length equations (Magnus, sample by sample)
    with the measured l, l', l'' (and the imposed k(t), c(t) of ``drift`` when given)."""
    state, lo = None, 0
    frame = {} if drift is None else {"stiffness": drift.stiffness, "damping": drift.damping}
    for t, table in drive.chunks():
        hi = lo + t.size - 1
        piece = dataclasses.replace(schedule.piece(lo, hi), start_s=float(t[0]))
        result = simulate(params, t, excitation=drive.excitation(t, table), length=piece,
                          solver="magnus", initial_state=state, **frame)  # fmt: skip
        state, lo = result.final_state(), hi
        yield table, result


def _advancing(pieces: Iterator[Piece], total: int, advance: Advance | None) -> Iterator[Piece]:
    """The pieces, telling ``advance`` how many samples each brought the run to."""
    done = 0
    for table, result in pieces:
        yield table, result
        done += result.time_s.size - 1  # the last sample is the next piece's first
        if advance is not None:
            advance(min(done + 1, total), total)


def case_metadata(params: StandParameters, run: Run, drive: Drive, first: Piece) -> dict[str, Any]:
    """The model's metadata for a run's matching case, known before its chunks are simulated:
    that of the model after the release (a two-sample probe on the first chunk's grid), and
    the release time, which a sampled drive moves to the first sample at or after it."""
    table, result = first
    t = result.time_s
    activation = float(run.activation_s or 0.0)
    if run.pendulum != "free" or activation <= t[0]:
        return model_metadata(result)
    probe = simulate(params, t[:2], excitation=drive.excitation(t[:2], table[:2]),
                     length=run.length_m)  # fmt: skip
    model = model_metadata(probe)
    last = t[0] + (drive.samples - 1) / drive.sample_rate_hz
    if drive.sine is None and activation < last:
        steps = math.ceil((activation - t[0]) * drive.sample_rate_hz - 1e-9)
        activation = float(t[0] + steps / drive.sample_rate_hz)
    model["activation"] = {
        "activation_s": activation,
        "before": RUN_BEFORE_ACTIVATION,
        "length_m": run.length_m,
    }
    return model


def simulate_step(campaign: Campaign, layout: Layout, run_id: str) -> None:
    """``aptmd run``'s simulation of one run's matching case."""
    simulate_campaign(campaign, layout, run_ids=[run_id])
