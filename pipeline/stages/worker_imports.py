"""Imported once by the fork server of ``aptmd run --jobs`` before it forks the workers: each
worker starts with the libraries every step needs instead of importing them itself (about
2.5 s each), and the server imports them while the main process plans and runs the first
steps itself.

A library that fails to import (WeasyPrint without Pango, say) is left out here; the step that
needs it then fails with its own clear error, as it would in a serial run.
"""

from __future__ import annotations

import gc
import importlib
import io
import os
import signal
from contextlib import redirect_stdout

from pipeline.stages.worker import RUN_PID, STOPS

LIBRARIES = (
    "pandas",
    "pyarrow.dataset",
    "pyarrow.parquet",
    "scipy.integrate",
    "scipy.linalg",
    "scipy.ndimage",
    "scipy.optimize",
    "scipy.signal",
    "scipy.stats",
    "matplotlib.figure",
    "matplotlib.backends.backend_svg",
    "jinja2",
    "weasyprint",
    "pipeline.stages.process",
    "pipeline.stages.simulate",
    "pipeline.stages.report",
    "pipeline.report.context",
    "pipeline.report.cache",
)


def preload(names: tuple[str, ...] = LIBRARIES) -> list[str]:
    """Import ``names``; return those that failed (their steps will say why).

    Stops at once when the ``aptmd run`` that started this fork server (``RUN_PID``) has
    ended, so that a run that found nothing to do leaves no process importing libraries after
    it, and quietly on Ctrl-C or a stop signal: no worker has started yet, and the run, which
    works on while this server imports, is stopping too.
    """
    run_pid = int(os.environ.get(RUN_PID, "0")) or os.getppid()
    stops = (signal.SIGINT, *STOPS)
    previous = {signum: signal.signal(signum, _stop) for signum in stops}
    failed = []
    for name in names:
        if os.getppid() != run_pid:
            os._exit(0)
        try:
            with redirect_stdout(io.StringIO()):  # WeasyPrint prints a banner when it fails
                importlib.import_module(name)
        except Exception:  # a missing library or system library: reported by its step
            failed.append(name)
    for signum, handler in previous.items():
        signal.signal(signum, handler)
    return failed


def _stop(signum: int, _frame: object) -> None:
    os._exit(128 + signum)


preload()
# The imported objects live as long as the workers: frozen, the workers' cycle collections skip
# them and so do not write to (and copy) the pages they share with this server.
gc.collect()
gc.freeze()
