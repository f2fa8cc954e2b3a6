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

import math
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
    return {
        "min_length_m": a.get("min_length_m", "number", 0.005, gt=0),
        "max_length_m": a.get("max_length_m", "number", 0.08, gt=0),
        "max_rate_m_per_s": a.get("max_rate_m_per_s", "number", 0.01, gt=0),
        "max_accel_m_per_s2": a.get("max_accel_m_per_s2", "number", 0.1, gt=0),
        "dead_band_m": a.get("dead_band_m", "number", 1e-4, ge=0),
        "lag_s": a.get("lag_s", "number", 0.05, gt=0),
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
    study = AdaptiveStudy(
        kind=s.get("kind", "string"),
        duration_s=s.get("duration_s", "number", gt=0),
        sample_rate_hz=s.get("sample_rate_hz", "number", None, gt=0),
        chunk_s=s.get("chunk_s", "number", 0.1, gt=0),
        excitation=s.get("excitation", "string", "follow", choices=EXCITATIONS),
        amplitude_m_per_s2=s.get("amplitude_m_per_s2", "number", None, gt=0),
        start_hz=s.get("start_hz", "number", 5.0, gt=0),
        end_hz=s.get("end_hz", "number", 5.0, gt=0),
        low_hz=s.get("low_hz", "number", 2.0, gt=0),
        high_hz=s.get("high_hz", "number", 10.0, gt=0),
        seed=s.get("seed", "integer", 1, ge=0),
        drift=s.get("drift", "string", "ramp", choices=DRIFTS),
        stiffness_change=s.get("stiffness_change", "number", 0.0, **fraction),
        damping_change=s.get("damping_change", "number", 0.0, **fraction),
        change_s=s.get("change_s", "number", 0.0, ge=0),
        change_duration_s=s.get("change_duration_s", "number", 0.05, gt=0),
        policies=_policies(s, key),
        fixed_lengths_m=_numbers(s, key, "fixed_lengths_m", ()),
        update_s=s.get("update_s", "number", 1.0, gt=0),
        window_s=s.get("window_s", "number", 4.0, gt=0),
        identify_low_hz=s.get("identify_low_hz", "number", 2.0, gt=0),
        identify_high_hz=s.get("identify_high_hz", "number", 10.0, gt=0),
        noise_rms_m_per_s2=s.get("noise_rms_m_per_s2", "number", 0.02, ge=0),
        objective=s.get("objective", "string", "rms", choices=OBJECTIVES),
        steady_window_s=s.get("steady_window_s", "number", 10.0, gt=0),
        intervals=s.get("intervals", "integer", 10, ge=1),
        retune_tolerance_m=s.get("retune_tolerance_m", "number", 5e-4, gt=0),
        robustness_samples=s.get("robustness_samples", "integer", 0, ge=0),
        stiffness_spread=s.get("stiffness_spread", "number", 0.1, ge=0, lt=1),
        pendulum_damping_spread=s.get("pendulum_damping_spread", "number", 0.5, ge=0, lt=1),
        robustness_seed=s.get("robustness_seed", "integer", 1, ge=0),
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
