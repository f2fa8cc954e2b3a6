"""aptmd: lab data pipeline and reports for adaptive pendulum tuned mass damper experiments."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("aptmd")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"


def open_campaign(campaign, root=None):  # type: ignore[no-untyped-def]
    """Open a campaign's data for reading: see :func:`pipeline.api.open_campaign`."""
    from pipeline.api import open_campaign as _open

    return _open(campaign, root)


__all__ = ["__version__", "open_campaign"]
