"""aptmd's command line: ``aptmd [--root DIR] [-v|-q] COMMAND``."""

# One module per command, imported in pipeline order so that --help lists them that way.
from pipeline.cli import acquire, devices, fit, ingest, inspect, process, report, run, version  # noqa: F401
from pipeline.cli import simulate, tune  # noqa: F401
from pipeline.cli.app import app

__all__ = ["app"]
