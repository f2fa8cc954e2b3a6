"""aptmd's command line: ``aptmd [--root DIR] [-v|-q] COMMAND``.

One module per command; importing it registers the command on ``app``. ``--help`` lists them in
the pipeline's order (``app.COMMAND_ORDER``).

BLAS runs on one thread unless the environment says otherwise (:mod:`pipeline.blas`), set here
before any command module imports numpy.
"""

from pipeline.blas import one_thread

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

__all__ = ["app"]
