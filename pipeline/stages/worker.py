"""How a process-pool worker of ``aptmd run --jobs`` takes Ctrl-C and SIGTERM.

Ctrl-C reaches every process of the terminal's group, workers included: a step being run is
interrupted and unwinds, so that its ``atomic_path`` removes its temporary files; an idle worker
waits for the main process to shut the pool down; and an interrupted worker starts none of the
steps the pool had already queued to it. SIGTERM (``systemctl stop``, or the pool ending its
workers after one of them died) and SIGHUP (the terminal closed) unwind the step being run,
then end the worker. A signal that
arrives while a step is unwinding waits until the unwinding is done, so that a clean-up is never
cut short.

A killed ``aptmd run`` (SIGKILL, out of memory) cannot tell its pool to end: the fork server
and each worker watch their parent (:func:`watch_parent`) and end when it is gone, a worker as
on SIGTERM (its step unwinds), instead of waiting forever for work that will never come.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Callable
from typing import Any

from pipeline.atomic import discard_live

TERMINATED = 128 + signal.SIGTERM  # the exit status of a process ended by SIGTERM

_state = {"in_step": False, "unwinding": False, "interrupted": False, "terminated": False}


STOPS = {signal.SIGTERM: "terminated"}
"""The signals that stop aptmd as Ctrl-C does, with what a command says of them: SIGTERM
(systemd stopping the service, a scheduler's time limit) and, where there is one, SIGHUP (the
terminal or the ssh session closed)."""
if hasattr(signal, "SIGHUP"):
    STOPS[signal.SIGHUP] = "hangup (the terminal closed)"


TRACKER_QUIET = "ignore:resource_tracker:UserWarning:multiprocessing.resource_tracker"
"""The warnings filter the resource tracker is started with: when a killed ``aptmd run``
leaves the pool's named semaphores behind, the tracker removes them (its job) and would print
``There appear to be 5 leaked semaphore objects`` on the terminal, long after the run ended,
about a clean-up that succeeded."""

PARENT_POLL_S = 0.5


def init() -> None:
    """The pool's initializer: install the handler for SIGINT and the stop signals, and end
    the worker (as SIGTERM does) when the fork server that forked it is gone."""
    for signum in (signal.SIGINT, *STOPS):
        signal.signal(signum, _on_signal)
    watch_parent(lambda: os.kill(os.getpid(), signal.SIGTERM))


def watch_parent(on_gone: Callable[[], None]) -> None:
    """Call ``on_gone`` (once, from a daemon thread) when this process's parent has died
    (the process was handed to another: its parent id changed, or is already init's)."""
    parent = os.getppid()

    def watch() -> None:
        while os.getppid() == parent != 1:
            time.sleep(PARENT_POLL_S)
        on_gone()

    threading.Thread(target=watch, name="watch parent", daemon=True).start()


def call(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
    """``fn(*args, **kwargs)`` as a step: a signal unwinds it (once), and SIGTERM then ends
    the worker. After Ctrl-C the worker starts no step (the pool has queued some before it is
    shut down)."""
    if _state["interrupted"]:
        raise KeyboardInterrupt
    _state.update(in_step=True, unwinding=False)
    try:
        return fn(*args, **kwargs)
    finally:
        _state["in_step"] = False
        if _state["terminated"]:
            _end()


def _end() -> None:
    """End the worker now, removing the temporary files of writers its step left suspended
    (a writer interrupted between creating its file and entering its clean-up)."""
    discard_live()
    os._exit(TERMINATED)


def _on_signal(signum: int, _frame: Any) -> None:
    _state["terminated" if signum in STOPS else "interrupted"] = True
    if not _state["in_step"]:
        if signum in STOPS:
            _end()
        return  # Ctrl-C: the main process shuts the pool down
    if _state["unwinding"]:  # the step's clean-up runs to its end first
        return
    _state["unwinding"] = True
    if signum == signal.SIGINT:
        raise KeyboardInterrupt
    raise SystemExit(TERMINATED)
