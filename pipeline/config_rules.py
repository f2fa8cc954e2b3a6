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

    def __init__(self, path: Path, key: str, table: Any) -> None:
        self.path, self.key = path, key
        if not isinstance(table, dict):
            self.fail(key, table, "must be a table", f"write it as [{key}] with key = value lines")
        self.table: dict[str, Any] = table
        self.used: set[str] = set()

    def fail(self, key: str, value: Any, rule: str, fix: str) -> ConfigError:
        raise ConfigError(f"{self.path}: {key} = {value!r}: {rule}; {fix}")

    def dotted(self, name: str) -> str:
        return f"{self.key}.{name}" if self.key else name

    def get(self, name: str, kind: str, default: Any = ..., **rules: Any) -> Any:
        self.used.add(name)
        if name not in self.table:
            if default is ...:
                if kind == "table":
                    fix = f"add a [{self.dotted(name)}] table"
                elif kind == "array of tables":
                    fix = f"add [[{self.dotted(name)}]] blocks"
                else:
                    fix = f"add {name} = <{kind}> under [{self.key}]"
                near = difflib.get_close_matches(name, [str(k) for k in self.table], n=1)
                if near:
                    fix += f" (is {self.dotted(near[0])} a misspelling of it?)"
                raise ConfigError(
                    f"{self.path}: {self.dotted(name)} is missing: it is required; {fix}"
                )
            return default
        return check_value(self, name, self.table[name], kind, rules)

    def finish(self, known_extra: tuple[str, ...] = ()) -> None:
        for name in self.table:
            if name not in self.used and name not in known_extra:
                known = ", ".join(sorted(self.used | set(known_extra)))
                self.fail(
                    self.dotted(name),
                    self.table[name],
                    "unknown key",
                    f"check the spelling; the keys here are: {known}",
                )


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
