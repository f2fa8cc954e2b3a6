"""The ``[[studies]] kind = "adaptive"`` block of a campaign file.

An adaptive study runs retuning policies through a drifting scenario in simulation and
compares them (:mod:`pipeline.adaptive.study`). Every key carries its unit in its name (or is
a fraction, a count or a name) and is checked like the rest of the campaign file: errors name
the file, the dotted key, the value, the rule and a fix. Example::

    [[studies]]
    kind = "adaptive"
    duration_s = 60.0
    sample_rate_hz = 1000.0
    excitation = "follow"            # follow, sweep, step, sine, random
    stiffness_change = -0.2          # fraction of [stand] k: 20 % softer
    change_s = 0.0
    change_duration_s = 60.0
    policies = ["none", "nominal", "best-fixed", "oracle", "peak-picking", "zero-crossing"]

    [studies.actuator]
    max_rate_m_per_s = 0.01
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pipeline.config_rules import Section

EXCITATIONS = ("follow", "sweep", "step", "sine", "random")
DRIFTS = ("ramp", "step")
POLICIES = ("none", "nominal", "best-fixed", "oracle", "peak-picking", "zero-crossing")
OBJECTIVES = ("steady", "rms")


@dataclass(frozen=True)
class ActuatorSettings:
    """``[studies.actuator]``: see :class:`pipeline.adaptive.actuator.Actuator`."""

    min_length_m: float = 0.005
    max_length_m: float = 0.08
    max_rate_m_per_s: float = 0.01
    max_accel_m_per_s2: float = 0.1
    dead_band_m: float = 1e-4
    lag_s: float = 0.05


@dataclass(frozen=True)
class AdaptiveStudy:
    """One adaptive study (units in the names; fractions for the changes and spreads)."""

    kind: str
    duration_s: float
    sample_rate_hz: float | None = None
    chunk_s: float = 0.1
    excitation: str = "follow"
    amplitude_m_per_s2: float | None = None
    start_hz: float = 5.0
    end_hz: float = 5.0
    low_hz: float = 2.0
    high_hz: float = 10.0
    seed: int = 1
    drift: str = "ramp"
    stiffness_change: float = 0.0
    damping_change: float = 0.0
    change_s: float = 0.0
    change_duration_s: float = 0.05
    policies: tuple[str, ...] = POLICIES
    fixed_lengths_m: tuple[float, ...] = ()
    update_s: float = 1.0
    window_s: float = 4.0
    identify_low_hz: float = 2.0
    identify_high_hz: float = 10.0
    noise_rms_m_per_s2: float = 0.02
    objective: str = "rms"
    steady_window_s: float = 10.0
    intervals: int = 10
    retune_tolerance_m: float = 5e-4
    robustness_samples: int = 0
    stiffness_spread: float = 0.1
    pendulum_damping_spread: float = 0.5
    robustness_seed: int = 1
    actuator: ActuatorSettings = field(default_factory=ActuatorSettings)


def _with_defaults(s: Section, settings: type) -> Callable[..., Any]:
    """``s.get`` with each key's default taken from the dataclass ``settings`` (one place)."""
    defaults = {f.name: f.default for f in dataclasses.fields(settings)}

    def get(name: str, kind: str, **rules: Any) -> Any:
        return s.get(name, kind, defaults[name], **rules)

    return get


def _numbers(s: Section, key: str, name: str, default: tuple[float, ...]) -> tuple[float, ...]:
    values = s.get(name, "list", list(default))
    ok = isinstance(values, list) and all(
        isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) and v > 0
        for v in values
    )
    if not ok:
        s.fail(f"{key}.{name}", values, "must be a list of lengths > 0 (m)", "e.g. [0.02, 0.05]")
    return tuple(float(v) for v in values)


def _policies(s: Section, key: str) -> tuple[str, ...]:
    values = s.get("policies", "list", list(POLICIES))
    if (
        not isinstance(values, list)
        or not values
        or not all(isinstance(v, str) and v in POLICIES for v in values)
    ):
        s.fail(
            f"{key}.policies", values, f"must be a non-empty list of {', '.join(POLICIES)}",
            'e.g. policies = ["none", "best-fixed", "oracle", "peak-picking"]',
        )  # fmt: skip
    if len(set(values)) != len(values):
        s.fail(f"{key}.policies", values, "names a policy twice", "list each policy once")
    return tuple(values)


def mechanics(a: Section) -> dict[str, float]:
    """The actuator's length range, rate and acceleration limits, dead band and lag."""
    get = _with_defaults(a, ActuatorSettings)
    return {
        "min_length_m": get("min_length_m", "number", gt=0),
        "max_length_m": get("max_length_m", "number", gt=0),
        "max_rate_m_per_s": get("max_rate_m_per_s", "number", gt=0),
        "max_accel_m_per_s2": get("max_accel_m_per_s2", "number", gt=0),
        "dead_band_m": get("dead_band_m", "number", ge=0),
        "lag_s": get("lag_s", "number", gt=0),
    }


def check_range(a: Section, out: ActuatorSettings) -> None:
    if not out.max_length_m > out.min_length_m:
        a.fail(
            f"{a.key}.max_length_m", out.max_length_m,
            f"must exceed min_length_m = {out.min_length_m}", "widen the length range",
        )  # fmt: skip


def _actuator(path: Path, key: str, table: Any, problems: list[str] | None) -> ActuatorSettings:
    a = Section(path, f"{key}.actuator", table, problems)
    out = ActuatorSettings(**mechanics(a))
    a.finish()
    check_range(a, out)
    return out


def load_adaptive_study(s: Section, path: Path, index: int) -> AdaptiveStudy:
    """Read one ``[[studies]]`` table of kind "adaptive" (``s`` is its Section)."""
    key = f"studies[{index}]"
    fraction = {"gt": -1.0, "lt": 10.0}
    get = _with_defaults(s, AdaptiveStudy)
    study = AdaptiveStudy(
        kind=s.get("kind", "string"),
        duration_s=s.get("duration_s", "number", gt=0),  # required
        sample_rate_hz=get("sample_rate_hz", "number", gt=0),
        chunk_s=get("chunk_s", "number", gt=0),
        excitation=get("excitation", "string", choices=EXCITATIONS),
        amplitude_m_per_s2=get("amplitude_m_per_s2", "number", gt=0),
        start_hz=get("start_hz", "number", gt=0),
        end_hz=get("end_hz", "number", gt=0),
        low_hz=get("low_hz", "number", gt=0),
        high_hz=get("high_hz", "number", gt=0),
        seed=get("seed", "integer", ge=0),
        drift=get("drift", "string", choices=DRIFTS),
        stiffness_change=get("stiffness_change", "number", **fraction),
        damping_change=get("damping_change", "number", **fraction),
        change_s=get("change_s", "number", ge=0),
        change_duration_s=get("change_duration_s", "number", gt=0),
        policies=_policies(s, key),
        fixed_lengths_m=_numbers(s, key, "fixed_lengths_m", ()),
        update_s=get("update_s", "number", gt=0),
        window_s=get("window_s", "number", gt=0),
        identify_low_hz=get("identify_low_hz", "number", gt=0),
        identify_high_hz=get("identify_high_hz", "number", gt=0),
        noise_rms_m_per_s2=get("noise_rms_m_per_s2", "number", ge=0),
        objective=get("objective", "string", choices=OBJECTIVES),
        steady_window_s=get("steady_window_s", "number", gt=0),
        intervals=get("intervals", "integer", ge=1),
        retune_tolerance_m=get("retune_tolerance_m", "number", gt=0),
        robustness_samples=get("robustness_samples", "integer", ge=0),
        stiffness_spread=get("stiffness_spread", "number", ge=0, lt=1),
        pendulum_damping_spread=get("pendulum_damping_spread", "number", ge=0, lt=1),
        robustness_seed=get("robustness_seed", "integer", ge=0),
        actuator=_actuator(path, key, s.get("actuator", "table", {}), s.problems),
    )
    s.finish()
    if study.duration_s is not None:  # a missing duration_s is reported with the file's others
        _check_relations(s, key, study)
    return study


def _check_relations(s: Section, key: str, study: AdaptiveStudy) -> None:
    """Rules between keys, each with the key to change."""
    rules = [
        ("high_hz", study.high_hz, study.high_hz > study.low_hz, "must exceed low_hz",
         "widen the random band"),
        ("identify_high_hz", study.identify_high_hz,
         study.identify_high_hz > study.identify_low_hz, "must exceed identify_low_hz",
         "widen the identification band"),
        ("chunk_s", study.chunk_s, 2 * study.chunk_s <= study.duration_s,
         "must be at most half of duration_s", "use a shorter chunk or a longer study"),
        ("steady_window_s", study.steady_window_s, study.steady_window_s <= study.duration_s,
         "must not exceed duration_s", "use a shorter steady window"),
        ("window_s", study.window_s, study.window_s < study.duration_s,
         "must be shorter than duration_s", "use a shorter identification window"),
    ]  # fmt: skip
    for name, value, ok, rule, fix in rules:
        if not ok:
            s.fail(f"{key}.{name}", value, rule, fix)
