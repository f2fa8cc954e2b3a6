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
from typing import Any

from pipeline.errors import ConfigError

ID_PATTERN = re.compile(r"[a-z0-9][a-z0-9_-]*\Z")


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
        if rules.get("id") and not ID_PATTERN.match(value):
            section.fail(
                key,
                value,
                "must match [a-z0-9][a-z0-9_-]* (it names folders and files)",
                "use lower-case letters, digits, '-' and '_' only (no '/', '..', spaces)",
            )
    elif kind == "mapping":
        if not isinstance(value, dict) or not all(isinstance(v, str) for v in value.values()):
            section.fail(key, value, "must be an inline table of strings", 'e.g. { frame = "g" }')
    return value
