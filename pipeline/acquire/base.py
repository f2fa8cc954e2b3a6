"""What every acquisition backend hands the recorder: configured sources that yield chunks.

A backend opens one :class:`RunSource` per run (the NI-DAQmx task, or the virtual stand). The
source is configured when it is made (so the coerced sample rate is known before the journal
starts), ``start()`` starts the sampling and returns the UTC start time, and ``read()`` returns
the next :class:`Chunk` (about a tenth of a second of data) until the run's duration is reached,
then None. A driver failure is raised as :class:`~pipeline.errors.HardwareError`.
"""

from __future__ import annotations

import datetime as dt
import os
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

if TYPE_CHECKING:
    from pipeline.config import Channel

READS_PER_S = 10  # hardware reads about ten times a second (design/facts.md)


@dataclass(frozen=True)
class Chunk:
    """One read: ``data`` is channels x samples float64 in m/s^2, in the campaign's channel
    order; ``overloaded`` holds the indices of the channels that clipped during the read."""

    data: np.ndarray
    overloaded: tuple[int, ...] = ()

    @property
    def samples(self) -> int:
        return int(self.data.shape[1])

    @property
    def overload_mask(self) -> int:
        mask = 0
        for index in self.overloaded:
            mask |= 1 << index
        return mask


class RunSource(Protocol):
    """A configured acquisition of one run."""

    kind: str  # "daqmx" | "virtual"
    channels: tuple[Channel, ...]  # the campaign's channels, in data order
    requested_rate_hz: float
    actual_rate_hz: float
    total_samples: int
    warnings: list[str]

    def source_info(self) -> dict[str, Any]:
        """The ``source`` entry of the raw metadata (``kind`` and backend details)."""
        ...

    def start(self) -> str:
        """Start sampling; return the start time (UTC, ISO 8601)."""
        ...

    def read(self) -> Chunk | None:
        """The next chunk, or None once ``total_samples`` have been delivered."""
        ...

    def close(self) -> None: ...


def utc_now_iso() -> str:
    """The current UTC time as ISO 8601 with microseconds and a ``Z``-free ``+00:00`` offset."""
    return dt.datetime.now(dt.UTC).isoformat()


def pinned_or_now_iso() -> str:
    """``SOURCE_DATE_EPOCH`` as UTC ISO 8601 when set (reproducible simulated runs), else now."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH", "").strip()
    if epoch.isdigit():
        return dt.datetime.fromtimestamp(int(epoch), dt.UTC).isoformat()
    return utc_now_iso()


def chunk_samples(rate_hz: float, reads_per_s: float = READS_PER_S) -> int:
    """Samples per channel in one read: about 1 / ``reads_per_s`` of a second, at least 1."""
    return max(1, round(rate_hz / reads_per_s))
