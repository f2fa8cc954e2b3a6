"""Reading one TOML table of a campaign file against rules, with errors that help.

A ``Section`` hands out the values of one table (``[stand]``, ``runs[2]``...) checked against a
kind and rules, remembers which keys it handed out, and rejects the rest as unknown keys. Every
error names the file, the dotted key, the value, the rule broken and a fix.
"""

from __future__ import annotations

import difflib
import math
import re
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

from pipeline.errors import ConfigError

if TYPE_CHECKING:
    from pipeline.config_adaptive import AdaptiveStudy
    from pipeline.config_types import Campaign, Study

ID_PATTERN = re.compile(r"[a-z0-9][a-z0-9_-]*\Z")
ID_MAX_CHARS = 64
"""An id names folders and files (``.<run>.parquet.<random>.tmp`` is the longest, 22 characters
more): 64 keeps every name far below the 255 bytes of ext4, NTFS, APFS and FAT32 and a whole
path within Windows' 260 characters for a root of up to about 100."""
WINDOWS_RESERVED = frozenset(
    ["con", "prn", "aux", "nul"] + [f"{dev}{i}" for dev in ("com", "lpt") for i in range(10)]
)
"""Names Windows refuses for a file or folder, with any extension (``nul.parquet`` too)."""


def shortened_id(value: str) -> str:
    """A valid id for ``value``: itself when it is one, else its characters made safe (lower
    case, others as '-'), cut to leave room for '-' and 8 hex digits of its sha256, which keep
    different long ids apart. The same ``value`` always gives the same id (so an error can
    name it, and ``aptmd acquire --recover`` recovers a journal left under ``value`` as it)."""
    import hashlib

    valid = ID_PATTERN.match(value) and len(value) <= ID_MAX_CHARS
    if valid and value not in WINDOWS_RESERVED:
        return value
    safe = re.sub(r"[^a-z0-9_-]", "-", value.lower()).lstrip("-_")
    tag = hashlib.sha256(value.encode("utf-8", "surrogateescape")).hexdigest()[:8]
    return f"{safe[: ID_MAX_CHARS - len(tag) - 1]}-{tag}".lstrip("-")


def id_problem(value: Any) -> tuple[str, str] | None:
    """Why ``value`` cannot be an id (the rule broken and a fix), or None when it can."""
    if not isinstance(value, str) or not ID_PATTERN.match(value):
        return (
            "must match [a-z0-9][a-z0-9_-]* (it names folders and files)",
            "use lower-case letters, digits, '-' and '_' only (no '/', '..', spaces)",
        )
    if len(value) > ID_MAX_CHARS:
        return (
            f"is {len(value)} characters long, more than {ID_MAX_CHARS} (it names folders and "
            "files, with suffixes, on every file system the campaign may move to)",
            f"use a shorter id, at most {ID_MAX_CHARS} characters, such as "
            f"{shortened_id(value)!r} (the name under which `aptmd acquire --recover` keeps a "
            "recording left under this id)",
        )
    if value in WINDOWS_RESERVED:
        return (
            "is a name Windows reserves for a device, so its files could not be copied to a "
            "Windows PC",
            f"use another id, such as {value}-1 or run-{value}",
        )
    return None


class Section:
    """Reads one table of the TOML document, tracking the keys it consumed."""

    def __init__(self, path: Path, key: str, table: Any, problems: list[str] | None = None) -> None:
        self.path, self.key = path, key
        if not isinstance(table, dict):
            self.fail(key, table, "must be a table", f"write it as [{key}] with key = value lines")
        self.table: dict[str, Any] = table
        self.used: set[str] = set()
        self.missing: list[tuple[str, str]] = []  # required keys absent: (name, kind)
        self.problems = problems  # shared by the file's sections: every missing key at once

    def fail(self, key: str, value: Any, rule: str, fix: str) -> ConfigError:
        raise ConfigError(f"{self.path}: {key} = {value!r}: {rule}; {fix}")

    def dotted(self, name: str) -> str:
        return f"{self.key}.{name}" if self.key else name

    def get(self, name: str, kind: str, default: Any = ..., **rules: Any) -> Any:
        """The value of ``name`` checked against ``kind`` and ``rules``; ``default`` when it is
        absent (``...``: required). A missing table raises at once; a missing value is noted
        and reported by :meth:`finish`, with every other missing key of the file."""
        self.used.add(name)
        if name not in self.table:
            if default is ...:
                if kind in ("table", "array of tables"):
                    fix = (
                        f"add a [{self.dotted(name)}] table"
                        if kind == "table"
                        else f"add [[{self.dotted(name)}]] blocks"
                    )
                    raise ConfigError(
                        f"{self.path}: {self.dotted(name)} is missing: it is required; {fix}"
                    )
                self.missing.append((name, kind))
                return None
            return default
        return check_value(self, name, self.table[name], kind, rules)

    def _missing_messages(self) -> tuple[list[str], set[str]]:
        """One message per missing key, and the unknown keys proposed as its misspelling
        (only keys that this table does not use: a key that is present is never proposed)."""
        unknown = [str(k) for k in self.table if k not in self.used]
        messages, proposed = [], set()
        for name, kind in self.missing:
            fix = f"add {name} = <{kind}> under [{self.key}]"
            near = difflib.get_close_matches(name, [k for k in unknown if k not in proposed], n=1)
            if near:
                proposed.add(near[0])
                fix += f" (is {self.dotted(near[0])} a misspelling of it?)"
            messages.append(f"{self.dotted(name)} is missing: it is required; {fix}")
        return messages, proposed

    def finish(self, known_extra: tuple[str, ...] = ()) -> None:
        """Reject unknown keys and report the missing ones (to the shared ``problems`` when
        the section has them, else at once)."""
        messages, proposed = self._missing_messages()
        if messages:
            if self.problems is None:
                raise ConfigError(combined_message(self.path, messages))
            self.problems.extend(messages)
        for name in self.table:
            if name not in self.used and name not in known_extra and name not in proposed:
                known = ", ".join(sorted(self.used | set(known_extra)))
                self.fail(
                    self.dotted(name),
                    self.table[name],
                    "unknown key",
                    f"check the spelling; the keys here are: {known}",
                )


def combined_message(path: Path, problems: list[str]) -> str:
    """One error line for every problem found in a file."""
    if len(problems) == 1:
        return f"{path}: {problems[0]}"
    listed = " ".join(f"({i}) {text}." for i, text in enumerate(problems, 1))
    return f"{path}: {len(problems)} problems: {listed}"


def check_value(section: Section, name: str, value: Any, kind: str, rules: dict[str, Any]) -> Any:
    key = section.dotted(name)
    if kind == "number":
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not math.isfinite(value)
        ):
            section.fail(key, value, "must be a finite number", "write a plain number such as 0.05")
        value = float(value)
        if "gt" in rules and not value > rules["gt"]:
            section.fail(key, value, f"must be greater than {rules['gt']}", "use a larger value")
        if "ge" in rules and not value >= rules["ge"]:
            section.fail(key, value, f"must be at least {rules['ge']}", "use a larger value")
        if "lt" in rules and not value < rules["lt"]:
            section.fail(key, value, f"must be less than {rules['lt']}", "use a smaller value")
    elif kind == "integer":
        if isinstance(value, bool) or not isinstance(value, int):
            section.fail(key, value, "must be an integer", "write a whole number such as 5")
        if "ge" in rules and value < rules["ge"]:
            section.fail(key, value, f"must be at least {rules['ge']}", "use a larger value")
    elif kind == "string":
        if not isinstance(value, str):
            section.fail(key, value, "must be a string", f'write it in quotes: {name} = "..."')
        choices = rules.get("choices")
        if choices and value not in choices:
            section.fail(key, value, f"must be one of {', '.join(choices)}", "pick one of those")
        problem = id_problem(value) if rules.get("id") else None
        if problem and (name in ("id", "reference") or not ID_PATTERN.match(value)):
            section.fail(key, value, *problem)  # campaign and run ids name folders and files
    elif kind == "mapping":
        if not isinstance(value, dict) or not all(isinstance(v, str) for v in value.values()):
            section.fail(key, value, "must be an inline table of strings", 'e.g. { frame = "g" }')
    return value


VIRTUAL_MAX_RATE_HZ = 1.0e6
"""The virtual stand's top rate: a read (a tenth of a second) then holds 100,000 samples per
channel, a few MB with the model's temporaries; far beyond it a read no longer fits in memory."""
MAX_DURATION_S = 7 * 86_400.0
"""A week: longer than any shake-table run or study (split longer monitoring into runs)."""
MIN_SAMPLES = 16
"""The fewest samples a run may have: below this nothing can be measured (the process stage's
minimum)."""
MAX_LENGTH_M = 100.0
"""Far beyond any pendulum damper's cable (Taipei 101's is about 42 m); much larger lengths
overflow the model's matrices."""
MIN_LENGTH_M = 1e-4
"""A tenth of a millimetre: shorter than any cable a pendulum hangs on; far shorter lengths
(1e-300) overflow the model's matrices (a singular-matrix error while recording)."""
MIN_SAMPLES_PER_CYCLE = 8
"""What the per-cycle peaks (the steady amplitude) need at the excitation frequency."""


def check_limits(campaign: Campaign, path: Path | None = None) -> None:
    """Sanity limits of a loaded campaign against what its backend and the model can do:
    rates, durations, samples per run, activation times within the run, cable lengths.

    Raises
    ------
    ConfigError
        Naming the file, the dotted key, the value, the rule and a fix.
    """
    path = campaign.path if path is None else path  # as the user gave it, like other errors

    def fail(key: str, value: Any, rule: str, fix: str) -> None:
        raise ConfigError(f"{path}: {key} = {value!r}: {rule}; {fix}")

    acq = getattr(campaign, "acquisition", None)
    if acq is not None and (not acq.declared or acq.sample_rate_hz is None):
        acq = None  # channels declared for recordings made elsewhere: nothing is recorded
    rate: float | None = None
    if acq is not None:
        assert acq.sample_rate_hz is not None and acq.duration_s is not None  # declared
        rate = float(acq.sample_rate_hz)
        # daqmx: the device's own maximum (NI-9230: 12.8 kS/s) is checked when the task is
        # configured (acquire.daqmx), since another C-series module may be faster
        if acq.backend != "daqmx" and rate > VIRTUAL_MAX_RATE_HZ:
            fail(
                "acquisition.sample_rate_hz",
                rate,
                f"is above {VIRTUAL_MAX_RATE_HZ:g} Hz, the virtual stand's maximum (a read must "
                "fit in memory)",
                f"use at most {VIRTUAL_MAX_RATE_HZ:g}",
            )
        _check_duration(fail, "acquisition.duration_s", float(acq.duration_s), rate)
    for i, run in enumerate(campaign.runs):
        key = f"runs[{i}]"
        if run.length_m is not None and run.length_m > MAX_LENGTH_M:
            fail(
                f"{key}.length_m",
                run.length_m,
                f"is above {MAX_LENGTH_M:g} m",
                "give the cable length in metres (2 cm is 0.02)",
            )
        if run.length_m is not None and run.length_m < MIN_LENGTH_M:
            fail(f"{key}.length_m", run.length_m, f"is below {MIN_LENGTH_M:g} m, shorter than "
                 "any cable", "give the cable length in metres (2 cm is 0.02)")  # fmt: skip
        if run.source is not None and run.duration_s is not None:
            fail(f"{key}.duration_s", run.duration_s, "applies to a run aptmd records (this one "
                 "is ingested: its recording's length is its own)", "remove it")  # fmt: skip
        if run.source is not None or acq is None:
            continue  # ingested: the recording's own length is known only when it is read
        assert rate is not None and acq.duration_s is not None
        duration = float(run.duration_s or acq.duration_s)
        duration_key = "duration_s" if run.duration_s else "acquisition.duration_s"
        if run.duration_s is not None:
            _check_duration(fail, f"{key}.duration_s", duration, rate)
        window = getattr(run, "window_s", None)
        if run.policy is not None and (window or 4.0) >= duration:
            fail(f"{key}.window_s", window or 4.0, f"must be shorter than the run ({duration:g} s)",
                 "use a shorter identification window or a longer run")  # fmt: skip
        if run.excitation_hz is not None and run.excitation_hz >= rate / 2:
            fail(
                f"{key}.excitation_hz",
                run.excitation_hz,
                f"is at or above half the sample rate ({rate / 2:g} Hz), so it cannot be seen",
                "raise acquisition.sample_rate_hz or check the frequency",
            )
        if run.excitation_hz is not None and run.excitation_hz > rate / MIN_SAMPLES_PER_CYCLE:
            fail(
                f"{key}.excitation_hz",
                run.excitation_hz,
                f"gives {rate / run.excitation_hz:.3g} samples per cycle at {rate:g} Hz; the "
                f"steady amplitude (per-cycle peaks) needs at least {MIN_SAMPLES_PER_CYCLE}, so "
                "the run could be recorded but never processed",
                f"raise acquisition.sample_rate_hz to at least "
                f"{MIN_SAMPLES_PER_CYCLE * run.excitation_hz:g} or check the frequency",
            )
        if run.activation_s >= duration:
            fail(
                f"{key}.activation_s",
                run.activation_s,
                f"is not within the run ({duration_key} = {duration:g} s), so "
                "no transient could be measured",
                "use a time before the run's end",
            )
    for i, study in enumerate(campaign.studies):
        key = f"studies[{i}]"
        if study.kind == "adaptive":  # pipeline.config_adaptive checks its own keys
            adaptive = cast("AdaptiveStudy", study)
            _check_duration(fail, f"{key}.duration_s", float(adaptive.duration_s),
                            adaptive.sample_rate_hz or rate)  # fmt: skip
            continue
        study = cast("Study", study)
        if study.length_m > MAX_LENGTH_M:
            fail(
                f"{key}.length_m",
                study.length_m,
                f"is above {MAX_LENGTH_M:g} m",
                "give the cable length in metres (2 cm is 0.02)",
            )
        if study.length_m < MIN_LENGTH_M:
            fail(f"{key}.length_m", study.length_m, f"is below {MIN_LENGTH_M:g} m, shorter than "
                 "any cable", "give the cable length in metres (2 cm is 0.02)")  # fmt: skip
        _check_duration(fail, f"{key}.duration_s", float(study.duration_s), rate)
        for t0 in study.activation_s:  # at the end: the damper is never released (a case)
            if not math.isfinite(t0) or t0 > study.duration_s:
                fail(
                    f"{key}.activation_s",
                    list(study.activation_s),
                    f"holds {t0:g}, after the study's end ({study.duration_s:g} s)",
                    "list finite times up to the study's duration_s",
                )
        if rate is not None and study.excitation_hz >= rate / 2:
            fail(
                f"{key}.excitation_hz",
                study.excitation_hz,
                f"is at or above half the sample rate ({rate / 2:g} Hz)",
                "raise acquisition.sample_rate_hz or check the frequency",
            )


def _check_duration(fail: Any, key: str, duration_s: float, rate_hz: float | None) -> None:
    if duration_s > MAX_DURATION_S:
        fail(
            key,
            duration_s,
            f"is longer than a week ({MAX_DURATION_S:g} s)",
            "split long monitoring into several runs",
        )
    if rate_hz is not None and duration_s * rate_hz < MIN_SAMPLES:
        fail(
            key,
            duration_s,
            f"gives {duration_s * rate_hz:g} samples at {rate_hz:g} Hz, fewer than {MIN_SAMPLES}",
            "record longer or at a higher acquisition.sample_rate_hz",
        )
