"""``aptmd acquire`` from the command line: virtual stand, skip, replace, note, errors."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import CAMPAIGN_TOML, write_campaign
from typer.testing import CliRunner

from pipeline.cli import app
from pipeline.layout import Layout
from pipeline.store import read_raw_run


def _run(root: Path, *args: str):
    return CliRunner().invoke(app, ["--root", str(root), "acquire", *args])


def test_records_every_run_then_skips_them(campaign_file: Path) -> None:
    root = campaign_file.parents[1]
    first = _run(root, "demo", "--note", "first <b>take</b>")
    assert first.exit_code == 0, first.output
    assert "ref: complete, 4,000 samples per channel" in first.output
    assert "l020: complete, 4,000 samples per channel" in first.output
    raw = read_raw_run(Layout(root).raw_run("demo", "l020"))
    assert raw.meta["note"] == "first <b>take</b>" and raw.meta["settings"]["length_m"] == 0.02
    again = _run(root, str(campaign_file), "--run", "l020")
    assert again.exit_code == 0
    assert "l020: skipped (already recorded in" in again.output and "--replace" in again.output


def test_replace_needs_confirmation(campaign_file: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    root = campaign_file.parents[1]
    assert _run(root, "demo", "--run", "ref").exit_code == 0
    path = Layout(root).raw_run("demo", "ref")
    before = path.read_bytes()
    refused = _run(root, "demo", "--run", "ref", "--replace")
    assert refused.exit_code == 1
    assert refused.output.strip().endswith("cannot ask (no terminal); pass --yes to go ahead")
    assert path.read_bytes() == before
    monkeypatch.setattr("pipeline.cli.acquire._interactive", lambda: True)
    answered_no = CliRunner().invoke(
        app, ["--root", str(root), "acquire", "demo", "--run", "ref", "--replace"], input="n\n"
    )
    assert answered_no.exit_code == 0
    assert "ref: skipped (replace not confirmed)" in answered_no.output
    assert path.read_bytes() == before
    monkeypatch.undo()
    done = _run(root, "demo", "--run", "ref", "--replace", "--yes", "--note", "second")
    assert done.exit_code == 0, done.output
    assert read_raw_run(path).meta["note"] == "second"


def test_bad_run_ids_are_one_error_line(campaign_file: Path, tmp_path: Path) -> None:
    root = campaign_file.parents[1]
    unknown = _run(root, "demo", "--run", "nope")
    assert unknown.exit_code == 1
    assert "no run 'nope' in this campaign (runs: ref, l020)" in unknown.output
    text = CAMPAIGN_TOML + '\n[[runs]]\nid = "old"\nsource = "old.csv"\n'
    other = write_campaign(tmp_path / "other", text)
    ingested = _run(tmp_path / "other", str(other), "--run", "old")
    assert ingested.exit_code == 1
    assert "is recorded elsewhere" in ingested.output and "aptmd ingest" in ingested.output
    missing_hw = _run(root, "demo", "--run", "ref", "--backend", "daqmx", "--yes")
    assert missing_hw.exit_code == 1
    assert "has no physical_channel" in missing_hw.output


def test_recover_with_nothing_pending(campaign_file: Path) -> None:
    result = _run(campaign_file.parents[1], "demo", "--recover")
    assert result.exit_code == 0
    assert "demo: no interrupted recording to recover" in result.output


def test_help_lists_the_commands() -> None:
    result = CliRunner().invoke(app, ["--help"])
    assert "acquire" in result.output and "devices" in result.output
    help_text = CliRunner().invoke(app, ["acquire", "--help"]).output
    for option in ("--run", "--backend", "--replace", "--realtime", "--note", "--yes", "--recover"):
        assert option in help_text
