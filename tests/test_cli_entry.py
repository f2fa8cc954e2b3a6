"""The installed ``aptmd`` command: its entry point, its exit status and output as a shell or
a scheduler sees them (a process of its own, not Typer's test runner)."""

from __future__ import annotations

import subprocess
import sys
from importlib.metadata import entry_points
from pathlib import Path


def test_the_aptmd_command_is_the_cli_main() -> None:
    (script,) = [e for e in entry_points(group="console_scripts") if e.name == "aptmd"]
    assert script.value == "pipeline.cli:main"


def _aptmd(*args: str) -> subprocess.CompletedProcess[str]:
    command = Path(sys.executable).with_name("aptmd")
    return subprocess.run([str(command), *args], capture_output=True, text=True, timeout=120)


def test_the_command_prints_and_exits_with_the_apps_status(tmp_path: Path) -> None:
    done = _aptmd("--root", str(tmp_path), "version")
    assert done.returncode == 0
    assert done.stdout.startswith("aptmd ")
    failed = _aptmd("--root", str(tmp_path), "report", "nope")
    assert failed.returncode == 1
    assert failed.stdout == ""
    assert failed.stderr.count("\n") == 1
    assert failed.stderr.startswith("Error: ") and "nope" in failed.stderr
    assert "Traceback" not in failed.stderr
    usage = _aptmd("--root", str(tmp_path), "no-such-command")
    assert usage.returncode == 2
