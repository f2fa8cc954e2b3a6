"""Campaign files (TOML) loaded into frozen, typed objects.

The key names are the contract of ``design/architecture.md``: a campaign file declares the stand,
the acquisition, the processing settings, the runs and the simulation-only studies. Every error
names the file, the dotted key, the value, the rule and a fix; unknown keys are errors, because a
misspelt key silently ignored is the worst bug a lab configuration can have.
"""

from __future__ import annotations

import hashlib
import tomllib
from pathlib import Path
from typing import Any

from pipeline.config_adaptive import AdaptiveStudy, load_adaptive_study
from pipeline.config_foreign import acquisition_from_runs, check_needs
from pipeline.config_rules import ID_PATTERN, Section, check_limits, combined_message, id_problem
from pipeline.config_stand import (
    check_channel_keys,
    check_run_policy,
    daqmx_channel_keys,
    load_stand_actuator,
    run_policy_keys,
)
from pipeline.config_types import (
    BACKENDS,
    PENDULUM_STATES,
    ROLES,
    STUDY_KINDS,
    Acquisition,
    Campaign,
    Channel,
    Processing,
    Run,
    Stand,
    Study,
    Virtual,
)
from pipeline.errors import ConfigError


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
        records = _records(doc.get("runs")) or bool(doc.get("studies"))
        acquisition = _load_acquisition(
            path, Section(path, "acquisition", table, problems), records
        )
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


def _records(items: Any) -> bool:
    """Whether aptmd records a run of these ``[[runs]]`` entries: one without a source that
    has a damper setting (a length, a policy, or no free pendulum)."""
    return any(
        isinstance(r, dict)
        and "source" not in r
        and ("length_m" in r or "policy" in r or r.get("pendulum") in ("absent", "locked"))
        for r in (items if isinstance(items, list) else [])
    )


def _load_acquisition(path: Path, s: Section, records: bool = True) -> Acquisition:
    """``[acquisition]``; its sample rate and duration are required only when aptmd records
    (a run or a study), not for channels declared for recordings made elsewhere."""
    backend = s.get("backend", "string", "virtual", choices=BACKENDS)
    default = ... if records else None  # ...: required
    rate = s.get("sample_rate_hz", "number", default, gt=0)
    duration = s.get("duration_s", "number", default, gt=0)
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
        spectrum_max_hz=s.get("spectrum_max_hz", "number", None, gt=0),
    )
    s.finish()
    return p


def _source(r: Section, path: Path, source: str) -> Path:
    """A run's recording: relative to the campaign file, absolute, or under ``~``."""
    if any(ord(c) < 32 or ord(c) == 127 for c in source):  # NUL failed in resolve()
        raise r.fail(r.dotted("source"), source, "holds a control character (a line break, a "
                     "tab, NUL...)", "write the file's path as it is, on one line")  # fmt: skip
    return (path.parent / Path(source).expanduser()).resolve()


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
            source=_source(r, path, source) if source else None,
            columns=dict(r.get("columns", "mapping", {})),
            units=dict(r.get("units", "mapping", {})),
            time_column=r.get("time_column", "string", "") or None,
            sample_rate_hz=r.get("sample_rate_hz", "number", None, gt=0),
            note=r.get("note", "string", ""),
            expected_peak_m_s2=r.get("expected_peak_m_s2", "number", None, gt=0),
            expected_note=r.get("expected_note", "string", ""),
            duration_s=r.get("duration_s", "number", None, gt=0),
            steady_window_s=r.get("steady_window_s", "number", None, gt=0),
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
    _check_reference_cycles(path, runs)
    return tuple(runs)


def _check_reference_cycles(path: Path, runs: list[Run]) -> None:
    """Refuse references that lead back to a run already on the way (a -> b -> a).

    A reduction is computed against the reference's metrics; in a cycle every run would be
    judged against another that is itself judged against it, so no run is the baseline.
    """
    refs = {run.id: run.reference for run in runs}
    index = {run.id: i for i, run in enumerate(runs)}
    for run in runs:
        chain = [run.id]
        nxt = refs[run.id]
        while nxt is not None and nxt not in chain:
            chain.append(nxt)
            nxt = refs[nxt]
        if nxt is None or nxt != run.id:
            continue  # no cycle, or a cycle this run only leads into (met at its own run)
        loop = " -> ".join(f"runs[{index[r]}] {r!r}" for r in [*chain, run.id])
        raise ConfigError(
            f"{path}: runs[{index[run.id]}].reference = {run.reference!r}: the references "
            f"form a cycle ({loop}), so no run is the baseline the reductions are computed "
            "against; the reference is a run without a tuned pendulum (locked or absent) and "
            "names no reference itself: remove `reference` from the run that is the baseline"
        )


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
    declared = _declared_id(path)
    if declared is not None and declared != str(arg):
        raise ConfigError(
            f"{path}: campaign.id = {declared!r}: the file was found as campaign {str(arg)!r} "
            f"but declares another id, whose folders (raw/{declared}/, processed/{declared}/) "
            f"another campaign file may use too; set id = {str(arg)!r} in it, or rename the "
            f"file to {declared}.toml"
        )
    return path


def _declared_id(path: Path) -> str | None:
    """The ``[campaign] id`` a campaign file declares (None when it cannot be read here: the
    load that follows says why)."""
    try:
        doc = tomllib.loads(path.read_bytes().decode("utf-8-sig"))
    except (OSError, ValueError):
        return None
    table = doc.get("campaign")
    value = table.get("id") if isinstance(table, dict) else None
    return value if isinstance(value, str) else None


__all__ = [
    "BACKENDS",
    "PENDULUM_STATES",
    "ROLES",
    "STUDY_KINDS",
    "Acquisition",
    "Campaign",
    "Channel",
    "Processing",
    "Run",
    "Stand",
    "Study",
    "Virtual",
    "load_campaign",
    "resolve_campaign",
    "validate_id",
]
