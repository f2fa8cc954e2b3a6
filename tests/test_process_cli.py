"""``aptmd process`` through the Typer app."""

from __future__ import annotations

import json
from pathlib import Path

from conftest import write_campaign
from test_process_stage import REQUIRED, make_runs
from typer.testing import CliRunner

import pipeline.cli.process  # noqa: F401  (registers the command)
from pipeline.cli.app import app

runner = CliRunner()


def test_process_json_and_summary(tmp_path: Path) -> None:
    make_runs(tmp_path)
    result = runner.invoke(app, ["--root", str(tmp_path), "process", "demo", "--json"])
    assert result.exit_code == 0, result.output
    doc = json.loads(result.stdout)
    assert [(r["run"], r["channel"]) for r in doc] == [
        ("ref", "table"), ("ref", "frame"), ("l020", "table"), ("l020", "frame"),
    ]  # fmt: skip
    assert all(key in doc[0] for key in REQUIRED)
    assert doc[0]["reduction_peak_pct"] is None  # NaN becomes null
    assert doc[3]["reduction_peak_pct"] > 40
    table = runner.invoke(app, ["--root", str(tmp_path), "process", "demo"])
    assert table.exit_code == 0, table.output
    assert "Processed runs" in table.stdout and "l020" in table.stdout
    assert (tmp_path / "processed" / "demo" / "metrics.csv").exists()


def test_process_without_raw_runs_is_one_error_line(tmp_path: Path) -> None:
    write_campaign(tmp_path)
    result = runner.invoke(app, ["--root", str(tmp_path), "process", "demo"])
    assert result.exit_code == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("Error: campaign 'demo': no raw runs under ")
    assert "Traceback" not in result.output
