"""The [[studies]] kind = "adaptive" block: keys with units, defaults, one-line errors."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import CAMPAIGN_TOML, write_campaign

from pipeline.config import load_campaign
from pipeline.config_adaptive import POLICIES, AdaptiveStudy
from pipeline.errors import ConfigError

STUDY = """
[[studies]]
kind = "adaptive"
duration_s = 30.0
sample_rate_hz = 500.0
excitation = "follow"
stiffness_change = -0.2
change_duration_s = 30.0
robustness_samples = 2

[studies.actuator]
max_rate_m_per_s = 0.005
dead_band_m = 2e-4
"""


def _error(tmp_path: Path, text: str) -> str:
    path = write_campaign(tmp_path, CAMPAIGN_TOML + text, "bad")
    with pytest.raises(ConfigError) as err:
        load_campaign(path)
    message = str(err.value)
    assert message.startswith(f"{path}: ") and "\n" not in message
    return message.removeprefix(f"{path}: ")


def test_an_adaptive_study_loads_with_its_defaults(tmp_path: Path) -> None:
    campaign = load_campaign(write_campaign(tmp_path, CAMPAIGN_TOML + STUDY, "demo"))
    study = campaign.studies[-1]
    assert isinstance(study, AdaptiveStudy)
    assert study.kind == "adaptive" and study.duration_s == 30.0
    assert study.policies == POLICIES
    assert study.actuator.max_rate_m_per_s == 0.005
    assert study.actuator.max_length_m == 0.08  # default
    assert study.objective == "rms" and study.robustness_samples == 2


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        ('excitation = "chirp"', "studies[0].excitation = 'chirp': must be one of follow"),
        ('policies = ["oracle", "pid"]', "studies[0].policies = ['oracle', 'pid']: must be a "),
        ("duration_s = -3", "studies[0].duration_s = -3.0: must be greater than 0"),
        ("stiffness_change = -1.5", "studies[0].stiffness_change = -1.5: must be greater than -1"),
        ("window_s = 40.0", "studies[0].window_s = 40.0: must be shorter than duration_s"),
        ("spead = 3", "studies[0].spead = 3: unknown key; check the spelling"),
        ("high_hz = 1.0", "studies[0].high_hz = 1.0: must exceed low_hz"),
    ],
)
def test_bad_keys_get_one_line_errors(tmp_path: Path, change: str, expected: str) -> None:
    key = change.split(" = ")[0]
    lines = [line for line in STUDY.splitlines() if not line.startswith(f"{key} =")]
    text = "\n".join(lines).replace('kind = "adaptive"', f'kind = "adaptive"\n{change}')
    message = _error(tmp_path, text)
    assert message.startswith(expected), message
    assert ";" in message  # the rule, then a fix


def test_bad_actuator_keys_are_named_with_their_table(tmp_path: Path) -> None:
    message = _error(tmp_path, STUDY + "min_length_m = 0.1\n")
    assert message.startswith("studies[0].actuator.max_length_m = 0.08: must exceed min_length_m")
    message = _error(tmp_path, STUDY + "lag_s = 0\n")
    assert message.startswith("studies[0].actuator.lag_s = 0.0: must be greater than 0")
