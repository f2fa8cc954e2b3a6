"""NI TDMS files through npTDMS: groups, channels, waveform properties, DAQmx raw data.

Channels are addressed ``/'group'/'channel'`` (npTDMS's path); the bare channel name is an
alias when it is unique. Data comes back scaled (DAQmx raw-data files included). The time base
is ``wf_increment``; ``wf_start_time`` + ``wf_start_offset`` give the start. ``wf_samples`` is
not trusted (DAQmx writes 1, other writers the size of one write): the data is, and a
disagreement is reported. A file cut off mid-segment is read up to the cut and marked partial.

The file is opened, not read: its metadata is read at once, its samples as they are used
(:class:`~pipeline.formats.base.SampleSource`), so an hour-long recording never has to fit in
memory. The first sample of each channel is read at once (and the last, when the file is cut
off), which meets what npTDMS says about the data's scaling and a cut-off last segment while it
can still be reported.
"""

from __future__ import annotations

import contextlib
import logging
import re
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pipeline.errors import DataError
from pipeline.formats.base import Recording, SampleSource, SourceChannel

if TYPE_CHECKING:
    from nptdms import TdmsChannel, TdmsFile

MAGIC = b"TDSm"
SCALE_TYPE = re.compile(r"NI_Scale\[\d+\]_Scale_Type")
SCALINGS = frozenset(["Polynomial", "Linear", "RTD", "Strain", "Table", "Thermistor",
                      "Thermocouple", "Add", "Subtract", "AdvancedAPI"])  # fmt: skip
"""The scale types npTDMS applies (``nptdms.scaling``); it leaves any other unapplied."""
MAX_START_OFFSET_S = 1e9
"""About 30 years: a waveform's start offset beyond it (or NaN) gives no start time."""


class _Capture(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.messages.append(record.getMessage())


@contextlib.contextmanager
def _captured_nptdms_log() -> Iterator[list[str]]:
    """Collect npTDMS's log warnings (it prints them to stderr itself) as problems."""
    from nptdms.log import log_manager

    capture = _Capture()
    level = log_manager.console_handler.level
    log_manager.console_handler.setLevel(logging.CRITICAL + 1)
    loggers = list(log_manager.loggers.values())
    for log in loggers:
        log.addHandler(capture)
    try:
        yield capture.messages
    finally:
        for log in loggers:
            log.removeHandler(capture)
        log_manager.console_handler.setLevel(level)


def _utc_iso(value: object, offset_s: float = 0.0) -> str | None:
    if not isinstance(value, np.datetime64):
        return None
    stamp = value.astype("datetime64[us]") + np.timedelta64(round(offset_s * 1e6), "us")
    return f"{np.datetime_as_string(stamp, unit='us')}Z"


def _plain(value: object) -> object:
    if isinstance(value, np.datetime64):
        return f"{np.datetime_as_string(value.astype('datetime64[us]'), unit='us')}Z"
    if isinstance(value, np.generic):
        return value.item()
    return value if isinstance(value, str | int | float | bool) else str(value)


def _samples(ch: TdmsChannel, path: Path, partial: bool) -> SampleSource:
    """The channel's scaled samples as float64, read on demand (npTDMS's log kept off the
    console: what it says about the data was met when the file was opened)."""

    def read(offset: int, count: int) -> np.ndarray:
        try:
            with _captured_nptdms_log():
                return np.asarray(ch.read_data(offset, count), dtype=np.float64)
        except Exception as exc:  # damaged scaling properties or data chunks
            raise DataError(f"{path}: channel {ch.path} cannot be read ({exc!r})") from None

    data = SampleSource(len(ch), read)
    if data.size:  # the scaling, and a cut-off last segment, met now (see the docstring)
        _ = data[0], data[-1] if partial else None
    return data


def _channel(
    ch: TdmsChannel, group: str, problems: list[str], path: Path, partial: bool
) -> SourceChannel | None:
    props = dict(ch.properties)
    address = ch.path
    if ch.dtype is None or not np.issubdtype(np.dtype(ch.dtype), np.number):
        if ch.dtype is not None:
            problems.append(f"{address}: holds {ch.dtype} values, not numbers; left out")
        return None
    if np.issubdtype(np.dtype(ch.dtype), np.complexfloating):  # float64 would drop the imaginary
        problems.append(f"{address}: holds complex values, not samples of a signal; left out")
        return None
    unknown = [
        str(v) for k, v in props.items() if SCALE_TYPE.fullmatch(k) and str(v) not in SCALINGS
    ]
    if unknown:  # npTDMS would hand out the raw values, with only a log warning
        problems.append(
            f"{address}: its scaling ({', '.join(unknown)}) is not one npTDMS applies, so its "
            "values would be the unscaled raw ones; left out"
        )
        return None
    data = _samples(ch, path, partial)
    increment = props.get("wf_increment")
    rate = None
    if isinstance(increment, int | float | np.number) and float(increment) > 0:
        rate = 1.0 / float(increment)
    declared = props.get("wf_samples")
    if isinstance(declared, int | np.integer) and int(declared) != data.size:
        problems.append(
            f"{address}: wf_samples says {int(declared)} but the file holds {data.size} "
            "samples; the data is trusted"
        )
    offset = props.get("wf_start_offset", 0.0)
    offset = float(offset) if isinstance(offset, int | float | np.number) else 0.0
    start = None
    if abs(offset) <= MAX_START_OFFSET_S:
        start = _utc_iso(props.get("wf_start_time"), offset)
    else:  # NaN too: the start is then not known
        problems.append(
            f"{address}: wf_start_offset = {offset:g} s is not a time offset; the start time "
            "is not known (the samples are kept)"
        )
    unit = props.get("unit_string") or props.get("NI_UnitDescription") or None
    return SourceChannel(
        name=address,
        data=data,
        unit=str(unit).strip() or None if unit is not None else None,
        sample_rate_hz=rate,
        start_time=start,
        group=group,
        aliases=(ch.name,),
        properties={k: _plain(v) for k, v in props.items()},
    )


def read_tdms(path: Path, **hints: str | None) -> Recording:
    """Open a TDMS file as a Recording (data in file units, scaled, read on demand: close the
    recording when done)."""
    from nptdms import TdmsFile

    path = Path(path)
    with open(path, "rb") as fh:
        head = fh.read(4)
    if not head:
        raise DataError(f"{path}: the file is empty")
    if head == b"TDSh":
        raise DataError(f"{path}: a TDMS index file; give the .tdms data file beside it")
    if head != MAGIC:
        raise DataError(f"{path}: not a TDMS file (it does not start with {MAGIC!r})")
    fh = open(path, "rb")  # closed with the recording (npTDMS leaves it open on errors)
    try:
        with _captured_nptdms_log() as log:
            try:
                tdms = TdmsFile.open(fh)
            except Exception as exc:  # npTDMS raises ValueError, KeyError, struct.error...
                raise DataError(f"{path}: corrupt TDMS file, cannot be read ({exc})") from None
            rec = _recording(tdms, path, log)
    except BaseException:
        fh.close()
        raise
    rec.closers.append(fh.close)
    return rec


def _recording(tdms: TdmsFile, path: Path, log: list[str]) -> Recording:
    problems: list[str] = []
    channels = []
    status = tdms.file_status
    partial = bool(status.incomplete_final_segment)
    for group in tdms.groups():
        for ch in group.channels():
            try:
                source = _channel(ch, group.name, problems, path, partial)
            except DataError:
                raise
            except Exception as exc:  # damaged scaling properties or data chunks
                raise DataError(f"{path}: channel {ch.path} cannot be read ({exc!r})") from None
            if source is not None:
                channels.append(source)
    if partial:
        problems.append("the file ends inside a segment (truncated): read up to the cut")
    for address, seg in sorted((status.channel_statuses or {}).items()):
        problems.append(
            f"{address}: last segment holds {seg.read_length} of {seg.expected_length} samples"
        )
    problems.extend(f"npTDMS: {m}" for m in dict.fromkeys(log))
    _unique_aliases(channels)
    if not channels:
        left = "; ".join(p for p in problems if p.endswith("left out"))
        raise DataError(
            f"{path}: the TDMS file holds no numeric channel" + (f" ({left})" if left else "")
        )
    starts = [c.start_time for c in channels if c.start_time]
    file_props = {k: _plain(v) for k, v in tdms.properties.items()}
    return Recording(
        path=path,
        format="tdms",
        channels=channels,
        start_time=min(starts) if starts else None,
        problems=problems,
        partial=partial,
        properties=file_props,
    )


def _unique_aliases(channels: list[SourceChannel]) -> None:
    names = [c.aliases[0] for c in channels if c.aliases]
    for c in channels:
        if c.aliases and names.count(c.aliases[0]) > 1:
            c.aliases = ()
