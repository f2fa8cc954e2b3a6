"""The simulation-only studies of a campaign (``[[studies]]``), one folder per kind under
``processed/<id>/studies/``: the paper's activation-time study here, the adaptive study in
:mod:`pipeline.stages.adaptive`.

In the ``activation`` study the inactive damper has no pendulum mass, as in the paper's
simulations (its t0 = 90 s case is "a system without an absorber", resonant before the
activation); in a run the mass is on the frame, locked, before its release
(:mod:`pipeline.stages.simulate`).
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.config import Run
from pipeline.config_adaptive import AdaptiveStudy
from pipeline.errors import ConfigError
from pipeline.model import Sine, StandParameters, simulate_activation
from pipeline.stages.adaptive import adaptive_study
from pipeline.stages.drive import Drive, nominal_drive
from pipeline.stages.progress import Progress
from pipeline.stages.simulation_files import (
    Piece,
    model_metadata,
    stand_parameters,
    write_simulation,
)
from pipeline.store import write_table

if TYPE_CHECKING:
    from pipeline.config import Campaign, Study
    from pipeline.layout import Layout

STUDY_BEFORE_ACTIVATION = "absent"
SPECTRUM_MAX_HZ = 50.0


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
        if isinstance(study, AdaptiveStudy):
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

    folder = layout.study_dir(campaign.id, study.kind)
    folder.mkdir(parents=True, exist_ok=True)
    assert campaign.acquisition.sample_rate_hz is not None  # a campaign with [stand] records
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
        assert drive.sine is not None  # a study is driven by the nominal sine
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


def studies_step(campaign: Campaign, layout: Layout, kind: str) -> None:
    """``aptmd run``'s simulation of the campaign's studies of one kind (one folder)."""
    simulate_studies(campaign, layout, kind=kind)
