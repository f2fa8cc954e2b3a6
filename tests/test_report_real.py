"""A report of real recordings ingested and processed by the pipeline: foreign data (no damper
length), free decays, irregular sampling. It must render and state what it lacks."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from conftest import STAND_TOML, write_campaign
from test_report_fixtures import drawn_context

from pipeline.config import load_campaign
from pipeline.layout import Layout
from pipeline.report.render import render_html

CAMPAIGN = (
    """\
[campaign]
id = "iitgn"
title = "Model building, free decay with and without a TMD"

"""
    + STAND_TOML
    + """
[acquisition]
backend = "virtual"
sample_rate_hz = 20
duration_s = 10

[[acquisition.channels]]
name = "frame"
role = "frame"

[[runs]]
id = "without"
pendulum = "absent"
source = "{csv}"
columns = {{ frame = "Without TMD (m/s^2)" }}
time_column = "Timed.1"

[[runs]]
id = "with"
source = "{csv}"
columns = {{ frame = "With TMD (m/s^2)" }}
time_column = "Timed"
reference = "without"
"""
)


@pytest.mark.slow
def test_report_of_ingested_real_recordings(real_data: Path, tmp_path: Path) -> None:
    from pipeline.stages.ingest import ingest_campaign
    from pipeline.stages.process import process_campaign

    csv = real_data / "csv" / "iitgn_tmd_model_with_tmd.csv"
    campaign = load_campaign(write_campaign(tmp_path, CAMPAIGN.format(csv=csv), "iitgn"))
    layout = Layout(tmp_path)
    ingest_campaign(campaign, layout)
    process_campaign(campaign, layout)
    html = render_html(drawn_context(campaign, layout))
    plain = re.sub(r"<[^>]+>", "", html)
    assert "Run without: no simulated matching case yet." in plain
    assert "Run with: foreign data (no length_m, pendulum not absent or locked)" in plain
    assert "irregular sampling" in plain  # the ingest's warning, shown once per run
    assert 'id="fig-th-without"' in html and 'id="fig-th-with"' in html
    rows = re.findall(r'<td class="num" data-value="([^"]+)">', html)
    assert rows  # the headline table holds measured numbers
    assert "could not be made" not in plain
