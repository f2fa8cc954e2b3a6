"""aptmd: lab data pipeline and reports for adaptive pendulum tuned mass damper experiments."""

from pipeline.version import __version__


def open_campaign(campaign, root=None):  # type: ignore[no-untyped-def]
    """Open a campaign's data for reading: see :func:`pipeline.api.open_campaign`."""
    from pipeline.api import open_campaign as _open

    return _open(campaign, root)


__all__ = ["__version__", "open_campaign"]
