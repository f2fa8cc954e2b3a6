"""What a hostile pass over the command line found: options at their edges, a campaign that
fails before any step, a terminal that cannot show every character."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import CAMPAIGN_TOML, write_campaign
from typer.testing import CliRunner

from pipeline.cli import app

runner = CliRunner()


@pytest.mark.parametrize("wait", ["nan", "-1", "-0.5"])
def test_a_wait_that_is_not_a_duration_is_a_usage_error(tmp_path: Path, wait: str) -> None:
    """``--wait nan`` gave filelock's ValueError traceback; a negative one waited for ever."""
    write_campaign(tmp_path)
    result = runner.invoke(app, ["--root", str(tmp_path), "run", "demo", "--wait", wait])
    assert result.exit_code == 2, result.output
    assert "Traceback" not in result.output
    assert "Invalid value for --wait" in result.output and "must be a number of seconds" in (
        " ".join(result.output.replace("│", " ").split())
    )
    assert not (tmp_path / "raw").exists()


def test_a_campaign_that_fails_to_load_says_its_error_not_nothing_to_do(tmp_path: Path) -> None:
    text = CAMPAIGN_TOML.replace('pendulum = "absent"\n', 'pendulum = "absent"\nreference = "x"\n')
    write_campaign(tmp_path, text)
    result = runner.invoke(app, ["--root", str(tmp_path), "run", "demo"])
    assert result.exit_code == 1
    assert "nothing to do" not in result.output
    (line,) = result.stderr.strip().splitlines()
    assert line.startswith("Error: demo: ") and "runs[0].reference = 'x'" in line


def test_an_ascii_terminal_gets_escapes_not_a_traceback(tmp_path: Path) -> None:
    """``LC_ALL=C`` with Python's UTF-8 mode off makes stdout ASCII: a column named with an
    accent, a micro sign and an emoji failed the command with a UnicodeEncodeError."""
    source = tmp_path / "mu.csv"
    rows = [f"{i / 100},{math.sin(i / 10):.5f}" for i in range(200)]
    source.write_text("time_s,accél µ 🎉\n" + "\n".join(rows) + "\n", encoding="utf-8")
    env = {**os.environ, "LC_ALL": "C", "LANG": "C", "PYTHONUTF8": "0"}
    env.pop("PYTHONIOENCODING", None)
    child = "from pipeline.cli import main; main()"
    done = subprocess.run(
        [sys.executable, "-c", child, "inspect", str(source)],
        capture_output=True,
        env=env,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr.decode("ascii", "replace")
    out = done.stdout.decode("ascii")  # ASCII only, as the terminal asked
    assert "acc\\xe9l \\xb5 \\U0001f389" in out and b"Traceback" not in done.stderr


def test_a_campaign_found_by_its_id_must_declare_that_id(tmp_path: Path) -> None:
    """campaigns/demo.toml declaring id = "other": `aptmd run demo` recorded into raw/other/,
    the folders of whichever campaign file declares "other" too (a copy saved under a new name
    is the usual way)."""
    write_campaign(tmp_path, CAMPAIGN_TOML.replace('id = "demo"', 'id = "other"', 1))
    for command in ("run", "acquire", "process"):
        result = runner.invoke(app, ["--root", str(tmp_path), command, "demo"])
        assert result.exit_code == 1, result.output
        line = result.stderr.strip().splitlines()[-1]
        assert "demo.toml: campaign.id = 'other': the file was found as campaign 'demo'" in line
        assert "set id = 'demo' in it, or rename the file to other.toml" in line
    assert not (tmp_path / "raw").exists()
    # given by its path, the file is what it says
    path = tmp_path / "campaigns" / "demo.toml"
    assert runner.invoke(app, ["--root", str(tmp_path), "acquire", str(path)]).exit_code == 0
    assert (tmp_path / "raw" / "other").is_dir()


@pytest.mark.parametrize("rate", ["inf", "1e308", "1e-300", "nan", "0"])
def test_an_ingest_rate_no_recording_has_is_a_usage_error(tmp_path: Path, rate: str) -> None:
    """--sample-rate 1e308 and 1e-300 were ingested as "complete" runs; inf failed naming the
    raw file and its time column, not the option."""
    write_campaign(tmp_path)
    source = tmp_path / "rec.csv"
    source.write_text("table,frame\n" + "\n".join("0.1,0.2" for _ in range(100)) + "\n")
    result = runner.invoke(
        app,
        ["--root", str(tmp_path), "ingest", "demo", "--run", "ref", str(source), "--sample-rate",
         rate],
    )  # fmt: skip
    assert result.exit_code == 2, result.output
    text = " ".join(result.output.replace("│", " ").split())
    assert "Invalid value for --sample-rate" in text and "from 0.001 to 1e+08 Hz" in text
    assert not (tmp_path / "raw").exists()


def one_error_line(result) -> str:
    assert result.exit_code == 1, result.output
    assert "Traceback" not in result.output
    (line,) = result.stderr.strip().splitlines()
    assert line.startswith("Error: ")
    return line


TUNE = ["tune", "--frame-hz", "5", "--frame-mass", "0.7", "--pendulum-mass", "0.1"]


@pytest.mark.parametrize(
    ("extra", "said"),
    [
        (["--pendulum-mass", "1e300"], "--pendulum-mass: pendulum_mass_kg = 1e+300 kg is outside"),
        (["--length", "1e300"], "--length 1e+300: a cable length must be from 0.0001 to 100 m"),
        (["--length", "nan"], "--length nan: a cable length must be from"),
        (["--frame-hz", "inf"], "--frame-hz inf must be a finite frequency > 0 Hz"),
    ],
)
def test_tune_values_the_model_cannot_take_are_one_line(extra: list[str], said: str) -> None:
    """1e300 kg and 1e300 m were OverflowError tracebacks from the model."""
    line = one_error_line(runner.invoke(app, [*TUNE, *extra]))
    assert said in line


def test_a_channel_given_twice_on_the_command_line_is_a_usage_error(tmp_path: Path) -> None:
    """``--column frame=frame --column frame=table`` ingested the second, silently."""
    write_campaign(tmp_path)
    (tmp_path / "r.csv").write_text("time_s,table,frame\n0,1,2\n0.1,1,2\n0.2,1,2\n")
    args = ["--root", str(tmp_path), "ingest", "demo", "--run", "ref", str(tmp_path / "r.csv")]
    result = runner.invoke(app, [*args, "--column", "frame=frame", "--column", "frame=table"])
    assert result.exit_code == 2, result.output
    assert "frame is given twice ('frame' and 'table')" in " ".join(
        result.output.replace("│", " ").split()
    )


def test_aptmd_run_json_is_json_when_a_campaign_cannot_be_found(tmp_path: Path) -> None:
    """It printed nothing on stdout (a campaign that failed to load gave {"ok": false, ...}),
    and a campaign that failed gave no Error line."""
    import json

    write_campaign(tmp_path, CAMPAIGN_TOML.replace("duration_s = 4", 'duration_s = "x"'))
    missing = runner.invoke(app, ["--root", str(tmp_path), "run", "nope", "--json"])
    line = one_error_line(missing)
    assert json.loads(missing.stdout) == {"ok": False, "error": line[7:], "campaigns": []}
    failed = runner.invoke(app, ["--root", str(tmp_path), "run", "demo", "--json"])
    line = one_error_line(failed)
    assert json.loads(failed.stdout)["ok"] is False
    assert line.startswith("Error: demo: ") and "duration_s = 'x'" in line


def test_a_line_break_in_a_file_name_keeps_the_error_on_one_line(tmp_path: Path) -> None:
    line = one_error_line(runner.invoke(app, ["inspect", str(tmp_path / "new\nline.csv")]))
    assert line == f"Error: {tmp_path}/new\\nline.csv: no such file"
