"""aptmd: lab data pipeline and reports for adaptive pendulum tuned mass damper experiments."""

from __future__ import annotations

from typing import TYPE_CHECKING

from pipeline.version import __version__

if TYPE_CHECKING:
    from pathlib import Path

    from pipeline.api import CampaignData


def open_campaign(campaign: str | Path, root: str | Path | None = None) -> CampaignData:
    """Open a campaign's data for reading: see :func:`pipeline.api.open_campaign`."""
    from pipeline.api import open_campaign as _open

    return _open(campaign, root)


__all__ = ["__version__", "open_campaign"]
