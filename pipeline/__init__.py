"""aptmd: lab data pipeline and reports for adaptive pendulum tuned mass damper experiments."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("aptmd")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"
