"""How a process-pool worker of ``aptmd run --jobs`` takes Ctrl-C and SIGTERM.

Ctrl-C reaches every process of the terminal's group, workers included: a step being run is
interrupted and unwinds, so that its ``atomic_path`` removes its temporary files. The pool
terminates its workers with SIGTERM when one of them has died (the out-of-memory killer, or an
idle worker ended by that Ctrl-C); a step being run then unwinds too. A signal that arrives
while a step is already unwinding waits until the unwinding is done (before this, the pool's
SIGTERM could kill a worker in the middle of deleting its temporary file), and a worker told to
terminate exits as soon as its step has unwound. An interrupted worker starts no further step.
"""

from __future__ import annotations

import os
import signal
from collections.abc import Callable
from typing import Any

TERMINATED = 128 + signal.SIGTERM  # the exit status of a process ended by SIGTERM

_state = {"in_step": False, "unwinding": False, "interrupted": False, "terminated": False}


def init() -> None:
    """The pool's initializer: install the handler for SIGINT and SIGTERM."""
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, _on_signal)


def call(fn: Callable[[Any], Any], arg: Any) -> Any:
    """``fn(arg)`` as a step: a signal unwinds it (once), and SIGTERM then ends the worker.
    After Ctrl-C the worker starts no step (the pool has queued some before it is shut down)."""
    if _state["interrupted"]:
        raise KeyboardInterrupt
    _state.update(in_step=True, unwinding=False)
    try:
        return fn(arg)
    finally:
        _state["in_step"] = False
        if _state["terminated"]:
            os._exit(TERMINATED)


def _on_signal(signum: int, _frame: Any) -> None:
    _state["terminated" if signum == signal.SIGTERM else "interrupted"] = True
    if not _state["in_step"]:  # idle: end as the default handlers would
        if signum == signal.SIGTERM:
            os._exit(TERMINATED)
        raise KeyboardInterrupt
    if _state["unwinding"]:  # the step's clean-up runs to its end first
        return
    _state["unwinding"] = True
    if signum == signal.SIGINT:
        raise KeyboardInterrupt
    raise SystemExit(TERMINATED)
