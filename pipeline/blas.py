"""BLAS on one thread unless the environment says otherwise.

aptmd's numerical work is long vectors and 4x4 state-space matrices, where BLAS threads only add
overhead: ``aptmd run`` on eight runs took 20.3 s and 26 s of CPU with them, 18.4 s and 18.4 s
without; processing one 100 s run, 0.54 s and 0.94 s of CPU against 0.62 s and 0.61 s. The
variables must be set before numpy loads its BLAS: the command line calls :func:`one_thread`
before it imports any command, and the benchmarks before they import numpy.
"""

import os

VARIABLES = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def one_thread() -> None:
    """Ask BLAS for one thread, unless a variable already says how many."""
    for name in VARIABLES:
        os.environ.setdefault(name, "1")
