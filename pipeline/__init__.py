"""aptmd: lab data pipeline and reports for adaptive pendulum tuned mass damper experiments."""

from pipeline.api import open_campaign
from pipeline.version import __version__

__all__ = ["__version__", "open_campaign"]
