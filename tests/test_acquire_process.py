"""Real acquisition processes, stopped by signals: nothing journalled is ever lost."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import CAMPAIGN_TOML, write_campaign
from typer.testing import CliRunner

from pipeline.acquire.journal import read_manifest, scan_journal
from pipeline.acquire.virtual import VirtualSource
from pipeline.cli import app
from pipeline.config import load_campaign
from pipeline.layout import Layout
from pipeline.store import read_raw_run

LONG = CAMPAIGN_TOML.replace("duration_s = 4", "duration_s = 60")
CHILD = "from pipeline.cli import app; app(prog_name='aptmd')"


def _start(root: Path) -> subprocess.Popen:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    command = [sys.executable, "-c", CHILD, "--root", str(root), "acquire", "demo"]
    return subprocess.Popen(
        [*command, "--run", "l020", "--realtime"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )


def _wait_for_records(folder: Path, records: int, process: subprocess.Popen) -> int:
    """Wait until the journal holds ``records`` intact chunks; return its sample count."""
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        assert process.poll() is None, process.communicate()
        if (folder / "journal.bin").exists():
            info = scan_journal(folder)
            if info.records >= records:
                return info.samples
        time.sleep(0.05)
    process.kill()
    raise AssertionError("the acquisition did not journal in time")


def _expected(root: Path, samples: int) -> np.ndarray:
    campaign = load_campaign(root / "campaigns" / "demo.toml")
    source = VirtualSource(campaign, campaign.run("l020"))
    return np.clip(source.generate(0, samples), -source._range, source._range - source._lsb)


@pytest.mark.slow
def test_sigkill_mid_run_then_recover_keeps_every_fsynced_sample(tmp_path: Path) -> None:
    write_campaign(tmp_path, LONG)
    folder = Layout(tmp_path).journal_dir("demo", "l020")
    process = _start(tmp_path)
    seen = _wait_for_records(folder, 5, process)
    process.send_signal(signal.SIGKILL)
    process.communicate(timeout=10)
    assert read_manifest(folder)["state"] == "acquiring"
    assert not Layout(tmp_path).raw_run("demo", "l020").exists()
    # a new acquisition refuses to record over the interrupted one
    blocked = CliRunner().invoke(app, ["--root", str(tmp_path), "acquire", "demo", "--run", "l020"])
    assert "an interrupted recording is waiting" in blocked.output
    result = CliRunner().invoke(app, ["--root", str(tmp_path), "acquire", "demo", "--recover"])
    assert result.exit_code == 0, result.output
    assert "l020: partial" in result.output
    raw = read_raw_run(Layout(tmp_path).raw_run("demo", "l020"))
    assert raw.meta["status"] == "partial"
    assert raw.time_s.size >= seen
    expected = _expected(tmp_path, raw.time_s.size)
    np.testing.assert_array_equal(raw.channels["table"], expected[0])
    np.testing.assert_array_equal(raw.channels["frame"], expected[1])
    assert not folder.exists()


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_a_stop_signal_ends_the_recording_cleanly_in_a_partial_run(
    tmp_path: Path, signum: int
) -> None:
    """Ctrl-C, SIGTERM, or SIGHUP when the terminal closes; the exit status is 128 + the
    signal's number, as for every command (it was 130, Ctrl-C's, for all three: a service
    manager stopping a recording with SIGTERM saw an interrupt)."""
    write_campaign(tmp_path, LONG)
    layout = Layout(tmp_path)
    process = _start(tmp_path)
    seen = _wait_for_records(layout.journal_dir("demo", "l020"), 3, process)
    process.send_signal(signum)
    _, stderr = process.communicate(timeout=30)
    assert process.returncode == 128 + signum, stderr
    assert "stopped early: interrupted by the operator" in stderr
    raw = read_raw_run(layout.raw_run("demo", "l020"))
    assert raw.meta["status"] == "partial"
    assert seen <= raw.time_s.size < 60_000
    np.testing.assert_array_equal(raw.channels["frame"], _expected(tmp_path, raw.time_s.size)[1])
    assert not layout.journal_dir("demo", "l020").exists()
    assert not layout.raw_run("demo", "ref").exists()  # the stage stopped after the interruption


@pytest.mark.slow
def test_a_second_acquire_during_a_live_recording_says_it_is_in_progress(tmp_path: Path) -> None:
    write_campaign(tmp_path, LONG)
    folder = Layout(tmp_path).journal_dir("demo", "l020")
    process = _start(tmp_path)
    try:
        _wait_for_records(folder, 2, process)
        second = CliRunner().invoke(
            app, ["--root", str(tmp_path), "acquire", "demo", "--run", "l020"]
        )
        assert "l020: skipped (a recording of this run is in progress" in second.output
        assert "interrupted" not in second.output
    finally:
        process.send_signal(signal.SIGINT)
        process.communicate(timeout=30)
    assert Layout(tmp_path).raw_run("demo", "l020").exists()
