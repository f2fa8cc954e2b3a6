"""A retuning policy in the acquisition loop, and the cable-length command on NI hardware.

:class:`ControlledSource` wraps any :class:`~pipeline.acquire.base.RunSource` (the NI task or
the virtual stand): each chunk it reads is handed, as it arrives, to the policy
(:mod:`pipeline.adaptive.policies`, the same objects the simulation steps), and the policy's
length command goes to an output. :class:`DaqmxLengthOutput` is that output on an NI
analog-output channel (an NI-9263 module of the chassis: volts = offset_v + volts_per_m x
length, within the channel's and the actuator's limits), written on demand once per read.

Stopping never moves the cable: on close, on Ctrl-C or SIGTERM (whatever exception ends the
loop) and on a driver error during a read, the output is written the last commanded length
once more and its task is closed without resetting the module, whose output then keeps that
value (the actuator holds). Only ``nidaqmx`` classes are used, and only inside functions, as
in :mod:`pipeline.acquire.daqmx`.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from pipeline.acquire.base import Chunk, RunSource
from pipeline.adaptive.policies import Command, Context, Policy
from pipeline.errors import ConfigError, HardwareError


@dataclass(frozen=True)
class ActuatorOutputSettings:
    """The analog output that commands the cable length (SI units and volts)."""

    physical_channel: str
    volts_per_m: float
    offset_v: float = 0.0
    min_length_m: float = 0.005
    max_length_m: float = 0.08
    min_v: float = -10.0
    max_v: float = 10.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.volts_per_m) and self.volts_per_m != 0):
            raise ConfigError(f"volts_per_m = {self.volts_per_m!r} must be a non-zero number")
        if not self.max_length_m > self.min_length_m > 0:
            raise ConfigError("the actuator's length range needs 0 < min_length_m < max_length_m")
        for length in (self.min_length_m, self.max_length_m):
            volts = self.volts(length)
            if not self.min_v <= volts <= self.max_v:
                raise ConfigError(
                    f"length {length!r} m maps to {volts:.3f} V, outside the output's "
                    f"[{self.min_v}, {self.max_v}] V; change volts_per_m or offset_v"
                )

    def clip(self, length_m: float) -> float:
        return float(min(max(length_m, self.min_length_m), self.max_length_m))

    def volts(self, length_m: float) -> float:
        return self.offset_v + self.volts_per_m * length_m


class LengthOutput(Protocol):
    """Where a length command goes: an analog output, or the virtual stand's cable."""

    def open(self, length_m: float) -> None: ...
    def write(self, length_m: float) -> None: ...
    def hold(self) -> None: ...


class DaqmxLengthOutput:
    """The length command as a voltage on one NI analog-output channel, written on demand."""

    def __init__(self, settings: ActuatorOutputSettings) -> None:
        self.settings = settings
        self.task: Any = None
        self.last_length_m: float | None = None
        self.writes = 0

    def open(self, length_m: float) -> None:
        """Create the task and write the first command."""
        import nidaqmx

        s = self.settings
        try:
            self.task = nidaqmx.Task()
            self.task.ao_channels.add_ao_voltage_chan(
                s.physical_channel, min_val=s.min_v, max_val=s.max_v
            )
        except Exception as exc:
            self._abandon()
            raise HardwareError(
                f"actuator output {s.physical_channel}: could not be set up ({exc})"
            ) from exc
        self.write(length_m)

    def write(self, length_m: float) -> None:
        """Command ``length_m`` (clipped to the actuator's range); NaN keeps the last one."""
        if not math.isfinite(length_m):
            return
        length = self.settings.clip(length_m)
        try:
            self.task.write(self.settings.volts(length))
        except Exception as exc:
            raise HardwareError(
                f"actuator output {self.settings.physical_channel}: write failed ({exc}); the "
                "cable holds its last length"
            ) from exc
        self.last_length_m = length
        self.writes += 1

    def hold(self) -> None:
        """Write the last commanded length again, then close the task (the output keeps it)."""
        if self.task is None:
            return
        # a dead driver cannot be told more; the module keeps its last value either way
        with contextlib.suppress(Exception):
            if self.last_length_m is not None:
                self.task.write(self.settings.volts(self.last_length_m))
        self._abandon()

    def _abandon(self) -> None:
        task, self.task = self.task, None
        if task is not None:
            with contextlib.suppress(Exception):  # best effort once the driver has failed
                task.close()


@dataclass
class ControlledSource:
    """A run source with a policy in the loop (see the module docstring).

    ``frame_index``: the row of the frame accelerometer in the chunks' data. ``commands``
    records (sample index, commanded length in m, identified frequency in Hz) per read.
    """

    source: RunSource
    policy: Policy
    output: LengthOutput
    context: Context
    frame_index: int
    commands: list[tuple[int, float, float]] = field(default_factory=list)
    info: dict[str, Any] = field(default_factory=dict)  # more for the raw file's ``source``

    def __post_init__(self) -> None:
        self.kind = self.source.kind
        self.channels = self.source.channels
        self.requested_rate_hz = self.source.requested_rate_hz
        self.actual_rate_hz = self.source.actual_rate_hz
        self.total_samples = self.source.total_samples
        self.warnings = self.source.warnings
        self._samples = 0

    def source_info(self) -> dict[str, Any]:
        return {**self.source.source_info(), "policy": self.policy.describe(), **self.info}

    def start(self) -> str:
        command = self.policy.start(self.context)
        self.output.open(command.length_m)
        self._record(command)
        try:
            return self.source.start()
        except BaseException:
            self.output.hold()
            raise

    def read(self) -> Chunk | None:
        try:
            chunk = self.source.read()
            if chunk is None:
                return None
            n = chunk.samples
            t = (self._samples + np.arange(n)) / self.actual_rate_hz
            self._samples += n
            command = self.policy.step(t, chunk.data[self.frame_index])
            self.output.write(command.length_m)
            self._record(command)
            return chunk
        except BaseException:  # Ctrl-C, SIGTERM, a driver error: hold the cable, then stop
            self.output.hold()
            raise

    def close(self) -> None:
        try:
            self.output.hold()
        finally:
            self.source.close()

    def _record(self, command: Command) -> None:
        self.commands.append((self._samples, command.length_m, command.identified_hz))
