"""The command line follows Click's and Typer's habits: ``--version``, shell completion, ``-v`` and
``-q`` after the command too, Click's metavars, progress on long work, no numpy warnings, an
evenly paced virtual stand, and tables that fit 80 columns."""

from __future__ import annotations

import json
import math
import re
from contextlib import contextmanager
from importlib.metadata import version
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import typer.main
from rich.console import Console
from test_report_fixtures import store  # noqa: F401
from typer.testing import CliRunner

from pipeline.cli import app

COMMANDS = sorted(typer.main.get_command(app).commands)
runner = CliRunner()


def _help(*args: str) -> str:
    return runner.invoke(app, [*args, "--help"], prog_name="aptmd", env={"COLUMNS": "80"}).output


def test_version_option_prints_the_package_version() -> None:
    result = runner.invoke(app, ["--version"])
    assert result.exit_code == 0
    assert result.output == f"aptmd {version('aptmd')}\n"


def test_shell_completion_is_offered_and_completes_commands() -> None:
    shown = _help()
    assert "--install-completion" in shown and "--show-completion" in shown
    result = runner.invoke(
        app,
        [],
        prog_name="aptmd",
        env={"_APTMD_COMPLETE": "complete_bash", "COMP_WORDS": "aptmd rep", "COMP_CWORD": "1"},
    )
    assert result.exit_code == 0
    assert result.output.split() == ["report"]


@pytest.mark.parametrize("name", COMMANDS)
def test_every_command_takes_verbose_and_quiet_after_its_name(name: str) -> None:
    shown = _help(name)
    assert re.search(r"--verbose\s+-v\s", shown), shown
    assert re.search(r"--quiet\s+-q\s", shown), shown


@pytest.mark.parametrize("where", ["before", "after"])
def test_quiet_silences_a_command_before_or_after_its_name(campaign_file: Path, where: str) -> None:
    args = ["acquire", str(campaign_file), "--recover"]
    loud = runner.invoke(app, args)
    assert loud.exit_code == 0 and "no interrupted recording" in loud.output
    quiet = runner.invoke(app, ["-q", *args] if where == "before" else [*args, "-q"])
    assert quiet.exit_code == 0 and quiet.output == ""
    verbose = runner.invoke(app, [*args, "--verbose"])
    assert verbose.exit_code == 0 and "no interrupted recording" in verbose.output


@pytest.mark.parametrize("name", COMMANDS)
def test_help_uses_clicks_metavars(name: str) -> None:
    shown = _help(name)
    for typer_style in ("<bool>", "<str>", "<float>", "<int", "list[", "{"):
        assert typer_style not in shown, f"aptmd {name} --help shows {typer_style!r}"
    usage = next(line for line in shown.splitlines() if "Usage:" in line)
    assert re.fullmatch(r"\s*Usage: aptmd \w+ \[OPTIONS\]( \[?[A-Z]+\]?(\.\.\.)?)*\s*", usage)
    for flag in ("--help", "--verbose", "--quiet"):  # nothing between a flag and its help
        assert re.search(rf"{flag}( +-\w)? +[A-Z][a-z]", shown), (flag, shown)


def test_metavars_name_the_value_types() -> None:
    run = _help("run")
    assert re.search(r"--jobs\s+-j\s+INTEGER RANGE", run)
    assert re.search(r"--wait\s+FLOAT", run) and re.search(r"--scheduler\s+TEXT", run)
    assert "Usage: aptmd run [OPTIONS] [CAMPAIGNS]..." in run
    assert re.search(r"--length\s+FLOAT", _help("tune"))
    acquire = _help("acquire")
    assert "Usage: aptmd acquire [OPTIONS] CAMPAIGN" in acquire
    assert re.search(r"--backend\s+\[daqmx\|virtual\]", acquire)
    assert re.search(r"--run\s+TEXT", acquire)
    assert re.search(r"--root\s+DIRECTORY", _help())
    missing = runner.invoke(app, ["acquire"], prog_name="aptmd")
    assert missing.exit_code == 2 and "Missing argument 'CAMPAIGN'" in missing.output


@pytest.mark.slow
def test_report_tells_its_progress(store, monkeypatch: pytest.MonkeyPatch) -> None:  # noqa: F811
    from pipeline.cli import report as report_cli

    campaign, layout = store
    ticks: list[tuple[str, int, int]] = []

    @contextmanager
    def recording_bar(enabled: bool):
        yield lambda *tick: ticks.append(tick)

    monkeypatch.setattr(report_cli, "progress_bar", recording_bar)
    result = runner.invoke(
        app, ["--root", str(layout.root), "report", campaign.id, "--format", "html"]
    )
    assert result.exit_code == 0, result.output
    steps = [f"figures of run {run.id}" for run in campaign.runs] + ["campaign figures", "HTML"]
    assert [t[0] for t in ticks] == [*steps, "done"]
    total = len(steps)
    assert [t[1:] for t in ticks] == [(i, total) for i in range(total + 1)]


@pytest.mark.parametrize(
    "args",
    [
        ["--frame-hz", "1", "--frame-mass", "1", "--pendulum-mass", "0.1"],  # f0 on the grid
        ["--frame-hz", "5", "--frame-mass", "0.7", "--pendulum-mass", "0.1"],
        ["--stiffness", "100", "--frame-mass", "1", "--pendulum-mass", "0.05"],
    ],
)
def test_tune_without_frame_damping_gives_a_result_and_no_warning(args: list[str]) -> None:
    """pytest turns warnings into errors: a numpy RuntimeWarning would fail the command."""
    shown = runner.invoke(app, ["tune", *args])
    assert shown.exit_code == 0, shown.output
    assert "Warning" not in shown.output
    result = runner.invoke(app, ["tune", *args, "--json"])
    assert result.exit_code == 0, result.output
    doc = json.loads(result.output)  # strict JSON: no Infinity, no NaN
    for row in doc["mistuning"]:
        assert all(math.isfinite(v) for v in row.values()), row
        # an undamped frame's response at resonance is unbounded: any damper removes all of it
        assert row["reduction_at_excitation_pct"] == pytest.approx(100.0)


def test_tune_with_frame_damping_reduces_less_than_all() -> None:
    args = ["tune", "--frame-hz", "1", "--frame-mass", "1", "--pendulum-mass", "0.1"]
    doc = json.loads(runner.invoke(app, [*args, "--frame-damping-ratio", "0.02", "--json"]).output)
    assert all(0 < row["reduction_at_excitation_pct"] < 100 for row in doc["mistuning"])


class FakeClock:
    """time.monotonic and time.sleep of a clock that moves only when told (or slept)."""

    def __init__(self) -> None:
        self.now = 1000.0

    def monotonic(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        assert seconds > 0
        self.now += seconds


def test_realtime_virtual_stand_hands_chunks_over_evenly(
    campaign_file: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A slow first chunk (imports, caches) delays the run; the chunks after it still come one
    chunk's duration apart, as the hardware delivers them, instead of a burst that catches up."""
    from pipeline.acquire import virtual
    from pipeline.config import load_campaign

    clock = FakeClock()
    monkeypatch.setattr(virtual.time, "monotonic", clock.monotonic)
    monkeypatch.setattr(virtual.time, "sleep", clock.sleep)
    campaign = load_campaign(campaign_file)
    source = virtual.VirtualSource(campaign, campaign.runs[1], realtime=True)
    generate = source.generate
    calls = []

    def slow_first(first: int, n: int) -> np.ndarray:
        calls.append(first)
        if len(calls) == 1:
            clock.now += 0.8  # the first chunk takes 0.8 s to make
        return generate(first, n)

    monkeypatch.setattr(source, "generate", slow_first)
    source.start()
    handed: list[float] = []
    while source.read() is not None:
        handed.append(clock.now)
    chunk_s = source.chunk / source.actual_rate_hz
    gaps = np.diff(handed)
    assert len(handed) == math.ceil(source.total_samples / source.chunk) > 10
    np.testing.assert_allclose(gaps[:-1], chunk_s, rtol=1e-9)
    duration_s = source.total_samples / source.actual_rate_hz
    assert handed[-1] - 1000.0 == pytest.approx(duration_s + 0.8 - chunk_s, abs=1e-9)


def test_realtime_virtual_stand_keeps_the_wall_clock(
    campaign_file: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from pipeline.acquire import virtual
    from pipeline.config import load_campaign

    clock = FakeClock()
    monkeypatch.setattr(virtual.time, "monotonic", clock.monotonic)
    monkeypatch.setattr(virtual.time, "sleep", clock.sleep)
    campaign = load_campaign(campaign_file)
    source = virtual.VirtualSource(campaign, campaign.runs[0], realtime=True)
    source.start()
    samples = 0
    while (chunk := source.read()) is not None:
        samples += chunk.data.shape[1]
        assert clock.now - 1000.0 == pytest.approx(samples / source.actual_rate_hz)


def _lines(renderable: object, width: int = 80) -> list[str]:
    console = Console(width=width, record=True, color_system=None)
    console.print(renderable)
    return console.export_text().splitlines()


def test_process_summary_fits_80_columns_without_cutting_headings() -> None:
    from pipeline.cli.process import summary_table

    row = {
        "role": "frame",
        "run": "old-l050-ingested",
        "channel": "frame_top",
        "excitation_hz_measured": 4.987,
        "peak_m_s2": 12.345,
        "steady_amplitude_m_s2": 9.123,
        "reduction_steady_pct": -12.5,
        "reduction_peak_pct": -10.0,
        "settling_time_s": 12.45,
        "transmissibility": 12.34,
        "model_error_pct": 10.2,
        "outliers": 1234,
    }
    table = summary_table(pd.DataFrame([row, {**row, "run": "ref"}]))
    lines = _lines(table)
    assert max(len(line) for line in lines) <= 80
    text = "\n".join(lines)
    assert "…" not in text
    for column in table.columns:
        for word in str(column.header).split("\n"):
            assert re.search(rf"(^|\s){re.escape(word)}(\s|$)", text, re.M), word
    for value in ("4.987", "12.345", "9.123", "-12.5", "12.45", "12.34", "10.20", "1234"):
        assert re.search(rf"(^|\s){re.escape(value)}(\s|$)", text, re.M), value
    assert re.search(r"red\. %[^\n]*\n[^\n]*steady", text)  # the basis, in its heading


@pytest.mark.parametrize("name", ["frame_top_m_s2", "a_very_long_channel_name_for_the_frame_top"])
def test_inspect_fits_80_columns_without_cutting_headings_or_names(
    tmp_path: Path, name: str
) -> None:
    """Piped, the table takes 80 columns, or more where a channel name would otherwise be
    broken (names are copied into --column)."""
    path = tmp_path / "long.csv"
    t = np.arange(2000) / 1000.0
    rows = np.column_stack([t, 1234.5678 * np.sin(t), -0.001234 * np.cos(t)])
    body = "\n".join(",".join(map(str, r)) for r in rows)
    path.write_text(f"time_s,{name},table_m_s2\n{body}\n")
    result = runner.invoke(app, ["inspect", str(path)])
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    table = lines[lines.index(next(x for x in lines if x.strip().startswith("channel"))) :]
    assert "…" not in result.output
    assert table[0].split() == [
        "channel",
        "unit",
        "samples",
        "rate",
        "Hz",
        "time",
        "s",
        "min",
        "max",
    ]
    assert any(line.split()[:1] == [name] for line in table)
    if len(name) < 20:
        assert max(len(line) for line in table) <= 80, result.output


def test_a_reader_that_leaves_early_ends_the_output_quietly() -> None:
    """``aptmd version | head -1``: no "Error: ... Broken pipe" line when the reader has
    closed the pipe before aptmd writes (here before it starts, so that every write fails)."""
    import os
    import subprocess
    import sys

    read, write = os.pipe()
    os.close(read)
    try:
        done = subprocess.run([sys.executable, "-m", "pipeline.cli", "version"],
                              stdout=write, stderr=subprocess.PIPE, timeout=120)  # fmt: skip
    finally:
        os.close(write)
    err = done.stderr.decode()
    assert "Error" not in err and "Traceback" not in err, err
    assert done.returncode == 1
