"""A run too short to measure (a 10-sample recording) is kept as recorded, stated, and does
not stop the campaign's other runs from being measured and reported."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
from conftest import write_campaign
from typer.testing import CliRunner

from pipeline.cli import app
from pipeline.layout import Layout
from pipeline.store import read_raw_run

TEXT = """
[campaign]
id = "short"

[[runs]]
id = "decay"
source = "decay.csv"
time_column = "t"
columns = { frame = "a" }
units = { frame = "m/s^2" }

[[runs]]
id = "blip"
source = "blip.csv"
time_column = "t"
columns = { frame = "a" }
units = { frame = "m/s^2" }
"""


def test_a_ten_sample_run_is_kept_and_the_others_are_measured(tmp_path: Path) -> None:
    path = write_campaign(tmp_path, TEXT, "short")
    t = np.arange(2000) / 200.0
    decay = np.exp(-0.05 * 2 * np.pi * 3 * t) * np.sin(2 * np.pi * 3 * t)
    pd.DataFrame({"t": t, "a": decay}).to_csv(path.parent / "decay.csv", index=False)
    pd.DataFrame({"t": t[:10], "a": decay[:10]}).to_csv(path.parent / "blip.csv", index=False)
    result = CliRunner().invoke(app, ["--root", str(tmp_path), "run", "short"])
    assert result.exit_code == 0, result.output
    layout = Layout(tmp_path)
    metrics = pd.read_parquet(layout.metrics("short"))
    assert list(metrics["run"]) == ["decay"]  # the short run has no row of numbers
    assert metrics.at[0, "natural_frequency_hz"] > 0
    clean = read_raw_run(layout.clean_run("short", "blip"))
    np.testing.assert_array_equal(clean.channels["frame"], decay[:10])  # as recorded
    assert clean.meta["processing"]["measured"] is False
    html = layout.report_html("short").read_text()
    assert "Run blip: not measured: 10 samples, fewer than the 16 that cleaning and the" in html
    assert "too short to clean or measure" in html
    again = CliRunner().invoke(app, ["--root", str(tmp_path), "run", "short", "--json"])
    assert again.exit_code == 0, again.output
    steps = json.loads(again.output)["campaigns"][0]["steps"]
    assert {s["status"] for s in steps} == {"skipped"}  # the kept outputs are up to date


def test_a_campaign_of_runs_too_short_to_measure_is_one_error(tmp_path: Path) -> None:
    only_blip = TEXT.replace(TEXT[TEXT.index("[[runs]]") : TEXT.index('id = "blip"')], "[[runs]]\n")
    path = write_campaign(tmp_path, only_blip, "short")
    t = np.arange(10) / 200.0
    pd.DataFrame({"t": t, "a": np.sin(t)}).to_csv(path.parent / "blip.csv", index=False)
    runner = CliRunner()
    assert runner.invoke(app, ["--root", str(tmp_path), "ingest", "short"]).exit_code == 0
    result = runner.invoke(app, ["--root", str(tmp_path), "process", "short"])
    assert result.exit_code == 1
    assert result.output.strip() == (
        "Error: campaign 'short': no run could be measured (blip: not measured: 10 samples, "
        "fewer than the 16 that cleaning and the metrics need; kept as recorded)"
    )
