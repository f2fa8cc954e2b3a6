"""SIGTERM to any aptmd command (systemd stopping a service, a batch system's time limit):
the command unwinds as on Ctrl-C, so its clean-up runs, and ends with one line and status 143."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

import pipeline.store
from pipeline.cli import app


def test_sigterm_unwinds_the_command_and_exits_143(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    cleaned = []

    def versions_then_sigterm() -> dict[str, str]:
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1)  # the handler's exception ends this at once
            return {"aptmd": "?"}
        finally:
            cleaned.append(True)

    monkeypatch.setattr(pipeline.store, "package_versions", versions_then_sigterm)
    before = signal.getsignal(signal.SIGTERM)
    result = CliRunner().invoke(app, ["--root", str(tmp_path), "version"])
    assert result.exit_code == 143
    assert result.stderr.strip() == "Error: terminated"
    assert cleaned == [True] and "aptmd" not in result.stdout
    assert signal.getsignal(signal.SIGTERM) is before  # the handler is the command's only
