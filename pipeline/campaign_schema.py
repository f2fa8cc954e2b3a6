"""The campaign file's keys, read from the loader itself, as a JSON Schema and a reference table.

:func:`pipeline.config.load_campaign` asks each TOML table for its keys with their kind, default
and rules (:class:`pipeline.config_rules.Section`). :func:`campaign_keys` loads a complete
example document while recording those requests, so the schema and the documentation say what
the loader checks, and cannot drift from it. The JSON Schema ships as
``pipeline/campaign.schema.json``; TOML editors (Taplo, Even Better TOML) use it through a
``#:schema`` line at the top of a campaign file.
"""

from __future__ import annotations

import json
import tempfile
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline.campaign_descriptions import description
from pipeline.config import STUDY_KINDS
from pipeline.config_adaptive import POLICIES
from pipeline.config_rules import ID_PATTERN, Section
from pipeline.errors import ConfigError

SCHEMA_PATH = Path(__file__).with_name("campaign.schema.json")
SCHEMA_ID = "https://aptmd.example/campaign.schema.json"

# read only when present, so optional whatever the request says ([stand] is needed only for
# simulation, [acquisition] only for recorded runs: the loader says so when they are missing)
OPTIONAL_TABLES = {"stand", "acquisition", "acquisition.virtual", "acquisition.actuator",
                   "acquisition.sample_rate_hz", "acquisition.duration_s"}  # fmt: skip
# (the rate and duration are required only when aptmd records a run or a study)
# defaults that depend on other keys (the title defaults to the id)
DERIVED_DEFAULTS = {"campaign.title"}

# the items of list keys, which the loader checks itself (not through Section rules)
LIST_ITEMS: dict[tuple[str, str | None], dict[str, Any]] = {
    ("studies.activation_s", "activation"): {"type": "number", "minimum": 0},
    ("studies.policies", "adaptive"): {"enum": list(POLICIES)},
    ("studies.fixed_lengths_m", "adaptive"): {"type": "number", "exclusiveMinimum": 0},
}

UNITS = (  # key-name suffix -> unit, longest first
    ("_n_s_per_m", "N s/m"), ("_n_per_m", "N/m"), ("_n_m_s", "N m s"), ("_m_per_s2", "m/s²"),
    ("volts_per_m", "V/m"), ("_mv_per_g", "mV/g"), ("_v_per_m", "V/m"), ("_m_per_s", "m/s"),
    ("_per_s", "1/s"), ("_kg", "kg"), ("_hz", "Hz"), ("_ma", "mA"),
    ("_s", "s"), ("_m", "m"), ("_g", "g"), ("_v", "V"),
)  # fmt: skip


def unit_of(name: str) -> str:
    """The unit a key's name carries (``duration_s`` -> ``s``), or ``""``."""
    return next((unit for suffix, unit in UNITS if name.endswith(suffix)), "")


@dataclass(frozen=True)
class Key:
    """One key as the loader reads it: its table, kind, default and rules."""

    table: str  # "" (top level), "stand", "acquisition.channels" (array items), ...
    variant: str | None  # for the studies' keys: the study kind they belong to
    name: str
    kind: str
    required: bool
    default: Any
    rules: dict[str, Any]

    @property
    def dotted(self) -> str:
        return f"{self.table}.{self.name}" if self.table else self.name


def _table_of(section_key: str) -> str:
    """``runs[2]`` -> ``runs``; ``acquisition.channels[0]`` -> ``acquisition.channels``."""
    return ".".join(part.split("[")[0] for part in section_key.split("."))


def _placeholder(kind: str, rules: dict[str, Any]) -> Any:
    """A value the loader accepts for a required key it asked for."""
    if kind == "number":
        low = rules.get("gt", rules.get("ge", 0.0))
        value = low + 1.0
        return (low + rules["lt"]) / 2 if "lt" in rules and value >= rules["lt"] else value
    if kind == "integer":
        return rules.get("ge", 0) + 1
    if kind == "string":
        return rules["choices"][0] if rules.get("choices") else "x"
    return {"list": [1.0], "mapping": {}, "table": {}, "array of tables": [{}]}[kind]


def _trace(study_kind: str) -> list[Key]:
    """Load the smallest campaign with one study of ``study_kind``, recording every key the
    loader asks for: each required key it misses is filled with an acceptable value and the
    load tried again, until it succeeds or asks for nothing new."""
    from unittest import mock

    import pipeline.config as config

    doc: dict[str, Any] = {
        "stand": {},
        "acquisition": {"virtual": {}, "actuator": {}},
        "studies": [{"kind": study_kind}],
    }
    seen: dict[tuple[str, str], Key] = {}
    original = Section.get

    def recording(section: Section, name: str, kind: str, default: Any = ..., **rules: Any) -> Any:
        table = _table_of(section.key)
        dotted = f"{table}.{name}" if table else name
        variant = study_kind if table.startswith("studies") else None
        if default is ... and name not in section.table:
            section.table[name] = _placeholder(kind, rules)
        required = default is ... and dotted not in OPTIONAL_TABLES
        shown = None if default is ... or dotted in DERIVED_DEFAULTS else default
        key = Key(table, variant, name, kind, required, shown, dict(rules))
        seen.setdefault((dotted, variant or ""), key)
        return original(section, name, kind, default, **rules)

    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "x.toml"
        path.write_text("", encoding="utf-8")
        with (
            mock.patch.object(Section, "get", recording),
            mock.patch.object(tomllib, "loads", lambda _text: doc),  # the loader's parser
        ):
            while True:
                asked = len(seen), json.dumps(doc, sort_keys=True, default=str)
                try:
                    config.load_campaign(path)
                    break
                except ConfigError:
                    # a required key was missing (now filled): again; else a rule across keys
                    # that the placeholders break, met after the keys were asked for
                    if (len(seen), json.dumps(doc, sort_keys=True, default=str)) == asked:
                        break
    return list(seen.values())


def campaign_keys() -> list[Key]:
    """Every key the loader reads, in the order it reads them (the studies' keys once per
    study kind)."""
    keys: dict[tuple[str, str], Key] = {}
    for kind in STUDY_KINDS:
        for key in _trace(kind):
            keys.setdefault((key.dotted, key.variant or ""), key)
    return list(keys.values())


_TYPES = {"number": "number", "integer": "integer", "string": "string", "table": "object",
          "mapping": "object", "list": "array", "array of tables": "array"}  # fmt: skip


def _property(key: Key) -> dict[str, Any]:
    prop: dict[str, Any] = {"type": _TYPES[key.kind]}
    meaning = description(key.dotted, key.variant)
    if meaning is not None:
        unit = unit_of(key.name)
        prop["description"] = meaning + (f" Unit: {unit}." if unit else "")
    bounds = {"gt": "exclusiveMinimum", "ge": "minimum", "lt": "exclusiveMaximum"}
    for rule, word in bounds.items():
        if rule in key.rules:
            prop[word] = key.rules[rule]
    if "choices" in key.rules:
        prop["enum"] = list(key.rules["choices"])
    if key.rules.get("id"):
        prop["pattern"] = "^" + ID_PATTERN.pattern.removesuffix(r"\Z") + "$"
    if key.kind == "mapping":
        prop["additionalProperties"] = {"type": "string"}
    if key.kind == "list":
        if key.default != []:  # an empty list is the default of some (fixed_lengths_m)
            prop["minItems"] = 1
        if (key.dotted, key.variant) in LIST_ITEMS:
            prop["items"] = LIST_ITEMS[(key.dotted, key.variant)]
    if key.kind == "array of tables" and key.required:
        prop["minItems"] = 1
    if not key.required and key.default is not None and key.kind not in ("table", "list"):
        if not (key.kind == "array of tables" or isinstance(key.default, dict)):
            prop["default"] = key.default
    return prop


def json_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of a campaign file: the keys, types, bounds, choices
    and defaults the loader checks, unknown keys refused. Cross-key rules (unique ids, a
    reference naming another run, the daqmx backend's hardware keys) are the loader's alone."""
    keys = campaign_keys()
    tables: dict[tuple[str, str | None], dict[str, Any]] = {}

    def table(name: str, variant: str | None) -> dict[str, Any]:
        if (name, variant) not in tables:
            body = {"type": "object", "properties": {}, "additionalProperties": False}
            tables[(name, variant)] = body
        return tables[(name, variant)]

    table("", None)
    for key in keys:
        owner = table(key.table, key.variant)
        owner["properties"][key.name] = _property(key)
        if key.required:
            owner.setdefault("required", []).append(key.name)
        if key.kind in ("table", "array of tables") and key.dotted != "studies":
            table(key.dotted, key.variant)
    for key in keys:  # each study kind has its own keys
        if key.table == "studies":
            table("studies", key.variant)
    names = sorted({name for name, _ in tables if name}, key=lambda n: -n.count("."))
    for name in names:  # nest the innermost first
        parent, _, child = name.rpartition(".")
        variants = {v: body for (n, v), body in tables.items() if n == name}
        for variant, body in variants.items():
            if name == "studies":
                continue
            owner = tables[(parent, variant if parent.startswith("studies") else None)]
            _nest(owner["properties"][child], body)
        if name == "studies":
            bodies = {  # a study's keys carry its kind
                v: {k: x for k, x in b.items() if k != "type"}
                for v, b in variants.items()
                if v is not None
            }
            tables[("", None)]["properties"]["studies"]["items"] = {
                "type": "object",
                "required": ["kind"],
                "properties": {"kind": {"enum": sorted(bodies)}},
                "allOf": [
                    {"if": {"properties": {"kind": {"const": v}}}, "then": body}
                    for v, body in sorted(bodies.items())
                ],
            }
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": SCHEMA_ID,
        "title": "aptmd campaign file",
        "description": "A shake-table campaign: stand, acquisition, processing, runs, studies.",
        **tables[("", None)],
    }


def _nest(prop: dict[str, Any], body: dict[str, Any]) -> None:
    """Put a table's schema where its key is: the key's own schema, or its array's items."""
    inner = {k: v for k, v in body.items() if k != "type"}
    if prop["type"] == "array":
        prop["items"] = {"type": "object", **inner}
    else:
        prop.update(inner)


def schema_text() -> str:
    """The schema as the file ``pipeline/campaign.schema.json`` holds it."""
    return json.dumps(json_schema(), indent=2, ensure_ascii=False) + "\n"


def _rules_text(key: Key) -> str:
    words = {"gt": "> {}", "ge": ">= {}", "lt": "< {}"}
    parts = [words[r].format(key.rules[r]) for r in ("gt", "ge", "lt") if r in key.rules]
    if "choices" in key.rules:
        parts.append(" or ".join(f"`{c}`" for c in key.rules["choices"]))
    if key.rules.get("id"):
        parts.append("`[a-z0-9][a-z0-9_-]*`")
    return ", ".join(parts)


def _default_text(key: Key) -> str:
    if key.required:
        return "required"
    if key.default is None or key.default == "" or key.default in ({}, []):
        return "optional"
    return f"`{json.dumps(key.default)}`"


def reference_markdown() -> str:
    """The campaign-file reference as Markdown tables, one per TOML table."""
    keys = campaign_keys()
    out: list[str] = []
    order = list(dict.fromkeys((k.table, k.variant) for k in keys))
    for table, variant in order:
        heading = {"": "Top level"}.get(table, f"`[{table}]`")
        if any(k.dotted == table and k.kind == "array of tables" for k in keys):
            heading = f"`[[{table}]]`"
        if variant is not None:
            heading += f' with `kind = "{variant}"`'
        out += [f"### {heading}", ""]
        if description(table, variant) is not None:
            out += [str(description(table, variant)), ""]
        out += [
            "| key | type | unit | default | rule | meaning |",
            "|---|---|---|---|---|---|",
        ]
        for key in (k for k in keys if (k.table, k.variant) == (table, variant)):
            meaning = description(key.dotted, variant) or ""
            out.append(
                f"| `{key.name}` | {key.kind} | {unit_of(key.name)} | {_default_text(key)} "
                f"| {_rules_text(key)} | {meaning} |"
            )
        out.append("")
    return "\n".join(out)


if __name__ == "__main__":  # python -m pipeline.campaign_schema: rewrite the shipped schema
    SCHEMA_PATH.write_text(schema_text(), encoding="utf-8")
    print(SCHEMA_PATH)
