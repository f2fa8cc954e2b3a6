"""The installed aptmd's version (a module of its own: a step that records the version does not
run the package's ``__init__`` and what it imports)."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("aptmd")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"
