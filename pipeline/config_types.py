"""The campaign's typed objects: frozen dataclasses of the campaign file's tables (loaded and
checked by :func:`pipeline.config.load_campaign`, which is where they are imported from)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pipeline.config_adaptive import AdaptiveStudy
from pipeline.config_stand import StandActuator
from pipeline.errors import ConfigError

ROLES = ("table", "frame", "pendulum", "length", "other")
PENDULUM_STATES = ("free", "absent", "locked")
BACKENDS = ("virtual", "daqmx")
STUDY_KINDS = ("activation", "adaptive")


@dataclass(frozen=True)
class Stand:
    """The frame + pendulum model parameters (SI units, see docs/model.md)."""

    frame_mass_kg: float
    pendulum_mass_kg: float
    frame_stiffness_n_per_m: float
    frame_damping_n_s_per_m: float
    pendulum_damping_n_m_s: float
    gravity_m_per_s2: float = 9.81


@dataclass(frozen=True)
class Channel:
    """One acquisition channel; the hardware keys matter only for the daqmx backend."""

    name: str
    role: str
    physical_channel: str | None = None
    sensitivity_mv_per_g: float | None = None
    range_g: float | None = None
    coupling: str = "ac"
    iepe_current_ma: float = 2.0
    sensitivity_v_per_m: float | None = None  # a length sensor's output (role "length")
    offset_v: float = 0.0  # its output at zero length
    range_v: float | None = None  # its analog-input range, +- this value (daqmx)


@dataclass(frozen=True)
class Virtual:
    """The simulated stand's settings: realistic, seeded, deterministic."""

    seed: int = 1
    table_accel_amplitude_m_per_s2: float = 0.383
    noise_rms_m_per_s2: float = 0.02
    spikes_per_s: float = 0.5
    length_noise_rms_m: float = 1e-5  # a cable-length sensor's noise


@dataclass(frozen=True)
class Acquisition:
    """How aptmd records runs; a campaign of foreign recordings has no ``[acquisition]``
    (``declared`` false, no backend, rate or duration) and its channels come from the runs'
    ``columns`` and ``units``."""

    backend: str | None
    sample_rate_hz: float | None
    duration_s: float | None
    channels: tuple[Channel, ...]
    virtual: Virtual = field(default_factory=Virtual)
    declared: bool = True
    actuator: StandActuator | None = None  # [acquisition.actuator]


@dataclass(frozen=True)
class Processing:
    outlier_window_s: float | None = None  # None: pipeline.signal.cleaning's default window
    outlier_threshold: float | None = None  # None: the extreme-value level of the record
    settling_band: float = 0.05
    steady_window_s: float = 20.0
    error_windows: int = 5
    length_window_s: float = 0.1  # Savitzky-Golay window of a measured cable length
    spectrum_max_hz: float | None = None  # None: 1 kHz (at most each run's Nyquist frequency)


@dataclass(frozen=True)
class Run:
    """One run of a campaign: acquired (no ``source``) or ingested from a recording."""

    id: str
    label: str = ""
    pendulum: str = "free"
    length_m: float | None = None
    excitation_hz: float | None = None
    reference: str | None = None
    activation_s: float = 0.0
    table_accel_amplitude_m_per_s2: float | None = None
    source: Path | None = None
    columns: Mapping[str, str] = field(default_factory=dict)
    units: Mapping[str, str] = field(default_factory=dict)
    time_column: str | None = None
    sample_rate_hz: float | None = None
    note: str = ""
    expected_peak_m_s2: float | None = None  # a published or expected value to compare with
    expected_note: str = ""  # where the expected value comes from
    duration_s: float | None = None  # None: [acquisition]'s duration_s
    steady_window_s: float | None = None  # None: [processing]'s steady_window_s
    # a retuning policy in the loop (pipeline.config_stand.RUN_POLICIES), with its keys
    policy: str | None = None
    update_s: float | None = None
    window_s: float | None = None
    identify_low_hz: float | None = None
    identify_high_hz: float | None = None
    drift: str | None = None
    stiffness_change: float | None = None
    damping_change: float | None = None
    change_s: float | None = None
    change_duration_s: float | None = None

    @property
    def has_damper_setting(self) -> bool:
        """False for foreign data: no length, no policy and no absent/locked pendulum."""
        known = self.length_m is not None or self.policy is not None
        return known or self.pendulum in ("absent", "locked")


@dataclass(frozen=True)
class Study:
    """A simulation-only study shown in the report (the paper's activation-time study)."""

    kind: str
    length_m: float
    excitation_hz: float
    activation_s: tuple[float, ...]
    duration_s: float


@dataclass(frozen=True)
class Campaign:
    path: Path
    sha256: str
    id: str
    title: str
    operator: str
    notes: str
    stand: Stand | None  # None: no [stand], nothing is simulated
    acquisition: Acquisition
    processing: Processing
    runs: tuple[Run, ...]
    studies: tuple[Study | AdaptiveStudy, ...]
    document: Mapping[str, Any] = field(repr=False, compare=False, default_factory=dict)

    def run(self, run_id: str) -> Run:
        for run in self.runs:
            if run.id == run_id:
                return run
        known = ", ".join(r.id for r in self.runs)
        raise ConfigError(f"{self.path}: no run {run_id!r} in this campaign (runs: {known})")

    @property
    def simulates(self) -> bool:
        """Whether the model simulates runs of this campaign (it has a ``[stand]``)."""
        return self.stand is not None

    def channel_for_role(self, role: str) -> Channel | None:
        """The first channel with this role, or None."""
        return next((c for c in self.acquisition.channels if c.role == role), None)

    def duration_s(self, run: Run) -> float:
        """How long aptmd records ``run``: its own ``duration_s``, else [acquisition]'s."""
        duration = run.duration_s or self.acquisition.duration_s
        if duration is None:
            raise ConfigError(f"{self.path}: run {run.id!r}: no duration_s, and no [acquisition]")
        return float(duration)

    def processing_for(self, run: Run) -> Processing:
        """The processing settings of ``run``: [processing]'s, with the run's own
        ``steady_window_s`` where it gives one (a short or retuned run's steady state)."""
        if run.steady_window_s is None:
            return self.processing
        return dataclasses.replace(self.processing, steady_window_s=run.steady_window_s)

    def table_amplitude_m_s2(self, run: Run) -> float:
        """The table amplitude for nominal simulation and the virtual stand."""
        if run.table_accel_amplitude_m_per_s2 is not None:
            return run.table_accel_amplitude_m_per_s2
        return self.acquisition.virtual.table_accel_amplitude_m_per_s2
