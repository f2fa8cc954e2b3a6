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


CTRL_C_WHILE_IMPORTING = """
import builtins, os, signal
real = builtins.__import__

def importing(name, *args, **kwargs):
    if name == "pipeline.blas":  # the first import of the command line's own modules
        os.kill(os.getpid(), signal.SIGINT)
    return real(name, *args, **kwargs)

builtins.__import__ = importing
from pipeline.cli import main
main()
"""


CTRL_C_WHILE_PARSING = """
import os, signal
from pipeline.cli import main
from pipeline.cli.app import _AptmdGroup
real = _AptmdGroup.parse_args

def parse_args(self, ctx, args):  # the command line being parsed, the command not started
    os.kill(os.getpid(), signal.SIGINT)
    return real(self, ctx, args)

_AptmdGroup.parse_args = parse_args
main()
"""


@pytest.mark.parametrize("when", [CTRL_C_WHILE_IMPORTING, CTRL_C_WHILE_PARSING],
                         ids=["importing", "parsing"])  # fmt: skip
def test_ctrl_c_while_the_command_starts_is_one_line(tmp_path: Path, when: str) -> None:
    """Importing the command modules and parsing the command line take seconds on a loaded
    machine; Ctrl-C then printed a KeyboardInterrupt traceback from deep in an import, or
    (parsing) nothing at all, with status 130."""
    import subprocess
    import sys

    result = subprocess.run(
        [sys.executable, "-c", when, "--root", str(tmp_path), "run"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert result.returncode == 130, result.stderr
    assert result.stderr == "Error: interrupted before the command started; nothing was done\n"
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("when", ["mid-run", "after the last read"])
def test_ctrl_c_while_aptmd_run_records_stops_the_run_and_keeps_the_recording(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, when: str
) -> None:
    """The recording step turns Ctrl-C into a clean stop (what was read is kept); aptmd run
    then stopped its campaign with "acquire/ref: acquire/ref: run 'ref' stopped early: None"
    (the stop came as the run ended) and status 1, instead of stopping as interrupted."""
    from conftest import write_campaign

    from pipeline.acquire.virtual import VirtualSource
    from pipeline.store import read_raw_run

    write_campaign(tmp_path)
    real_read = VirtualSource.read
    reads = []

    def read(self):
        chunk = real_read(self)
        reads.append(chunk)
        if (when == "mid-run" and len(reads) == 3) or (when != "mid-run" and chunk is None):
            os.kill(os.getpid(), signal.SIGINT)
        return chunk

    monkeypatch.setattr(VirtualSource, "read", read)
    result = CliRunner().invoke(app, ["--root", str(tmp_path), "run", "demo", "--jobs", "1"])
    assert result.exit_code == 130, result.output
    assert result.stderr.strip().splitlines()[-1] == "Error: interrupted"
    raw = read_raw_run(tmp_path / "raw" / "demo" / "ref.parquet")
    assert raw.meta["status"] == ("partial" if when == "mid-run" else "complete")
    assert not (tmp_path / "raw" / "demo" / "l020.parquet").exists()


STOP_WHILE_PYARROW_IMPORTS_PANDAS = """
import builtins, os
real = builtins.__import__
sent = []

def importing(name, *args, **kwargs):
    if name.startswith("pandas.core") and not sent:  # pandas being imported, halfway
        sent.append(name)
        os.kill(os.getpid(), int(os.environ["STOP_SIGNAL"]))
    return real(name, *args, **kwargs)

builtins.__import__ = importing
from pipeline.cli import main
main()
"""


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_a_stop_while_pyarrow_imports_pandas_is_not_lost(tmp_path: Path, signum: int) -> None:
    """pyarrow imports pandas from C++ on its first conversion of a column to numpy (the
    simulate stage reading the raw table channel) and drops any exception raised during that
    import: a stop there was lost, and ``aptmd simulate`` ran on to its end with status 0."""
    import subprocess
    import sys

    from conftest import write_campaign

    write_campaign(tmp_path)
    result = CliRunner().invoke(app, ["--root", str(tmp_path), "acquire", "demo", "--run", "ref"])
    assert result.exit_code == 0, result.output
    command = [sys.executable, "-c", STOP_WHILE_PYARROW_IMPORTS_PANDAS, "--root", str(tmp_path)]
    result = subprocess.run(
        [*command, "simulate", "demo", "--run", "ref"], capture_output=True, text=True,
        timeout=120, env={**os.environ, "STOP_SIGNAL": str(signum)},
    )  # fmt: skip
    expected = "interrupted" if signum == signal.SIGINT else "terminated"
    assert result.returncode == 128 + signum, result.stderr
    assert result.stderr == f"Error: {expected}\n"
    sim = tmp_path / "processed" / "demo" / "sim"
    assert not sim.exists() or list(sim.iterdir()) == []
