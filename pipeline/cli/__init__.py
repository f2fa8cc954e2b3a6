"""aptmd's command line: ``aptmd [--root DIR] [-v|-q] COMMAND``.

One module per command; importing it registers the command on ``app``. ``--help`` lists them in
the pipeline's order (``app.COMMAND_ORDER``).

BLAS runs on one thread unless the environment says otherwise (:mod:`pipeline.blas`), set here
before any command module imports numpy.
"""

import gc
import os
import signal
import sys
import threading


def _interrupted_while_starting(signum: int, frame: object) -> None:
    """Ctrl-C while the command modules are imported and the command line is parsed (seconds
    on a loaded machine): one line, not a traceback of an import; nothing has been done yet.
    The command's own handling takes over when it starts (``app._AptmdGroup.invoke``)."""
    sys.stderr.write("Error: interrupted before the command started; nothing was done\n")
    sys.stderr.flush()
    os._exit(130)


_STARTING = (
    threading.current_thread() is threading.main_thread()
    and signal.getsignal(signal.SIGINT) is signal.default_int_handler
)  # not when a program that imports aptmd has its own handler
if _STARTING:
    signal.signal(signal.SIGINT, _interrupted_while_starting)

from pipeline.blas import one_thread  # noqa: E402

one_thread()

from pipeline.cli import (  # noqa: E402, F401
    acquire,
    devices,
    fit,
    ingest,
    inspect,
    process,
    report,
    run,
    simulate,
    tune,
    version,
)
from pipeline.cli.app import app  # noqa: E402

if _STARTING:
    signal.signal(signal.SIGINT, signal.default_int_handler)

__all__ = ["app", "main"]


def _printable_anywhere() -> None:
    """On a terminal whose encoding lacks a character aptmd prints (m/s², a label's emoji:
    ``LC_ALL=C`` with Python's UTF-8 mode off gives ASCII), print an escape for it instead of
    failing the command with a UnicodeEncodeError after its work is done."""
    for stream in (sys.stdout, sys.stderr):
        reconfigure = getattr(stream, "reconfigure", None)
        encoding = (getattr(stream, "encoding", None) or "").lower().replace("-", "")
        if reconfigure is not None and encoding != "utf8":
            reconfigure(errors="backslashreplace")


def main() -> None:
    """The ``aptmd`` command (and ``python -m pipeline.cli``): the app, then an exit without
    the cycle collector's passes over what the command leaves (pandas', matplotlib's and
    WeasyPrint's objects, millions after a report). Frozen, they are skipped; the rest of
    Python's teardown (exit handlers, closing files and processes) runs as before. That took
    0.5-1.5 s at the end of a serial ``aptmd run`` of eight runs, and takes 0.1-0.2 s now."""
    if _STARTING:
        signal.signal(signal.SIGINT, _interrupted_while_starting)
    _printable_anywhere()
    try:
        app(prog_name="aptmd")
    finally:
        gc.freeze()
