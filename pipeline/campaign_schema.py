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
from dataclasses import dataclass
from pathlib import Path
from typing import Any

SCHEMA_PATH = Path(__file__).with_name("campaign.schema.json")
SCHEMA_ID = "https://aptmd.example/campaign.schema.json"

# A document that reaches every table the loader reads (each table asks for all its keys,
# present or not).
_EXAMPLE = """
[campaign]
id = "x"
[stand]
frame_mass_kg = 1.0
pendulum_mass_kg = 0.1
frame_stiffness_n_per_m = 1.0
frame_damping_n_s_per_m = 0.0
pendulum_damping_n_m_s = 0.0
[acquisition]
sample_rate_hz = 1.0
duration_s = 1.0
[[acquisition.channels]]
name = "table"
role = "table"
[acquisition.virtual]
[processing]
[[runs]]
id = "r"
[[studies]]
kind = "activation"
length_m = 0.02
excitation_hz = 5.0
duration_s = 1.0
"""

# What each key means (its unit is in its name); the kinds, defaults and rules come from the
# loader.
DESCRIPTIONS = {
    "campaign": "Who and what the campaign is.",
    "campaign.id": "Names the campaign's folders under raw/, processed/ and reports/.",
    "campaign.title": "The report's title (default: the id).",
    "campaign.operator": "Free text, shown in the report.",
    "campaign.notes": "Free text, shown in the report (escaped, never read as HTML).",
    "stand": "The model of frame and pendulum (needed only when a run is simulated).",
    "stand.frame_mass_kg": "Frame mass m_t.",
    "stand.pendulum_mass_kg": "Pendulum bob mass m_p (0: no pendulum).",
    "stand.frame_stiffness_n_per_m": "Frame stiffness k.",
    "stand.frame_damping_n_s_per_m": "Frame viscous damping c.",
    "stand.pendulum_damping_n_m_s": "Pendulum rotational damping c_p.",
    "stand.gravity_m_per_s2": "Gravity g.",
    "acquisition": "How runs are recorded (aptmd acquire), and the channels of every run.",
    "acquisition.backend": '"daqmx" (NI hardware) or "virtual" (the simulated stand).',
    "acquisition.sample_rate_hz": "Sample rate requested from the hardware.",
    "acquisition.duration_s": "Length of one recorded run.",
    "acquisition.channels": "The channels, one [[acquisition.channels]] block each.",
    "acquisition.channels.name": "The column name everywhere downstream.",
    "acquisition.channels.role": "What the sensor measures: table, frame, pendulum or other.",
    "acquisition.channels.physical_channel": "NI-DAQmx channel, e.g. cDAQ1Mod1/ai0 (daqmx).",
    "acquisition.channels.sensitivity_mv_per_g": "Accelerometer sensitivity (daqmx).",
    "acquisition.channels.range_g": "Input range, +- this value (daqmx; the virtual ADC too).",
    "acquisition.channels.coupling": "ac or dc input coupling (daqmx).",
    "acquisition.channels.iepe_current_ma": "IEPE excitation current (0: IEPE off; daqmx).",
    "acquisition.virtual": "The simulated stand: realistic, seeded, deterministic.",
    "acquisition.virtual.seed": "Seed of every random stream (with the run id).",
    "acquisition.virtual.table_accel_amplitude_m_per_s2": "Table acceleration amplitude.",
    "acquisition.virtual.noise_rms_m_per_s2": "Sensor noise.",
    "acquisition.virtual.spikes_per_s": "Gross errors per second and channel.",
    "processing": "Cleaning and metrics settings; every key optional.",
    "processing.outlier_window_s": "Rolling-median window of the outlier filter.",
    "processing.outlier_threshold": "Outlier threshold in robust standard deviations.",
    "processing.settling_band": "Settling band, a fraction of the steady amplitude.",
    "processing.steady_window_s": "The final window where steady-state metrics are taken.",
    "processing.error_windows": "Successive intervals for the model-vs-experiment error.",
    "runs": "The runs, one [[runs]] block each.",
    "runs.id": "Names the run's files.",
    "runs.label": "Shown in the report.",
    "runs.pendulum": '"free", "locked" (rides with the frame) or "absent" (no mass).',
    "runs.length_m": "Cable length l (omitted for foreign data).",
    "runs.excitation_hz": "Nominal excitation (the actual one is measured).",
    "runs.reference": "The run reductions are computed against.",
    "runs.activation_s": "When the damper is released or retuned.",
    "runs.table_accel_amplitude_m_per_s2": "Table amplitude for simulation and the virtual stand.",
    "runs.source": "A recording to ingest, relative to the campaign file.",
    "runs.columns": "Channel name -> source column.",
    "runs.units": "Channel name -> unit, overriding what the file says.",
    "runs.time_column": "A source column holding time, s (CSV, LVM).",
    "runs.sample_rate_hz": "For files without a time column or rate.",
    "runs.note": "Free text kept with the run.",
    "studies": "Simulation-only studies shown in the report.",
    "studies.kind": "The study: activation (the paper's activation-time study).",
    "studies.length_m": "Cable length.",
    "studies.excitation_hz": "Excitation frequency.",
    "studies.activation_s": "Activation times, one simulation each.",
    "studies.duration_s": "Length of each simulation.",
}


# read only when present, so optional whatever the request says
OPTIONAL_TABLES = {"acquisition.virtual"}
# defaults that depend on other keys (the title defaults to the id)
DERIVED_DEFAULTS = {"campaign.title"}

UNITS = (  # key-name suffix -> unit, longest first
    ("_n_s_per_m", "N s/m"), ("_n_per_m", "N/m"), ("_n_m_s", "N m s"), ("_m_per_s2", "m/s²"),
    ("_mv_per_g", "mV/g"), ("_per_s", "1/s"), ("_kg", "kg"), ("_hz", "Hz"), ("_ma", "mA"),
    ("_s", "s"), ("_m", "m"), ("_g", "g"),
)  # fmt: skip


def unit_of(name: str) -> str:
    """The unit a key's name carries (``duration_s`` -> ``s``), or ``""``."""
    return next((unit for suffix, unit in UNITS if name.endswith(suffix)), "")


@dataclass(frozen=True)
class Key:
    """One key as the loader reads it: its table, kind, default and rules."""

    table: str  # "" (top level), "stand", "acquisition.channels" (array items), ...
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


def campaign_keys() -> list[Key]:
    """Every key the loader reads, in the order it reads them."""
    from unittest import mock

    from pipeline.config import load_campaign
    from pipeline.config_rules import Section

    seen: dict[str, Key] = {}
    original = Section.get

    def recording(section: Any, name: str, kind: str, default: Any = ..., **rules: Any) -> Any:
        table = _table_of(section.key)
        dotted = f"{table}.{name}" if table else name
        required = default is ... and dotted not in OPTIONAL_TABLES
        if dotted in DERIVED_DEFAULTS:
            default = None
        key = Key(table, name, kind, required, None if default is ... else default, dict(rules))
        seen.setdefault(key.dotted, key)
        return original(section, name, kind, default, **rules)

    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "x.toml"
        path.write_text(_EXAMPLE, encoding="utf-8")
        with mock.patch.object(Section, "get", recording):
            load_campaign(path)
    return list(seen.values())


_TYPES = {"number": "number", "integer": "integer", "string": "string", "table": "object",
          "mapping": "object", "list": "array", "array of tables": "array"}  # fmt: skip


def _property(key: Key) -> dict[str, Any]:
    from pipeline.config_rules import ID_PATTERN

    prop: dict[str, Any] = {"type": _TYPES[key.kind]}
    if key.dotted in DESCRIPTIONS:
        unit = unit_of(key.name)
        prop["description"] = DESCRIPTIONS[key.dotted] + (f" Unit: {unit}." if unit else "")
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
        prop.update(items={"type": "number", "minimum": 0}, minItems=1)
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
    tables: dict[str, dict[str, Any]] = {}

    def table(name: str) -> dict[str, Any]:
        if name not in tables:
            tables[name] = {"type": "object", "properties": {}, "additionalProperties": False}
        return tables[name]

    table("")
    for key in keys:
        owner = table(key.table)
        owner["properties"][key.name] = _property(key)
        if key.required:
            owner.setdefault("required", []).append(key.name)
        if key.kind in ("table", "array of tables"):
            table(key.dotted)
    for name in sorted(tables, key=lambda n: -n.count(".")):  # nest the innermost first
        if not name:
            continue
        parent, _, child = name.rpartition(".")
        prop = tables[parent]["properties"][child]
        body = {k: v for k, v in tables[name].items() if k != "type"}
        if prop["type"] == "array":
            prop["items"] = {"type": "object", **body}
        else:
            prop.update(body)
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": SCHEMA_ID,
        "title": "aptmd campaign file",
        "description": "A shake-table campaign: stand, acquisition, processing, runs, studies.",
        **tables[""],
    }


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
    order = list(dict.fromkeys(k.table for k in keys))
    for table in order:
        heading = {"": "Top level"}.get(table, f"`[{table}]`")
        if any(k.dotted == table and k.kind == "array of tables" for k in keys):
            heading = f"`[[{table}]]`"
        out += [f"### {heading}", ""]
        if table in DESCRIPTIONS:
            out += [DESCRIPTIONS[table], ""]
        out += [
            "| key | type | unit | default | rule | meaning |",
            "|---|---|---|---|---|---|",
        ]
        for key in (k for k in keys if k.table == table):
            meaning = DESCRIPTIONS.get(key.dotted, "")
            out.append(
                f"| `{key.name}` | {key.kind} | {unit_of(key.name)} | {_default_text(key)} "
                f"| {_rules_text(key)} | {meaning} |"
            )
        out.append("")
    return "\n".join(out)


if __name__ == "__main__":  # python -m pipeline.campaign_schema: rewrite the shipped schema
    SCHEMA_PATH.write_text(schema_text(), encoding="utf-8")
    print(SCHEMA_PATH)
