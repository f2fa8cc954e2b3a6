"""``aptmd simulate`` and ``aptmd tune`` through the command line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from pipeline.cli import app
from pipeline.store import read_raw_run
from tests.conftest import write_campaign

runner = CliRunner()


def invoke(*args: str):
    return runner.invoke(app, list(args))


def test_simulate_one_run(tmp_path: Path) -> None:
    write_campaign(tmp_path)
    result = invoke("--root", str(tmp_path), "simulate", "demo", "--run", "l020")
    assert result.exit_code == 0, result.output
    path = tmp_path / "processed" / "demo" / "sim" / "l020.parquet"
    assert f"wrote {path}" in result.output
    assert read_raw_run(path).meta["model"]["pendulum"] == "free"
    assert not (tmp_path / "processed" / "demo" / "sim" / "ref.parquet").exists()


def test_simulate_every_run(tmp_path: Path) -> None:
    write_campaign(tmp_path)
    result = invoke("--root", str(tmp_path), "-q", "simulate", "demo", "--parameters", "campaign")
    assert result.exit_code == 0, result.output
    assert result.output == ""
    assert sorted(p.name for p in (tmp_path / "processed/demo/sim").iterdir()) == [
        "l020.parquet", "ref.parquet",
    ]  # fmt: skip


def test_unknown_run_is_one_error_line(tmp_path: Path) -> None:
    write_campaign(tmp_path)
    result = invoke("--root", str(tmp_path), "simulate", "demo", "--run", "zzz")
    assert result.exit_code == 1
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: ") and "'zzz'" in lines[0]


def test_tune_from_frame_frequency() -> None:
    result = invoke("tune", "--frame-hz", "5", "--frame-mass", "0.7", "--pendulum-mass", "0.1")
    assert result.exit_code == 0, result.output
    assert "tuned length (Den Hartog)   1.298 cm" in result.output
    assert "pure absorber length        0.994 cm" in result.output
    assert "detuning %" in result.output and result.output.count("\n") > 12


def test_tune_json_and_stiffness() -> None:
    result = invoke(
        "tune", "--stiffness", "690.8723", "--frame-mass", "0.7", "--pendulum-mass", "0.1",
        "--length", "0.02", "--length", "0.05", "--json",
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    doc = json.loads(result.output)
    assert doc["tuned_length_m"] == pytest.approx(0.012982, abs=1e-6)
    assert [row["length_m"] for row in doc["mistuning"]] == [0.02, 0.05]


def test_tune_from_a_campaign(tmp_path: Path) -> None:
    write_campaign(tmp_path)
    result = invoke("--root", str(tmp_path), "tune", "demo", "--json")
    assert result.exit_code == 0, result.output
    assert json.loads(result.output)["stand"]["frame_damping_n_s_per_m"] == 1.759292


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--frame-hz", "5"], "--frame-mass and --pendulum-mass"),
        (["--frame-mass", "0.7", "--pendulum-mass", "0.1"], "--frame-hz or --stiffness"),
        (["--frame-hz", "-5", "--frame-mass", "0.7", "--pendulum-mass", "0.1"], "> 0"),
    ],
)
def test_tune_errors(args: list[str], message: str) -> None:
    result = invoke("tune", *args)
    assert result.exit_code == 1
    assert result.output.startswith("Error: ") and message in result.output
