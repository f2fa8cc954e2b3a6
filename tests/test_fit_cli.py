"""``aptmd fit`` through the Typer app."""

from __future__ import annotations

import json
from pathlib import Path

from conftest import write_campaign
from test_fit_stage import SERIES
from test_process_stage import make_runs
from typer.testing import CliRunner

from pipeline.cli import app

runner = CliRunner()


def test_fit_after_process(tmp_path: Path) -> None:
    make_runs(tmp_path, SERIES)
    assert runner.invoke(app, ["--root", str(tmp_path), "process", "demo", "--json"]).exit_code == 0
    result = runner.invoke(app, ["--root", str(tmp_path), "fit", "demo", "--method", "joint"])
    assert result.exit_code == 0, result.output
    assert "joint fit on runs l020, l050, l070, ref" in result.stdout
    assert "frame_frequency_hz" in result.stdout
    as_json = runner.invoke(app, ["--root", str(tmp_path), "fit", "demo", "--json"])
    doc = json.loads(as_json.stdout)
    assert doc["method"] == "stepwise"
    assert doc == json.loads((tmp_path / "processed/demo/fitted_parameters.json").read_text())


def test_fit_before_process_is_one_error_line(tmp_path: Path) -> None:
    write_campaign(tmp_path)
    result = runner.invoke(app, ["--root", str(tmp_path), "fit", "demo"])
    assert result.exit_code == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("Error: ") and "run the stage that produces it first" in lines[0]
    bad = runner.invoke(app, ["--root", str(tmp_path), "fit", "demo", "--method", "magic"])
    assert bad.exit_code == 2


def test_bootstrap_without_the_time_method_is_one_error_line(tmp_path: Path) -> None:
    write_campaign(tmp_path)
    result = runner.invoke(app, ["--root", str(tmp_path), "fit", "demo", "--bootstrap", "5"])
    assert result.exit_code == 1
    assert result.stderr.strip() == (
        "Error: --bootstrap applies to the time method only, not 'stepwise'"
    )
