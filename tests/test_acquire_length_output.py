"""The cable-length command on an NI analog output (autospecs of the real nidaqmx classes) and a
policy in the acquisition loop, holding the cable on every way a run can stop."""

from __future__ import annotations

from unittest import mock

import nidaqmx
import numpy as np
import pytest
from nidaqmx.task.collections import AOChannelCollection

from pipeline.acquire.base import Chunk
from pipeline.acquire.length_output import (
    ActuatorOutputSettings,
    ControlledSource,
    DaqmxLengthOutput,
)
from pipeline.adaptive.policies import Context, PeakPicking
from pipeline.errors import ConfigError, HardwareError
from pipeline.model import StandParameters

STAND = StandParameters(0.7, 0.1, 690.8723, 1.759292, 3.543558e-4)
SETTINGS = ActuatorOutputSettings("cDAQ1Mod3/ao0", volts_per_m=100.0, offset_v=-1.0)
FS = 1000.0


@pytest.fixture
def task(monkeypatch: pytest.MonkeyPatch) -> mock.NonCallableMagicMock:
    task = mock.create_autospec(nidaqmx.Task, instance=True)
    task.ao_channels = mock.create_autospec(AOChannelCollection, instance=True)
    monkeypatch.setattr(nidaqmx, "Task", mock.create_autospec(nidaqmx.Task, return_value=task))
    return task


def _volts(task: mock.NonCallableMagicMock) -> list[float]:
    return [c.args[0] for c in task.write.call_args_list]


def test_lengths_become_volts_within_the_range(task: mock.NonCallableMagicMock) -> None:
    out = DaqmxLengthOutput(SETTINGS)
    out.open(0.02)
    task.ao_channels.add_ao_voltage_chan.assert_called_once_with(
        "cDAQ1Mod3/ao0", min_val=-10.0, max_val=10.0
    )
    out.write(0.5)  # beyond the range: clipped to 8 cm
    out.write(float("nan"))  # no command: nothing written
    assert _volts(task) == pytest.approx([-1.0 + 2.0, -1.0 + 8.0])
    out.hold()
    assert _volts(task)[-1] == pytest.approx(7.0)  # the last length again
    task.close.assert_called_once_with()
    with pytest.raises(ConfigError, match="outside the output"):
        ActuatorOutputSettings("cDAQ1Mod3/ao0", volts_per_m=500.0)


class Stand:
    """A source delivering a 4.47 Hz frame signal, failing on read ``fail_at`` if given."""

    kind, channels, requested_rate_hz, actual_rate_hz = "virtual", ("table", "frame"), FS, FS
    total_samples, warnings = 12000, []

    def __init__(self, fail_at: int | None = None, error: BaseException | None = None) -> None:
        self.reads, self.fail_at, self.error, self.closed = 0, fail_at, error, False

    def source_info(self) -> dict:
        return {"kind": "virtual"}

    def start(self) -> str:
        return "2026-01-01T00:00:00Z"

    def read(self) -> Chunk | None:
        if self.reads == self.fail_at:
            raise self.error  # type: ignore[misc]
        if self.reads * 100 >= self.total_samples:
            return None
        t = (self.reads * 100 + np.arange(100)) / FS
        self.reads += 1
        return Chunk(np.vstack([0 * t, np.sin(2 * np.pi * 4.47 * t)]))

    def close(self) -> None:
        self.closed = True


def _loop(source: Stand) -> ControlledSource:
    return ControlledSource(
        source, PeakPicking(update_s=1.0, window_s=4.0), DaqmxLengthOutput(SETTINGS),
        Context(FS, STAND, 0.005, 0.08), frame_index=1,
    )  # fmt: skip


def test_the_policy_retunes_the_output_each_read(task: mock.NonCallableMagicMock) -> None:
    loop = _loop(Stand())
    loop.start()
    while loop.read() is not None:
        pass
    loop.close()
    volts = _volts(task)
    assert len(volts) == 1 + 120 + 1  # the first command, one per read, the hold
    final_m = (volts[-1] + 1.0) / 100.0
    assert final_m == pytest.approx(0.0157, abs=3e-4)  # 4.47 Hz: the softened frame's length
    assert loop.commands[-1][2] == pytest.approx(4.47, abs=0.02)
    assert loop.source.closed
    assert loop.source_info()["policy"]["policy"] == "PeakPicking"


@pytest.mark.parametrize(
    "error",
    [KeyboardInterrupt(), SystemExit(143), HardwareError("NI-DAQmx error -200279")],
    ids=["ctrl-c", "sigterm", "driver"],
)
def test_the_cable_holds_on_every_way_a_run_stops(
    task: mock.NonCallableMagicMock, error: BaseException
) -> None:
    loop = _loop(Stand(fail_at=70, error=error))
    loop.start()
    with pytest.raises(type(error)):
        while loop.read() is not None:
            pass
    volts = _volts(task)
    assert volts[-1] == volts[-2]  # the last command written again: the cable holds
    task.close.assert_called_once_with()
    loop.close()  # closing after the hold does not write or close twice
    assert _volts(task) == volts and task.close.call_count == 1


def test_a_failing_write_is_a_hardware_error_and_still_holds(
    task: mock.NonCallableMagicMock,
) -> None:
    task.write.side_effect = [None, nidaqmx.errors.DaqError("device gone", -50405), None]
    loop = _loop(Stand())
    loop.start()
    with pytest.raises(HardwareError, match="write failed"):
        loop.read()
    task.close.assert_called_once_with()
