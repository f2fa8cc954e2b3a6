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
