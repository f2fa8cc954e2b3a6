"""Campaign files (TOML) loaded into frozen, typed objects.

The key names are the contract of ``design/architecture.md``: a campaign file declares the stand,
the acquisition, the processing settings, the runs and the simulation-only studies. Every error
names the file, the dotted key, the value, the rule and a fix; unknown keys are errors, because a
misspelt key silently ignored is the worst bug a lab configuration can have.
"""

from __future__ import annotations

import dataclasses
import hashlib
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pipeline.config_adaptive import AdaptiveStudy
from pipeline.config_foreign import acquisition_from_runs, check_needs
from pipeline.config_rules import ID_PATTERN, Section, check_limits, combined_message, id_problem
from pipeline.config_stand import (
    StandActuator,
    check_channel_keys,
    check_run_policy,
    daqmx_channel_keys,
    load_stand_actuator,
    run_policy_keys,
)
from pipeline.errors import ConfigError

if TYPE_CHECKING:
    from pipeline.model import StandParameters

ROLES = ("table", "frame", "pendulum", "length", "other")
PENDULUM_STATES = ("free", "absent", "locked")
BACKENDS = ("virtual", "daqmx")
STUDY_KINDS = ("activation", "adaptive")


@dataclass(frozen=True)
class Stand:
    """The frame + pendulum model parameters (SI units, see design/physics.md)."""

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

    def stand_parameters(self) -> StandParameters:
        """The model's parameters, from ``[stand]``."""
        from pipeline.model import StandParameters  # the model's solvers import scipy

        if self.stand is None:
            raise ConfigError(f"{self.path}: no [stand]: the model's parameters are needed here")
        return StandParameters(**dataclasses.asdict(self.stand))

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

    def table_amplitude_m_s2(self, run: Run) -> float:
        """The table amplitude for nominal simulation and the virtual stand."""
        if run.table_accel_amplitude_m_per_s2 is not None:
            return run.table_accel_amplitude_m_per_s2
        return self.acquisition.virtual.table_accel_amplitude_m_per_s2


def validate_id(value: str, what: str = "id") -> str:
    """Check that an id is safe as a folder or file name; return it."""
    if not isinstance(value, str) or not ID_PATTERN.match(value):
        raise ConfigError(
            f"{what} {value!r} is not a valid id: use lower-case letters, digits, '-' and '_', "
            "starting with a letter or digit (no '/', '..', spaces or dots)"
        )
    problem = id_problem(value)
    if problem is not None:
        raise ConfigError(f"{what} {value!r} is not a valid id: it {problem[0]}; {problem[1]}")
    return value


def load_campaign(path: str | Path) -> Campaign:
    """Load and validate a campaign file.

    Raises
    ------
    ConfigError
        Naming the file, the dotted key, the value, the rule and a fix.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"{path}: campaign file not found") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the campaign file ({exc.strerror})") from None
    try:
        doc = tomllib.loads(data.decode("utf-8-sig"))  # Windows Notepad starts with a BOM
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc}); fix the syntax at that place") from None
    problems: list[str] = []  # missing keys, reported all at once
    try:
        parts = _load_parts(path, doc, problems)
    except ConfigError as exc:
        if not problems:
            raise
        problems.append(str(exc).removeprefix(f"{path}: "))
        parts = None
    if problems:
        raise ConfigError(combined_message(path, problems))
    assert parts is not None
    cid, title, operator, notes, stand, acquisition, processing, runs, studies = parts
    loaded = Campaign(
        path=path.resolve(),
        sha256=hashlib.sha256(data).hexdigest(),
        id=cid,
        title=title,
        operator=operator,
        notes=notes,
        stand=stand,
        acquisition=acquisition,
        processing=processing,
        runs=runs,
        studies=studies,
        document=doc,
    )
    check_limits(loaded, path)
    return loaded


def _load_parts(path: Path, doc: dict[str, Any], problems: list[str]) -> tuple[Any, ...]:
    top = Section(path, "", doc, problems)
    campaign = Section(path, "campaign", top.get("campaign", "table"), problems)
    cid = campaign.get("id", "string", id=True)
    title = campaign.get("title", "string", cid)
    operator = campaign.get("operator", "string", "")
    notes = campaign.get("notes", "string", "")
    campaign.finish()
    stand = None
    if "stand" in doc:
        stand = _load_stand(Section(path, "stand", top.get("stand", "table"), problems))
    top.used.add("stand")
    if "acquisition" in doc:
        table = top.get("acquisition", "table")
        acquisition = _load_acquisition(path, Section(path, "acquisition", table, problems))
    else:
        top.used.add("acquisition")
        acquisition = acquisition_from_runs(path, doc.get("runs"))
    processing = _load_processing(
        Section(path, "processing", top.get("processing", "table", {}), problems)
    )
    runs = _load_runs(path, top.get("runs", "array of tables"), acquisition, problems)
    studies = _load_studies(path, top.get("studies", "array of tables", []), problems)
    top.finish()
    check_needs(path, stand, acquisition, runs, studies, problems)
    return cid, title, operator, notes, stand, acquisition, processing, runs, studies


def _load_stand(s: Section) -> Stand:
    stand = Stand(
        frame_mass_kg=s.get("frame_mass_kg", "number", gt=0),
        pendulum_mass_kg=s.get("pendulum_mass_kg", "number", ge=0),
        frame_stiffness_n_per_m=s.get("frame_stiffness_n_per_m", "number", ge=0),
        frame_damping_n_s_per_m=s.get("frame_damping_n_s_per_m", "number", ge=0),
        pendulum_damping_n_m_s=s.get("pendulum_damping_n_m_s", "number", ge=0),
        gravity_m_per_s2=s.get("gravity_m_per_s2", "number", 9.81, gt=0),
    )
    s.finish()
    return stand


def _load_acquisition(path: Path, s: Section) -> Acquisition:
    backend = s.get("backend", "string", "virtual", choices=BACKENDS)
    rate = s.get("sample_rate_hz", "number", gt=0)
    duration = s.get("duration_s", "number", gt=0)
    raw_channels = s.get("channels", "array of tables")
    if not isinstance(raw_channels, list) or not raw_channels:
        s.fail(
            "acquisition.channels",
            raw_channels,
            "must list at least one channel",
            "add [[acquisition.channels]] blocks with name and role",
        )
    channels: list[Channel] = []
    for i, item in enumerate(raw_channels):
        c = Section(path, f"acquisition.channels[{i}]", item, s.problems)
        name, role = c.get("name", "string", id=True), c.get("role", "string", choices=ROLES)
        length = role == "length"  # a cable-length sensor: a voltage, no IEPE, DC
        channel = Channel(
            name=name,
            role=role,
            physical_channel=c.get("physical_channel", "string", None),
            sensitivity_mv_per_g=c.get("sensitivity_mv_per_g", "number", None, gt=0),
            range_g=c.get("range_g", "number", None, gt=0),
            coupling=c.get("coupling", "string", "dc" if length else "ac", choices=("ac", "dc")),
            iepe_current_ma=c.get("iepe_current_ma", "number", 0.0 if length else 2.0, ge=0),
            sensitivity_v_per_m=c.get("sensitivity_v_per_m", "number", None),
            offset_v=c.get("offset_v", "number", 0.0),
            range_v=c.get("range_v", "number", None, gt=0),
        )
        c.finish()
        check_channel_keys(c, f"acquisition.channels[{i}]", channel)
        if channel.name in ("time_s",) or channel.name in [ch.name for ch in channels]:
            c.fail(
                f"acquisition.channels[{i}].name",
                channel.name,
                "must be unique and not 'time_s'",
                "give every channel its own name",
            )
        if backend == "daqmx":
            for key in daqmx_channel_keys(channel):
                if getattr(channel, key) is None:
                    c.fail(
                        f"acquisition.channels[{i}].{key}",
                        None,
                        "is required for the daqmx backend",
                        f'add {key} = ... to this channel, or use backend = "virtual"',
                    )
        channels.append(channel)
    virtual = Virtual()
    if "virtual" in s.table:
        v = Section(path, "acquisition.virtual", s.get("virtual", "table"), s.problems)
        virtual = Virtual(
            seed=v.get("seed", "integer", 1, ge=0),
            table_accel_amplitude_m_per_s2=v.get(
                "table_accel_amplitude_m_per_s2", "number", 0.383, ge=0
            ),
            noise_rms_m_per_s2=v.get("noise_rms_m_per_s2", "number", 0.02, ge=0),
            spikes_per_s=v.get("spikes_per_s", "number", 0.5, ge=0),
            length_noise_rms_m=v.get("length_noise_rms_m", "number", 1e-5, ge=0),
        )
        v.finish()
    actuator = None
    if "actuator" in s.table:
        actuator = load_stand_actuator(
            Section(path, "acquisition.actuator", s.get("actuator", "table"), s.problems),
            backend,
        )
    s.used.add("actuator")
    s.finish()
    return Acquisition(backend, rate, duration, tuple(channels), virtual, actuator=actuator)


def _load_processing(s: Section) -> Processing:
    p = Processing(
        outlier_window_s=s.get("outlier_window_s", "number", None, gt=0),
        outlier_threshold=s.get("outlier_threshold", "number", None, gt=0),
        settling_band=s.get("settling_band", "number", 0.05, gt=0, lt=1),
        steady_window_s=s.get("steady_window_s", "number", 20.0, gt=0),
        error_windows=s.get("error_windows", "integer", 5, ge=1),
        length_window_s=s.get("length_window_s", "number", 0.1, gt=0),
    )
    s.finish()
    return p


def _load_runs(
    path: Path, items: Any, acquisition: Acquisition, problems: list[str] | None = None
) -> tuple[Run, ...]:
    if not isinstance(items, list) or not items:
        raise ConfigError(
            f"{path}: runs is missing or empty: a campaign needs at least one "
            "run; add a [[runs]] block with an id"
        )
    runs: list[Run] = []
    names = {c.name for c in acquisition.channels}
    for i, item in enumerate(items):
        r = Section(path, f"runs[{i}]", item, problems)
        source = r.get("source", "string", None)
        run = Run(
            id=r.get("id", "string", id=True),
            label=r.get("label", "string", ""),
            pendulum=r.get("pendulum", "string", "free", choices=PENDULUM_STATES),
            length_m=r.get("length_m", "number", None, gt=0),
            excitation_hz=r.get("excitation_hz", "number", None, gt=0),
            reference=r.get("reference", "string", None, id=True),
            activation_s=r.get("activation_s", "number", 0.0, ge=0),
            table_accel_amplitude_m_per_s2=r.get(
                "table_accel_amplitude_m_per_s2", "number", None, ge=0
            ),
            source=(path.parent / source).resolve() if source else None,
            columns=dict(r.get("columns", "mapping", {})),
            units=dict(r.get("units", "mapping", {})),
            time_column=r.get("time_column", "string", "") or None,
            sample_rate_hz=r.get("sample_rate_hz", "number", None, gt=0),
            note=r.get("note", "string", ""),
            expected_peak_m_s2=r.get("expected_peak_m_s2", "number", None, gt=0),
            expected_note=r.get("expected_note", "string", ""),
            duration_s=r.get("duration_s", "number", None, gt=0),
            **run_policy_keys(r),
        )
        r.finish()
        check_run_policy(r, f"runs[{i}]", run)
        key = f"runs[{i}]"
        if run.id in {x.id for x in runs}:
            r.fail(f"{key}.id", run.id, "must be unique in the campaign", "rename one of the runs")
        for mapping, what in ((run.columns, "columns"), (run.units, "units")):
            for ch in mapping:
                if ch not in names:
                    r.fail(
                        f"{key}.{what}.{ch}",
                        mapping[ch],
                        "names no declared channel",
                        f"use one of: {', '.join(sorted(names))}",
                    )
        runs.append(run)
    ids = {run.id for run in runs}
    for i, run in enumerate(runs):
        if run.reference is not None and (run.reference not in ids or run.reference == run.id):
            raise ConfigError(
                f"{path}: runs[{i}].reference = {run.reference!r}: must name "
                f"another run of this campaign; use one of: {', '.join(sorted(ids))}"
            )
    return tuple(runs)


def _load_studies(
    path: Path, items: Any, problems: list[str] | None = None
) -> tuple[Study | AdaptiveStudy, ...]:
    if not isinstance(items, list):
        raise ConfigError(
            f"{path}: studies = {items!r}: must be an array of tables; write [[studies]] blocks"
        )
    studies: list[Study | AdaptiveStudy] = []
    for i, item in enumerate(items):
        s = Section(path, f"studies[{i}]", item, problems)
        if item.get("kind") == "adaptive":
            from pipeline.config_adaptive import load_adaptive_study

            studies.append(load_adaptive_study(s, path, i))
            continue
        times = s.get("activation_s", "list", [0.0])
        if (
            not isinstance(times, list)
            or not times
            or not all(
                isinstance(t, int | float) and not isinstance(t, bool) and t >= 0 for t in times
            )
        ):
            s.fail(
                f"studies[{i}].activation_s",
                times,
                "must be a non-empty list of times >= 0",
                "e.g. activation_s = [0.0, 30.0]",
            )
        study = Study(
            kind=s.get("kind", "string", choices=STUDY_KINDS),
            length_m=s.get("length_m", "number", gt=0),
            excitation_hz=s.get("excitation_hz", "number", gt=0),
            activation_s=tuple(float(t) for t in times),
            duration_s=s.get("duration_s", "number", gt=0),
        )
        s.finish()
        studies.append(study)
    return tuple(studies)


def resolve_campaign(arg: str | Path, root: Path) -> Path:
    """A CAMPAIGN argument: a path to a campaign file, or an id under ``root/campaigns``."""
    candidate = Path(arg)
    if candidate.suffix == ".toml" or candidate.is_file():
        return candidate
    validate_id(str(arg), "campaign")
    path = root / "campaigns" / f"{arg}.toml"
    if not path.exists():
        raise ConfigError(f"{path}: campaign {str(arg)!r} not found (no such file)")
    return path
