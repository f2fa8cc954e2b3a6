"""The progress bar long commands show on stderr (off when stderr is not a terminal)."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from rich.console import Console
    from rich.progress import Progress

Tick = Callable[[str, int, int], None]


@contextlib.contextmanager
def progress_bar(enabled: bool, console: Console | None = None) -> Iterator[Tick | None]:
    """Yield ``tick(description, done, total)`` driving one Rich bar, or None when disabled.

    Stages take the tick as their ``progress`` callback (what they are at, how far of how much).
    """
    if not enabled:
        yield None
        return
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TaskProgressColumn, TextColumn

    columns = (TextColumn("{task.description}"), BarColumn(), TaskProgressColumn())
    with Progress(*columns, console=console or Console(stderr=True), transient=True) as bar:
        task = bar.add_task("", total=None)

        def tick(description: str, done: int, total: int) -> None:
            bar.update(task, description=description, completed=done, total=total)

        yield tick


class StepsBar:
    """The bar of ``aptmd run``: its steps ended (done or skipped) of all, over every campaign
    and worker, with the time elapsed; the step lines print above it."""

    def __init__(self, bar: Progress) -> None:
        self._bar = bar
        self._task = bar.add_task("planning", total=None)

    def planned(self, steps: int) -> None:
        """The run has ``steps`` steps."""
        self._bar.update(self._task, description="running", total=steps, completed=0)

    def step_ended(self) -> None:
        self._bar.advance(self._task)


@contextlib.contextmanager
def steps_bar(enabled: bool, console: Console | None = None) -> Iterator[StepsBar | None]:
    """Yield a ``StepsBar`` on stderr, or None when disabled. While it shows, what the command
    prints to stdout goes above it if stdout is the same terminal (and straight on if not)."""
    if not enabled:
        yield None
        return
    import sys

    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
    )

    columns = (
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("steps"),
        TimeElapsedColumn(),
    )
    console = console or Console(stderr=True)
    with Progress(
        *columns, console=console, transient=True, redirect_stdout=sys.stdout.isatty()
    ) as bar:
        yield StepsBar(bar)
