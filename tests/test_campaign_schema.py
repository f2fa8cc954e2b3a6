"""The campaign file's JSON Schema and reference come from the loader's own requests: the shipped
schema is up to date, every example campaign validates, the schema's keys are the config
dataclasses' fields, and what the loader refuses the schema refuses too."""

from __future__ import annotations

import dataclasses
import json
import tomllib
from pathlib import Path

import jsonschema
import pytest
from conftest import CAMPAIGN_TOML, write_campaign

from pipeline import config
from pipeline.campaign_descriptions import DESCRIPTIONS
from pipeline.campaign_schema import (
    SCHEMA_PATH,
    campaign_keys,
    json_schema,
    reference_markdown,
    schema_text,
)
from pipeline.config_stand import StandActuator
from pipeline.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "campaigns").glob("*.toml"))
VALIDATOR = jsonschema.Draft202012Validator(json.loads(SCHEMA_PATH.read_text()))


def test_the_shipped_schema_is_the_generated_one() -> None:
    assert SCHEMA_PATH.read_text() == schema_text(), (
        "pipeline/campaign.schema.json is stale: run python -m pipeline.campaign_schema"
    )
    jsonschema.Draft202012Validator.check_schema(json_schema())


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_every_example_campaign_validates_and_loads(path: Path) -> None:
    VALIDATOR.validate(tomllib.loads(path.read_text()))
    config.load_campaign(path)


def test_the_example_campaign_names_the_schema_for_toml_editors() -> None:
    path = ROOT / "campaigns" / "paper-5hz.toml"
    first = path.read_text().splitlines()[0]
    assert first.startswith("#:schema ")
    assert (path.parent / first.split(maxsplit=1)[1]).resolve() == SCHEMA_PATH


def test_the_test_campaign_validates() -> None:
    VALIDATOR.validate(tomllib.loads(CAMPAIGN_TOML))


TABLES = {
    "campaign": (config.Campaign, {"path", "sha256", "stand", "acquisition", "processing",
                                   "runs", "studies", "document"}),
    "stand": (config.Stand, set()),
    "acquisition": (config.Acquisition, {"declared"}),  # declared: whether the file has one
    "acquisition.channels": (config.Channel, set()),
    "acquisition.virtual": (config.Virtual, set()),
    "acquisition.actuator": (StandActuator, set()),
    "processing": (config.Processing, set()),
    "runs": (config.Run, set()),
    "studies": (config.Study, set()),
}  # fmt: skip


@pytest.mark.parametrize("table", TABLES)
def test_schema_keys_are_the_dataclass_fields(table: str) -> None:
    cls, not_keys = TABLES[table]
    fields = {f.name for f in dataclasses.fields(cls)} - not_keys
    variant = "activation" if table == "studies" else None
    keys = {k.name for k in campaign_keys() if (k.table, k.variant) == (table, variant)}
    assert keys == fields


def test_every_key_is_described_and_documented() -> None:
    keys = [k for k in campaign_keys() if k.variant in (None, "activation")]
    assert {k.dotted for k in keys} <= set(DESCRIPTIONS) | {"campaign", "stand", "acquisition"}
    text = reference_markdown()
    for key in keys:
        assert f"| `{key.name}` |" in text


def test_a_study_of_unknown_kind_or_with_another_kinds_key_is_refused() -> None:
    doc = tomllib.loads(CAMPAIGN_TOML)
    good = {"kind": "activation", "length_m": 0.02, "excitation_hz": 5.0, "duration_s": 9.0}
    assert VALIDATOR.is_valid({**doc, "studies": [good]})
    assert not VALIDATOR.is_valid({**doc, "studies": [{**good, "kind": "other"}]})
    assert not VALIDATOR.is_valid({**doc, "studies": [{**good, "colour": "red"}]})
    assert not VALIDATOR.is_valid(
        {**doc, "studies": [{k: v for k, v in good.items() if k != "length_m"}]}
    )


BAD = [
    ("[processing]\noutlier_window_s = 0.01", "[processing]\noutlier_windw_s = 0.01"),
    ("steady_window_s = 2.0", "steady_window_s = -2.0"),
    ("steady_window_s = 2.0", 'steady_window_s = "2"'),
    ('backend = "virtual"', 'backend = "usb"'),
    ('id = "demo"', 'id = "../demo"'),
    ('role = "frame"', 'role = "roof"'),
    ('pendulum = "absent"', 'pendulum = "gone"'),
    ("seed = 1", "seed = 1.5"),
    ('[[runs]]\nid = "l020"', '[[runs]]\nid = "l020"\ncolour = "red"'),
]


@pytest.mark.parametrize(("good", "bad"), BAD, ids=[b for _, b in BAD])
def test_what_the_loader_refuses_the_schema_refuses(tmp_path: Path, good: str, bad: str) -> None:
    assert good in CAMPAIGN_TOML
    text = CAMPAIGN_TOML.replace(good, bad, 1)
    with pytest.raises(ConfigError):
        config.load_campaign(write_campaign(tmp_path, text))
    assert not VALIDATOR.is_valid(tomllib.loads(text))


def test_every_adaptive_key_and_run_policy_key_is_described() -> None:
    from pipeline.campaign_descriptions import ADAPTIVE_DESCRIPTIONS

    keys = campaign_keys()
    adaptive = {k.dotted for k in keys if k.variant == "adaptive"}
    assert adaptive == set(ADAPTIVE_DESCRIPTIONS)
    runs = {k.name for k in keys if k.table == "runs"}
    assert {"policy", "update_s", "window_s", "stiffness_change", "duration_s"} <= runs
    actuator = {k.name for k in keys if k.table == "acquisition.actuator"}
    assert {"physical_channel", "volts_per_m", "max_rate_m_per_s"} <= actuator
    schema = json.loads(SCHEMA_PATH.read_text())
    text = json.dumps(schema)
    for name in ("peak-picking", "length_noise_rms_m", "sensitivity_v_per_m", "length_window_s"):
        assert name in text


def test_the_schema_refuses_a_bad_adaptive_policy_and_accepts_no_fixed_lengths() -> None:
    doc = tomllib.loads((ROOT / "campaigns" / "paper-5hz.toml").read_text())
    study = next(s for s in doc["studies"] if s["kind"] == "adaptive")
    assert VALIDATOR.is_valid({**doc, "studies": [{**study, "fixed_lengths_m": []}]})
    assert not VALIDATOR.is_valid({**doc, "studies": [{**study, "policies": ["psychic"]}]})
    run = next(r for r in doc["runs"] if r.get("policy"))
    assert not VALIDATOR.is_valid({**doc, "runs": [{**run, "colour": "red"}]})
