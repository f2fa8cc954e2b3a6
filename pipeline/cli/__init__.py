"""aptmd's command line: ``aptmd [--root DIR] [-v|-q] COMMAND``.

One module per command; importing it registers the command on ``app``. ``--help`` lists them in
the pipeline's order (``app.COMMAND_ORDER``).
"""

from pipeline.cli import (  # noqa: F401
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
from pipeline.cli.app import app

__all__ = ["app"]
