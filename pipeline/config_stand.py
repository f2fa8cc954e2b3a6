"""The stand's side of adaptive retuning in a campaign file: a ``[[runs]]`` entry with a
``policy`` (and its identification and drift keys, named and defaulted as an adaptive study's),
``[acquisition.actuator]`` (the cable actuator's limits and analog output) and the keys of a
channel of role ``length`` (a cable-length sensor). Errors name the file, the dotted key, the
value, the rule and a fix."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from pipeline.config_adaptive import (
    DRIFTS,
    POLICIES,
    ActuatorSettings,
    AdaptiveStudy,
    check_range,
    mechanics,
)
from pipeline.config_rules import Section

if TYPE_CHECKING:
    from pipeline.config_types import Acquisition, Channel, Run

RUN_POLICIES = ("nominal", "peak-picking", "zero-crossing")
"""Policies a recorded run can have in its loop: those that see only what the stand measures."""
_NOT_ON_A_RUN = {
    "none": 'no pendulum mass is a run with pendulum = "absent"',
    "best-fixed": "the best fixed length is searched in simulation (an adaptive study); give "
    "the run that length_m",
    "oracle": "the oracle needs the true structure, which only a study knows",
}
POLICY_KEYS = ("update_s", "window_s", "identify_low_hz", "identify_high_hz")
DRIFT_KEYS = ("drift", "stiffness_change", "damping_change", "change_s", "change_duration_s")
RUN_DEFAULTS = {name: getattr(AdaptiveStudy, name) for name in POLICY_KEYS + DRIFT_KEYS}
"""A run's policy and drift keys default as an adaptive study's do."""


@dataclass(frozen=True)
class StandActuator(ActuatorSettings):
    """``[acquisition.actuator]``: the cable actuator of the stand. The mechanical limits are
    those of ``[studies.actuator]`` (the virtual stand's cable follows them); the analog
    output (``physical_channel``, ``volts_per_m``...) is needed by the daqmx backend."""

    physical_channel: str | None = None
    volts_per_m: float | None = None
    offset_v: float = 0.0
    min_v: float = -10.0
    max_v: float = 10.0

    def volts(self, length_m: float) -> float:
        """The output's voltage for a cable length (as the NI output writes it)."""
        return self.offset_v + (self.volts_per_m or 0.0) * length_m


def load_stand_actuator(a: Section, backend: str | None) -> StandActuator:
    """Read ``[acquisition.actuator]`` (``a``); the daqmx backend needs its output keys."""
    out = StandActuator(
        **mechanics(a),
        physical_channel=a.get("physical_channel", "string", None),
        volts_per_m=a.get("volts_per_m", "number", None),
        offset_v=a.get("offset_v", "number", 0.0),
        min_v=a.get("min_v", "number", -10.0),
        max_v=a.get("max_v", "number", 10.0),
    )
    a.finish()
    check_range(a, out)
    if out.volts_per_m == 0:
        a.fail(f"{a.key}.volts_per_m", 0.0, "must not be zero", "give the output's V per m")
    if not out.max_v > out.min_v:
        a.fail(f"{a.key}.max_v", out.max_v, f"must exceed min_v = {out.min_v}",
               "give the output's voltage range")  # fmt: skip
    if backend == "daqmx":
        for name in ("physical_channel", "volts_per_m"):
            if getattr(out, name) is None:
                example = 'e.g. physical_channel = "cDAQ1Mod3/ao0", volts_per_m = 100.0'
                a.fail(f"{a.key}.{name}", None, "is required for the daqmx backend",
                       f"add it ({example})")  # fmt: skip
        for length in (out.min_length_m, out.max_length_m):
            volts = out.volts(length)
            if not out.min_v <= volts <= out.max_v:
                a.fail(f"{a.key}.volts_per_m", out.volts_per_m,
                       f"length {length!r} m maps to {volts:.3f} V, outside the output's "
                       f"[{out.min_v}, {out.max_v}] V",
                       "change volts_per_m, offset_v or the length range")  # fmt: skip
    return out


def run_policy_keys(r: Section) -> dict[str, Any]:
    """A ``[[runs]]`` entry's policy and drift keys (None where absent)."""
    fraction = {"gt": -1.0, "lt": 10.0}
    return {
        "policy": r.get("policy", "string", None),
        "update_s": r.get("update_s", "number", None, gt=0),
        "window_s": r.get("window_s", "number", None, gt=0),
        "identify_low_hz": r.get("identify_low_hz", "number", None, gt=0),
        "identify_high_hz": r.get("identify_high_hz", "number", None, gt=0),
        "drift": r.get("drift", "string", None, choices=DRIFTS),
        "stiffness_change": r.get("stiffness_change", "number", None, **fraction),
        "damping_change": r.get("damping_change", "number", None, **fraction),
        "change_s": r.get("change_s", "number", None, ge=0),
        "change_duration_s": r.get("change_duration_s", "number", None, gt=0),
    }


def run_setting(run: Run, name: str) -> Any:
    """A policy or drift key of a run, or its default."""
    value = getattr(run, name)
    return RUN_DEFAULTS[name] if value is None else value


def check_run_policy(r: Section, key: str, run: Run) -> None:
    """The rules of a run's policy keys, each with the key to change."""
    if run.policy is None:
        for name in POLICY_KEYS + DRIFT_KEYS:
            if getattr(run, name) is not None:
                r.fail(f"{key}.{name}", getattr(run, name), "applies only to a run with a "
                       "policy", f"add policy = \"peak-picking\" (or {', '.join(RUN_POLICIES)}), "
                       "or remove it")  # fmt: skip
        return
    if run.policy not in RUN_POLICIES:
        why = _NOT_ON_A_RUN.get(run.policy, f"it is none of {', '.join(POLICIES)}")
        r.fail(f"{key}.policy", run.policy, f"must be one of {', '.join(RUN_POLICIES)} ({why})",
               "pick one of those")  # fmt: skip
    if run.source is not None:
        r.fail(f"{key}.policy", run.policy, "needs a run that aptmd records (this one is "
               "ingested from its source, whose length channel is read from the file)",
               "remove policy, or remove source")  # fmt: skip
    if run.pendulum != "free":
        r.fail(f"{key}.policy", run.policy, f"needs a free pendulum (pendulum = {run.pendulum!r})",
               'remove policy, or set pendulum = "free"')  # fmt: skip
    if run.activation_s > 0:  # the controller retunes a pendulum that swings from the start
        r.fail(f"{key}.policy", run.policy, "needs a damper free from the start (activation_s = "
               f"{run.activation_s:g} releases it later)", "remove activation_s, or remove "
               "policy")  # fmt: skip
    low, high = run_setting(run, "identify_low_hz"), run_setting(run, "identify_high_hz")
    if not high > low:
        r.fail(f"{key}.identify_high_hz", high, f"must exceed identify_low_hz = {low:g}",
               "widen the identification band")  # fmt: skip


LENGTH_KEYS = ("sensitivity_v_per_m", "offset_v", "range_v")
ACCEL_KEYS = ("sensitivity_mv_per_g", "range_g", "iepe_current_ma")


def daqmx_channel_keys(channel: Channel) -> tuple[str, ...]:
    """The keys the daqmx backend needs on a channel of this role."""
    if channel.role == "length":
        return ("physical_channel", "sensitivity_v_per_m")
    return ("physical_channel", "sensitivity_mv_per_g", "range_g")


def check_channel_keys(c: Section, key: str, channel: Channel) -> None:
    """An accelerometer's keys on a length channel, or a length sensor's on another, are
    errors (each names the keys the role takes)."""
    given = set(c.table)
    if channel.role == "length":
        wrong = [k for k in ACCEL_KEYS if k in given and not (k == "iepe_current_ma"
                                                               and c.table[k] == 0)]  # fmt: skip
        fix = "a length sensor takes sensitivity_v_per_m, offset_v and range_v"
    else:
        wrong = [k for k in LENGTH_KEYS if k in given]
        fix = 'these are a cable-length sensor\'s keys (role = "length")'
    if wrong:
        c.fail(f"{key}.{wrong[0]}", c.table[wrong[0]], f"does not apply to a {channel.role} "
               "channel", f"remove it: {fix}")  # fmt: skip
    if channel.sensitivity_v_per_m == 0:
        c.fail(f"{key}.sensitivity_v_per_m", 0.0, "must not be zero",
               "give the sensor's output in V per m of cable (negative if it falls)")  # fmt: skip


def check_policy_needs(acquisition: Acquisition, runs: Sequence[Run], problems: list[str]) -> None:
    """What a campaign with runs that have a policy needs: a frame channel (what the
    controller sees), a length channel (what the run records of the cable) and, on the daqmx
    backend, an ``[acquisition.actuator]`` output and no imposed drift."""
    controlled = [(i, r) for i, r in enumerate(runs) if r.policy is not None]
    if not controlled or not acquisition.declared:
        return
    i, run = controlled[0]
    roles = {c.role for c in acquisition.channels}
    for role, what in (("frame", "the controller sees"), ("length", "records the cable")):
        if role not in roles:
            problems.append(
                f"runs[{i}].policy = {run.policy!r}: needs a channel of role {role} ({what}); "
                f'add an [[acquisition.channels]] block with role = "{role}"'
            )
    if acquisition.backend != "daqmx":
        return
    if acquisition.actuator is None:
        problems.append(
            f"runs[{i}].policy = {run.policy!r}: the daqmx backend writes the length command to "
            "an analog output; add an [acquisition.actuator] table with physical_channel and "
            "volts_per_m"
        )
    for i, run in controlled:
        for name in DRIFT_KEYS:
            if getattr(run, name) is not None:
                problems.append(
                    f"runs[{i}].{name} = {getattr(run, name)!r}: a drift is imposed on the "
                    "virtual stand only (the real structure drifts by itself); remove it, or "
                    'use backend = "virtual"'
                )
