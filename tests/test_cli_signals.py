"""SIGTERM to any aptmd command (systemd stopping a service, a batch system's time limit), or
SIGHUP (its terminal or ssh session closed): the command unwinds as on Ctrl-C, so its clean-up
runs (no temporary file is left), and ends with one line and status 128 + the signal."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

import pipeline.store
from pipeline.cli import app


@pytest.mark.parametrize(
    ("signum", "message"),
    [(signal.SIGTERM, "terminated")]
    + ([(signal.SIGHUP, "hangup (the terminal closed)")] if hasattr(signal, "SIGHUP") else []),
    ids=lambda v: signal.Signals(v).name if isinstance(v, int) else "",
)
def test_a_stop_signal_unwinds_the_command_and_exits_128_plus_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, signum: int, message: str
) -> None:
    cleaned = []

    def versions_then_signal() -> dict[str, str]:
        try:
            os.kill(os.getpid(), signum)
            time.sleep(1)  # the handler's exception ends this at once
            return {"aptmd": "?"}
        finally:
            cleaned.append(True)

    monkeypatch.setattr(pipeline.store, "package_versions", versions_then_signal)
    before = signal.getsignal(signum)
    result = CliRunner().invoke(app, ["--root", str(tmp_path), "version"])
    assert result.exit_code == 128 + signum
    assert result.stderr.strip() == f"Error: {message}"
    assert cleaned == [True] and "aptmd" not in result.stdout
    assert signal.getsignal(signum) is before  # the handler is the command's only
