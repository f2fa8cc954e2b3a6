"""The stages' progress callbacks (the CLI's bar drives them; ``aptmd run`` counts steps)."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from pipeline.config import Run

Progress = Callable[[str, int, int], None]
"""progress(description, done, total): what a stage is at, and how far of how much."""

Advance = Callable[[int, int], None]
"""advance(done, total): how far into one run, in samples."""


def run_progress(progress: Progress | None, run: Run, index: int, runs: int) -> Advance | None:
    """The callback of one run of ``runs``: the bar reads "l020 (2 of 4)" and moves with the
    samples done in that run (a long run takes a while)."""
    if progress is None:
        return None
    label = f"{run.id} ({index + 1} of {runs})"
    progress(label, 0, 1)
    return lambda done, total: progress(label, done, total)
