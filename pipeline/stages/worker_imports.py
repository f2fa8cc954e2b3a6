"""Imported once by the fork server of ``aptmd run --jobs`` before it forks the workers: each
worker starts with the libraries every step needs instead of importing them itself (about
2.5 s each).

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

from pipeline.stages import worker

if hasattr(signal, "SIGINT"):
    # Ctrl-C reaches every process of the terminal's group: the run stops its pool itself.
    # multiprocessing protects its fork server from Ctrl-C only once this preload is done, so
    # a Ctrl-C in these seconds printed a KeyboardInterrupt traceback from the server's
    # imports. Each worker installs its own handler (worker.init).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
worker.watch_parent(lambda: os._exit(1))  # first: the aptmd that started this server may die
# while the libraries below are imported (a few seconds), and the server must end with it

LIBRARIES = (
    "pandas",
    "pyarrow.parquet",
    "scipy.integrate",
    "scipy.linalg",
    "scipy.signal",
    "matplotlib.figure",
    "matplotlib.backends.backend_svg",
    "jinja2",
    "weasyprint",
    "pipeline.stages.process",
    "pipeline.stages.simulate",
    "pipeline.stages.report",
    "pipeline.report.figure_files",
)


def preload(names: tuple[str, ...] = LIBRARIES) -> list[str]:
    """Import ``names``; return those that failed (their steps will say why)."""
    failed = []
    for name in names:
        try:
            with redirect_stdout(io.StringIO()):  # WeasyPrint prints a banner when it fails
                importlib.import_module(name)
        except Exception:  # a missing library or system library: reported by its step
            failed.append(name)
    return failed


preload()
# The imported objects live as long as the workers: frozen, the workers' cycle collections skip
# them and so do not write to (and copy) the pages they share with this server.
gc.collect()
gc.freeze()
