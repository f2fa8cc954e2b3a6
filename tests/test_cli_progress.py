"""The progress bar of long commands."""

from __future__ import annotations

import io

from rich.console import Console

from pipeline.cli.progress import progress_bar


def test_progress_bar_shows_what_and_how_far_and_can_be_off() -> None:
    with progress_bar(False) as tick:
        assert tick is None
    out = io.StringIO()
    console = Console(file=out, force_terminal=True, width=80)
    with progress_bar(True, console=console) as tick:
        assert tick is not None
        tick("simulating l020", 1, 4)
        tick("simulating l050", 2, 4)
    text = out.getvalue()
    assert "simulating l050" in text
    assert "50%" in text


def test_the_run_bar_counts_the_steps_that_ended_of_all() -> None:
    from pipeline.cli.progress import steps_bar

    with steps_bar(False) as bar:
        assert bar is None
    out = io.StringIO()
    with steps_bar(
        True, console=Console(file=out, force_terminal=True, width=100, color_system=None)
    ) as bar:
        assert bar is not None
        bar.planned(20)
        for _ in range(4):
            bar.step_ended()
    text = out.getvalue()
    assert "running" in text and "4/20 steps" in text


def test_blas_runs_single_threaded_unless_the_environment_says_otherwise() -> None:
    """aptmd's small matrices make BLAS threads pure overhead; a user's own setting wins."""
    import os
    import subprocess
    import sys

    probe = "import os, pipeline.cli; print(os.environ['OPENBLAS_NUM_THREADS'])"
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    out = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True)
    assert out.stdout.strip() == "1", out.stderr
    env["OPENBLAS_NUM_THREADS"] = "4"
    out = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True)
    assert out.stdout.strip() == "4", out.stderr
