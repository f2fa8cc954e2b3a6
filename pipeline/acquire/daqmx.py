"""The NI-DAQmx backend: IEPE accelerometers on a cDAQ chassis (NI-9230), through ``nidaqmx``,
and a cable-length sensor (role ``length``: a voltage channel, e.g. on an NI-9215, scaled to m).

This is the only module that imports ``nidaqmx``, and only inside functions, so aptmd works
(and ``aptmd --help`` stays instant) on machines without the NI driver. One task holds an
accelerometer channel per configured channel (sensitivity in mV/g, range in g, internal IEPE
current excitation, then the channel's AC/DC coupling), sampled continuously; it is read about
ten times a second with ``AnalogMultiChannelReader.read_many_sample`` into a preallocated array.
The configuration is checked against what the devices report before the task is made, and the
sample rate the driver actually uses (delta-sigma modules coerce it) is read back and stored.
Facts and traps: ``design/facts.md``.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.acquire.base import Chunk, chunk_samples, utc_now_iso
from pipeline.errors import HardwareError

if TYPE_CHECKING:
    from collections.abc import Sequence

    from pipeline.config import Campaign, Channel, Run

G_M_S2 = 9.80665
DEFAULT_LENGTH_RANGE_V = 10.0  # a length sensor's input range when range_v is not given
BUFFER_S = 10.0  # driver buffer: ten seconds of samples per channel
CATCH_UP_READS = 10  # a read after a stall takes up to ten normal reads' worth at once
NO_DRIVER = (
    "the NI-DAQmx driver is not installed on this machine (nidaqmx: {detail}). Install NI-DAQmx "
    "from ni.com to use the hardware, or record with the simulated stand (--backend virtual), "
    "or ingest existing recordings (aptmd ingest)"
)
FELL_BEHIND = -200279


def _driver() -> Any:
    """The ``nidaqmx`` package with the submodules this backend uses."""
    import nidaqmx
    import nidaqmx.constants
    import nidaqmx.errors
    import nidaqmx.stream_readers
    import nidaqmx.system

    return nidaqmx


def _missing_driver(nidaqmx: Any, exc: Exception) -> HardwareError | None:
    errors = nidaqmx.errors
    if isinstance(exc, errors.DaqNotFoundError | errors.DaqNotSupportedError):
        return HardwareError(NO_DRIVER.format(detail=exc))
    return None


def _hardware_error(nidaqmx: Any, exc: Exception, doing: str) -> HardwareError:
    missing = _missing_driver(nidaqmx, exc)
    if missing is not None:
        return missing
    code = getattr(exc, "error_code", None)
    if code == FELL_BEHIND:
        return HardwareError(
            f"{doing}: the program fell behind the device and the driver overwrote samples "
            f"not yet read (DAQmx error {code}); everything read before that is kept. Close "
            "other programs, record to a faster local disk, or lower the sample rate"
        )
    first_line = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    return HardwareError(f"{doing}: NI-DAQmx error {code}: {first_line}")


@dataclass
class DeviceInfo:
    """What ``aptmd devices`` shows about one device (module or chassis)."""

    name: str
    product_type: str
    serial: str | None = None
    simulated: bool | None = None
    chassis: str | None = None
    slot: int | None = None
    ai_channels: list[str] = field(default_factory=list)
    min_rate_hz: float | None = None
    max_single_rate_hz: float | None = None
    max_multi_rate_hz: float | None = None
    couplings: list[str] = field(default_factory=list)
    iepe_currents_ma: list[float] = field(default_factory=list)
    simultaneous: bool | None = None
    max_input_v: float | None = None


def _prop(device: Any, name: str, default: Any = None) -> Any:
    """A device property, or ``default`` where the device does not support it (a chassis has
    no analog input properties and the driver raises for them)."""
    try:
        return getattr(device, name)
    except Exception:  # the driver raises DaqError subclasses for unsupported properties
        return default


def _describe(device: Any) -> DeviceInfo:
    chassis = _prop(device, "compact_daq_chassis_device")
    serial = _prop(device, "serial_num")
    return DeviceInfo(
        name=device.name,
        product_type=str(_prop(device, "product_type", "?")),
        serial=None if serial in (None, 0) else f"{serial:X}",
        simulated=_prop(device, "is_simulated"),
        chassis=None if chassis is None else chassis.name,
        slot=_prop(device, "compact_daq_slot_num"),
        ai_channels=[p.name for p in _prop(device, "ai_physical_chans", [])],
        min_rate_hz=_prop(device, "ai_min_rate"),
        max_single_rate_hz=_prop(device, "ai_max_single_chan_rate"),
        max_multi_rate_hz=_prop(device, "ai_max_multi_chan_rate"),
        couplings=[c.name.lower() for c in _prop(device, "ai_couplings", [])],
        iepe_currents_ma=[
            v * 1000 for v in _prop(device, "ai_current_int_excit_discrete_vals", [])
        ],
        simultaneous=_prop(device, "ai_simultaneous_sampling_supported"),
        max_input_v=max(
            (abs(v) for v in _prop(device, "ai_voltage_rngs", None) or []), default=None
        ),
    )


def _local_devices(nidaqmx: Any) -> list[Any]:
    try:
        return list(nidaqmx.system.System.local().devices)
    except Exception as exc:
        raise _hardware_error(nidaqmx, exc, "listing NI-DAQmx devices") from None


def list_devices() -> list[DeviceInfo]:
    """Every NI-DAQmx device (chassis and modules) with its analog-input capabilities.

    Raises
    ------
    HardwareError
        Without the NI-DAQmx driver (one message saying what to do instead).
    """
    nidaqmx = _driver()
    return [_describe(device) for device in _local_devices(nidaqmx)]


def check_configuration(
    channels: Sequence[Channel], rate_hz: float, devices: list[DeviceInfo]
) -> list[str]:
    """Every way the campaign's channels and rate disagree with the devices (empty: all fine)."""
    by_name = {d.name: d for d in devices}
    problems: list[str] = []
    per_device: dict[str, int] = {}
    for ch in channels:
        device_name = (ch.physical_channel or "").split("/")[0]
        where = f"acquisition channel {ch.name!r} ({ch.physical_channel})"
        device = by_name.get(device_name)
        if device is None:
            present = ", ".join(sorted(by_name)) or "none"
            problems.append(f"{where}: no device {device_name!r} (devices present: {present})")
            continue
        per_device[device_name] = per_device.get(device_name, 0) + 1
        if device.ai_channels and ch.physical_channel not in device.ai_channels:
            problems.append(
                f"{where}: {device_name} has no such input (it has {', '.join(device.ai_channels)})"
            )
        allowed = device.iepe_currents_ma
        if ch.iepe_current_ma > 0 and not any(
            math.isclose(ch.iepe_current_ma, v, rel_tol=1e-6) for v in allowed
        ):
            choices = ", ".join(f"{v:g}" for v in allowed) or "none (no IEPE excitation)"
            problems.append(
                f"{where}: iepe_current_ma = {ch.iepe_current_ma:g} is not offered by "
                f"{device.product_type}; allowed: {choices} mA"
            )
        problems.extend(_range_problems(where, ch, device))
        if device.couplings and ch.coupling not in device.couplings:
            problems.append(
                f"{where}: coupling = {ch.coupling!r} is not offered by {device.product_type}; "
                f"allowed: {', '.join(device.couplings)}"
            )
    for name, count in per_device.items():
        problems.extend(_rate_problems(by_name[name], count, rate_hz))
    return problems


def _range_problems(where: str, ch: Any, device: DeviceInfo) -> list[str]:
    if device.max_input_v is None or not ch.range_g or not ch.sensitivity_mv_per_g:
        return []
    volts = ch.range_g * ch.sensitivity_mv_per_g / 1000.0
    if volts <= device.max_input_v * (1 + 1e-9):
        return []
    largest_g = device.max_input_v * 1000.0 / ch.sensitivity_mv_per_g
    return [
        f"{where}: range_g = {ch.range_g:g} at {ch.sensitivity_mv_per_g:g} mV/g is "
        f"{volts:g} V, beyond {device.product_type}'s +-{device.max_input_v:g} V input; "
        f"use range_g <= {largest_g:g}"
    ]


def _rate_problems(device: DeviceInfo, n_channels: int, rate_hz: float) -> list[str]:
    problems = []
    simultaneous = device.simultaneous or n_channels == 1
    high = device.max_single_rate_hz if simultaneous else device.max_multi_rate_hz
    if high is not None and rate_hz > high:
        problems.append(
            f"acquisition.sample_rate_hz = {rate_hz:g} exceeds {device.name} "
            f"({device.product_type})'s maximum of {high:g} Hz for {n_channels} channels"
        )
    if device.min_rate_hz is not None and rate_hz < device.min_rate_hz:
        problems.append(
            f"acquisition.sample_rate_hz = {rate_hz:g} is below {device.name} "
            f"({device.product_type})'s minimum of {device.min_rate_hz:g} Hz"
        )
    return problems


def _scaling(channel: Channel) -> tuple[float, float]:
    """(factor, shift) from what the driver reads to SI: g to m/s^2, or V to m of cable."""
    if channel.role == "length":
        assert channel.sensitivity_v_per_m is not None  # a daqmx length channel's key (at load)
        return 1.0 / channel.sensitivity_v_per_m, -channel.offset_v / channel.sensitivity_v_per_m
    return G_M_S2, 0.0


class DaqmxSource:
    """One run recorded from NI-DAQmx hardware, as a :class:`~pipeline.acquire.base.RunSource`.

    The task is created and configured here (so the coerced rate is known before recording),
    started by :meth:`start`, read by :meth:`read` and released by :meth:`close`.
    """

    kind = "daqmx"

    def __init__(self, campaign: Campaign, run: Run) -> None:
        self._nidaqmx = nidaqmx = _driver()
        acq = campaign.acquisition
        assert acq.sample_rate_hz is not None  # a campaign that records declares its rate
        self.channels = acq.channels
        self.requested_rate_hz = float(acq.sample_rate_hz)
        self.warnings: list[str] = []
        devices = [_describe(d) for d in _local_devices(nidaqmx)]
        problems = check_configuration(self.channels, self.requested_rate_hz, devices)
        if problems:
            raise HardwareError(
                f"{campaign.path}: the configuration does not fit the hardware:\n  - "
                + "\n  - ".join(problems)
            )
        self._products = {d.name: d.product_type for d in devices}
        self._pending_error: HardwareError | None = None
        try:
            self.task = nidaqmx.Task(f"aptmd-{campaign.id}-{run.id}")
        except Exception as exc:
            raise _hardware_error(nidaqmx, exc, "creating the NI-DAQmx task") from None
        try:
            self._configure(campaign.duration_s(run))
        except Exception as exc:
            self.task.close()
            if isinstance(exc, HardwareError):
                raise
            raise _hardware_error(nidaqmx, exc, "configuring the NI-DAQmx task") from None

    def _configure(self, duration_s: float) -> None:
        constants = self._nidaqmx.constants
        for ch in self.channels:
            if ch.role == "length":  # a cable-length sensor: a voltage, scaled to m on read
                volts = float(ch.range_v or DEFAULT_LENGTH_RANGE_V)
                self.task.ai_channels.add_ai_voltage_chan(
                    ch.physical_channel,
                    name_to_assign_to_channel=ch.name,
                    terminal_config=constants.TerminalConfiguration.DEFAULT,
                    min_val=-volts,
                    max_val=volts,
                    units=constants.VoltageUnits.VOLTS,
                )
                continue
            excitation = ch.iepe_current_ma > 0
            assert ch.range_g is not None and ch.sensitivity_mv_per_g is not None  # at load
            chan = self.task.ai_channels.add_ai_accel_chan(
                ch.physical_channel,
                name_to_assign_to_channel=ch.name,
                terminal_config=constants.TerminalConfiguration.DEFAULT,
                min_val=-float(ch.range_g),
                max_val=float(ch.range_g),
                units=constants.AccelUnits.G,
                sensitivity=float(ch.sensitivity_mv_per_g),
                sensitivity_units=constants.AccelSensitivityUnits.MILLIVOLTS_PER_G,
                current_excit_source=(
                    constants.ExcitationSource.INTERNAL
                    if excitation
                    else constants.ExcitationSource.NONE
                ),
                current_excit_val=ch.iepe_current_ma / 1000.0 if excitation else 0.0,
            )
            coupling = constants.Coupling.AC if ch.coupling == "ac" else constants.Coupling.DC
            chan.ai_coupling = coupling
        buffer = max(1, round(self.requested_rate_hz * BUFFER_S))
        self.task.timing.cfg_samp_clk_timing(
            self.requested_rate_hz,
            sample_mode=constants.AcquisitionType.CONTINUOUS,
            samps_per_chan=buffer,
        )
        self.actual_rate_hz = float(self.task.timing.samp_clk_rate)
        if not math.isclose(self.actual_rate_hz, self.requested_rate_hz, rel_tol=1e-9):
            self.warnings.append(
                f"the device runs at {self.actual_rate_hz:g} Hz, not the requested "
                f"{self.requested_rate_hz:g} Hz (the driver coerced the rate); times use "
                f"{self.actual_rate_hz:g} Hz"
            )
        self.total_samples = round(duration_s * self.actual_rate_hz)
        self.chunk = chunk_samples(self.actual_rate_hz)
        # one flat buffer; a read of n samples uses its first channels x n values, C-contiguous
        self._buffer = np.zeros(len(self.channels) * self.chunk * CATCH_UP_READS)
        self._reader = self._nidaqmx.stream_readers.AnalogMultiChannelReader(self.task.in_stream)
        # accelerometers read in g; a length sensor in V: l = (u - offset_v) / sensitivity
        self._scale, self._shift = (
            np.array(v)[:, None] for v in zip(*map(_scaling, self.channels), strict=True)
        )
        self._index = {ch.name: i for i, ch in enumerate(self.channels)}
        self._index.update(
            {ch.physical_channel: i for i, ch in enumerate(self.channels) if ch.physical_channel}
        )
        self._done = 0

    def source_info(self) -> dict[str, Any]:
        return {
            "kind": "daqmx",
            "devices": dict(sorted(self._products.items())),
            "physical_channels": {ch.name: ch.physical_channel for ch in self.channels},
            "driver": "nidaqmx",
        }

    def start(self) -> str:
        try:
            self.task.start()
        except Exception as exc:
            raise _hardware_error(self._nidaqmx, exc, "starting the acquisition") from None
        return utc_now_iso()

    def read(self) -> Chunk | None:
        if self._pending_error is not None:
            raise self._pending_error
        if self._done >= self.total_samples:
            return None
        n = min(self._read_size(), self.total_samples - self._done)
        buffer = self._buffer[: len(self.channels) * n].reshape(len(self.channels), n)
        timeout_s = max(10.0, 5.0 * n / self.actual_rate_hz)
        try:
            got = self._reader.read_many_sample(
                buffer, number_of_samples_per_channel=n, timeout=timeout_s
            )
        except Exception as exc:
            error = _hardware_error(self._nidaqmx, exc, f"reading sample {self._done}")
            salvaged = int(getattr(exc, "samps_per_chan_read", 0) or 0)
            if salvaged <= 0:
                raise error from None
            self._pending_error, got = error, min(salvaged, n)
        self._done += got
        return Chunk(buffer[:, :got] * self._scale + self._shift, self._overloaded())

    def _read_size(self) -> int:
        """A tenth of a second, or more when the program fell behind (a slow disk, a busy
        machine): the backlog is then read, and journalled, in one go."""
        try:
            available = int(self.task.in_stream.avail_samp_per_chan)
        except Exception as exc:
            raise _hardware_error(self._nidaqmx, exc, "checking the samples available") from None
        return min(max(self.chunk, available), self.chunk * CATCH_UP_READS)

    def _overloaded(self) -> tuple[int, ...]:
        stream = self.task.in_stream
        try:
            if not stream.overloaded_chans_exist:  # reading it first is required by the driver
                return ()
            names = stream.overloaded_chans
        except Exception as exc:
            raise _hardware_error(self._nidaqmx, exc, "checking for overloads") from None
        return tuple(sorted({self._index[n] for n in names if n in self._index}))

    def close(self) -> None:
        # closing after a driver failure may fail too; nothing is left to save then
        with contextlib.suppress(Exception):
            self.task.close()
