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
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.errors import ConfigError, DataError
from pipeline.model import Sine, StandParameters, simulate, simulate_activation
from pipeline.model.result import SimResult
from pipeline.stages.drive import Drive, measured_drive, nominal_drive
from pipeline.stages.measured_length import MeasuredLength, SampledLength
from pipeline.stages.progress import Advance, Progress, run_progress

if TYPE_CHECKING:
    from pipeline.config import Campaign, Run, Study
    from pipeline.layout import Layout

RUN_BEFORE_ACTIVATION = "locked"
STUDY_BEFORE_ACTIVATION = "absent"
STATE_COLUMNS = ("x_m", "phi_rad", "xd_m_s", "phid_rad_s")
SPECTRUM_MAX_HZ = 50.0


PARAMETER_SOURCES = ("auto", "campaign", "fitted")


def require_stand(campaign: Campaign, what: str) -> None:
    """Raise a clear error when a campaign without ``[stand]`` is asked for model work."""
    if campaign.stand is None:
        raise ConfigError(
            f"{campaign.path}: stand is missing: the campaign has no [stand], so {what}; add a "
            "[stand] table with the frame and pendulum parameters (design/physics.md) to use "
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
    configured = campaign.stand_parameters()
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


def simulate_campaign(
    campaign: Campaign,
    layout: Layout,
    run_ids: list[str] | None = None,
    progress: Progress | None = None,
    *,
    studies: bool = True,
    parameters: str = "auto",
) -> list[Path]:
    """Simulate the matching case of every run (or of ``run_ids``) and, unless ``run_ids`` is
    given or ``studies`` is false, every study. Returns the files written.

    ``parameters``: see :func:`stand_parameters` (by default the fitted parameters of
    ``aptmd fit`` when present and current, else the campaign's ``[stand]``).

    Runs of foreign data (no damper setting) are skipped; naming one in ``run_ids`` is an error,
    as is a run with neither a raw file nor an ``excitation_hz``. A campaign without ``[stand]``
    simulates nothing (``aptmd simulate`` says so before it calls this).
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
    else:
        runs = [run for run in campaign.runs if run.has_damper_setting]
    written = []
    for i, run in enumerate(runs):
        advance = run_progress(progress, run, i, len(runs))
        path = simulate_run(campaign, layout, run, parameters, advance)
        if path is not None:
            written.append(path)
    if progress is not None:
        progress("", len(runs), len(runs))
    if studies and not run_ids:
        written.extend(simulate_studies(campaign, layout, progress, parameters))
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
    drift = _imposed_drift(campaign, run, layout)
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
        return measured_drive(campaign, raw_path, table.name)
    acq = campaign.acquisition
    if run.excitation_hz is None or acq.sample_rate_hz is None or acq.duration_s is None:
        return None
    fs = float(acq.sample_rate_hz)
    sine = Sine(campaign.table_amplitude_m_s2(run), float(run.excitation_hz))
    warnings = ()
    if raw_path.exists():
        warnings = ("the campaign declares no table channel: driven by the nominal sine",)
    return nominal_drive(sine, fs, round(acq.duration_s * fs), warnings)


Piece = tuple[np.ndarray, SimResult]
"""The table acceleration over a stretch of a simulated run and the simulation there."""


def _imposed_drift(campaign: Campaign, run: Run, layout: Layout) -> Any:
    """The frame drift a policy run's keys imposed on the virtual stand, when its raw file
    says the virtual stand recorded it (a real structure's drift is what the model lacks)."""
    from pipeline.adaptive.scenario import run_drift
    from pipeline.store import read_run_schema

    raw_path = layout.raw_run(campaign.id, run.id)
    if run.policy is None or not raw_path.exists():
        return None
    meta, _ = read_run_schema(raw_path)
    if (meta.get("source") or {}).get("kind") != "virtual":
        return None
    return run_drift(campaign.stand_parameters(), run)


def run_length(campaign: Campaign, layout: Layout, run: Run, drive: Drive) -> MeasuredLength | None:
    """The measured cable length of a recorded run with a length channel, smoothed
    (:mod:`pipeline.stages.measured_length`); None without one, for a pendulum that is not
    free, or a run whose damper is released later (its matching case keeps ``length_m``)."""
    from pipeline.stages.measured_length import measured_length
    from pipeline.store import read_run_schema

    channel = campaign.channel_for_role("length")
    raw_path = layout.raw_run(campaign.id, run.id)
    if channel is None or not raw_path.exists() or run.pendulum != "free":
        return None
    if run.activation_s or drive.sine is not None or drive.warnings:
        return None  # a release, no measured drive, or a resampled one
    _, fields = read_run_schema(raw_path)
    if channel.name not in fields:
        return None
    window = campaign.processing.length_window_s
    return measured_length(raw_path, channel.name, drive.sample_rate_hz, window)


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


def case_metadata(params: StandParameters, run: Run, drive: Drive, first: Piece) -> dict:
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

    from pipeline.store import RunWriter, channel_metadata, run_metadata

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


def simulate_studies(
    campaign: Campaign,
    layout: Layout,
    progress: Progress | None = None,
    parameters: str = "auto",
    kind: str | None = None,
) -> list[Path]:
    """Every ``[[studies]]`` entry (or those of one ``kind``): time histories per activation
    time and their spectra, and the adaptive studies' tables (:mod:`pipeline.stages.adaptive`)."""
    written: list[Path] = []
    params = stand_parameters(campaign, layout, parameters)
    for index, study in enumerate(campaign.studies):
        if kind is not None and study.kind != kind:
            continue
        if study.kind == "adaptive":
            from pipeline.stages.adaptive import adaptive_study

            written.extend(adaptive_study(campaign, layout, study, index, progress, params))
            continue
        if study.kind != "activation":
            raise ConfigError(f"{campaign.path}: studies[{index}].kind = {study.kind!r} unknown")
        written.extend(activation_study(campaign, layout, study, index, progress, params))
    return written


def _activation_prefix(campaign: Campaign, index: int) -> str:
    """ "<index>-" when the campaign has more than one activation study, else ""."""
    several = sum(s.kind == "activation" for s in campaign.studies) > 1
    return f"{index}-" if several else ""


def _study_names(campaign: Campaign, index: int, activation_s: float) -> str:
    prefix = _activation_prefix(campaign, index)
    return f"{prefix}t0-{activation_s:g}s"


def activation_study(
    campaign: Campaign,
    layout: Layout,
    study: Study,
    index: int,
    progress: Progress | None = None,
    parameters: tuple[StandParameters, dict[str, Any]] | None = None,
) -> list[Path]:
    """The paper's activation-time study: released at each activation time, nominal sine.
    Each case is simulated and written chunk by chunk; only its frame acceleration is held,
    for its spectrum."""
    import pandas as pd

    from pipeline.store import write_table

    folder = layout.study_dir(campaign.id, study.kind)
    folder.mkdir(parents=True, exist_ok=True)
    fs = float(campaign.acquisition.sample_rate_hz)
    amplitude = campaign.acquisition.virtual.table_accel_amplitude_m_per_s2
    sine = Sine(amplitude, float(study.excitation_hz))
    params, origin = parameters or stand_parameters(campaign, layout, "campaign")
    drive = nominal_drive(sine, fs, round(study.duration_s * fs))
    run = _study_run(study)
    written, spectra = [], []
    for i, t0 in enumerate(study.activation_s):
        if progress is not None:
            progress(f"{study.kind} t0 = {t0:g} s", i, len(study.activation_s))
        info = {**dataclasses.asdict(study), "index": index, "before": STUDY_BEFORE_ACTIVATION}
        info["activation_s"] = float(t0)
        path = folder / f"{_study_names(campaign, index, t0)}.parquet"
        frame: list[np.ndarray] = []
        pieces = _kept_frame(study_case(params, study, drive, float(t0)), frame)
        first = next(pieces)
        extra = {
            "model": _released_metadata(params, study, drive, first, float(t0)),
            "study": info, "activation_s": float(t0), "parameters_source": origin,
        }  # fmt: skip
        written.append(write_simulation(path, campaign, run(t0), drive,
                                        itertools.chain([first], pieces), extra))  # fmt: skip
        spectra.append(_spectrum(np.concatenate(frame), fs, float(t0)))
    table = pd.concat(spectra, ignore_index=True)
    prefix = _activation_prefix(campaign, index)
    spectra_path = folder / f"{prefix}spectra.parquet"
    written.append(write_table(spectra_path, table, {"study": dataclasses.asdict(study)}))
    _remove_stale(folder, written, prefix)
    return written


def study_case(params: StandParameters, study: Study, drive: Drive, t0: float) -> Iterator[Piece]:
    """One case of the activation study, chunk by chunk (as :func:`matching_case`): without
    the pendulum mass until ``t0``, then released at the study's length."""
    state = None
    for t, table in drive.chunks():
        result = simulate_activation(
            params, t, excitation=drive.excitation(t, table), length_m=study.length_m,
            activation_s=t0, before=STUDY_BEFORE_ACTIVATION, initial_state=state,
        )  # fmt: skip
        state = result.final_state()
        yield table, result


def _kept_frame(pieces: Iterator[Piece], frame: list[np.ndarray]) -> Iterator[Piece]:
    """The pieces, their frame acceleration appended to ``frame`` (boundary samples once)."""
    for table, result in pieces:
        frame.append(result.frame_accel_m_s2[1:] if frame else result.frame_accel_m_s2)
        yield table, result


def _released_metadata(
    params: StandParameters, study: Study, drive: Drive, first: Piece, t0: float
) -> dict[str, Any]:
    """A study case's model metadata: that of the model after the release (a two-sample probe
    when the first chunk ends before it; none when the release is never within the study)
    and the activation."""
    _, result = first
    t = result.time_s
    never = t0 >= (drive.samples - 1) / drive.sample_rate_hz
    if t0 < t[-1] or never:
        model = model_metadata(result)
    else:
        probe = simulate_activation(
            params, t[:2], excitation=drive.sine, length_m=study.length_m, activation_s=t[0],
            before=STUDY_BEFORE_ACTIVATION,
        )  # fmt: skip
        model = model_metadata(probe)
    model["activation"] = {
        "activation_s": t0, "before": STUDY_BEFORE_ACTIVATION, "length_m": study.length_m,
    }  # fmt: skip
    return model


def _study_run(study: Study) -> Callable[[float], Any]:
    """A stand-in run (id, settings) for the metadata of one case of the study."""
    from pipeline.config import Run

    def run(t0: float) -> Any:
        return Run(
            id=f"t0-{t0:g}s".replace(".", "p"), label=f"activation at {t0:g} s",
            length_m=study.length_m, excitation_hz=study.excitation_hz, activation_s=float(t0),
        )  # fmt: skip

    return run


def _spectrum(values: np.ndarray, fs: float, activation_s: float) -> Any:
    """One-sided amplitude spectrum (Hann window, amplitude-corrected), m/s^2, to 50 Hz."""
    import pandas as pd

    window = np.hanning(values.size)
    amplitude = 2 * np.abs(np.fft.rfft(values * window)) / window.sum()
    f = np.fft.rfftfreq(values.size, 1 / fs)
    keep = f <= SPECTRUM_MAX_HZ
    return pd.DataFrame(
        {"activation_s": activation_s, "frequency_hz": f[keep], "amplitude_m_s2": amplitude[keep]}
    )


def _remove_stale(folder: Path, written: list[Path], prefix: str) -> None:
    """Remove this study's files from an earlier configuration (processed/ is rebuildable)."""
    keep = {p.name for p in written}
    for path in folder.glob(f"{prefix}*.parquet"):
        if path.name not in keep and (prefix or path.name[:1] in ("t", "s")):
            path.unlink()


def simulate_step(campaign: Campaign, layout: Layout, run_id: str) -> None:
    """``aptmd run``'s simulation of one run's matching case."""
    simulate_campaign(campaign, layout, run_ids=[run_id], studies=False)


def studies_step(campaign: Campaign, layout: Layout, kind: str) -> None:
    """``aptmd run``'s simulation of the campaign's studies of one kind (one folder)."""
    simulate_studies(campaign, layout, kind=kind)
