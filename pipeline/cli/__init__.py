"""aptmd's command line: ``aptmd [--root DIR] [-v|-q] COMMAND``.

One module per command; importing it registers the command on ``app``. ``--help`` lists them in
the pipeline's order (``app.COMMAND_ORDER``).

BLAS runs single-threaded unless the environment says otherwise: aptmd's numerical work is long
vectors and 4x4 state-space matrices, where BLAS threads only add overhead (``aptmd run`` on
eight runs: 20.3 s and 26 s of CPU with them, 18.4 s and 18.4 s without). The variables must
be set before numpy loads its BLAS, hence here, before any command module is imported.
"""

import os

for _name in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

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
