"""The progress bar long commands show on stderr (off when stderr is not a terminal)."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from typing import Any

Tick = Callable[[str, int, int], None]


@contextlib.contextmanager
def progress_bar(enabled: bool, console: Any = None) -> Iterator[Tick | None]:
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
