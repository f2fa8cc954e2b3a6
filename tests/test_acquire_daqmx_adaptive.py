"""A cable-length sensor and a run with a policy on NI hardware, through the acquire stage,
against autospecs of the real nidaqmx classes: the length channel is a voltage channel scaled
to m, the policy's command goes to the analog output once per read, and every way the run
stops (the end, a driver error, Ctrl-C, SIGTERM) leaves the cable held."""

from __future__ import annotations

import os
import signal
from pathlib import Path
from unittest import mock

import nidaqmx
import numpy as np
import pytest
from conftest import write_campaign
from nidaqmx.constants import Coupling, TerminalConfiguration, VoltageUnits
from nidaqmx.task import Task
from nidaqmx.task.collections import AOChannelCollection
from test_acquire_daqmx import COERCED_HZ, HARDWARE, FakeDriver, _channel, _device

from pipeline.config import load_campaign
from pipeline.errors import ConfigError
from pipeline.layout import Layout
from pipeline.stages.acquire import acquire, open_source
from pipeline.store import read_raw_run

G = 9.80665
SENSITIVITY_V_PER_M, OFFSET_V = 100.0, 0.5
LENGTH_CHANNEL = f"""
[[acquisition.channels]]
name = "length"
role = "length"
physical_channel = "cDAQ1Mod2/ai0"
sensitivity_v_per_m = {SENSITIVITY_V_PER_M}
offset_v = {OFFSET_V}
range_v = 10.0
"""
ACTUATOR = """
[acquisition.actuator]
physical_channel = "cDAQ1Mod3/ao0"
volts_per_m = 100.0
offset_v = -1.0
min_length_m = 0.005
max_length_m = 0.08
"""
ADAPTIVE_RUN = """
[[runs]]
id = "l-adapt"
policy = "peak-picking"
length_m = 0.02
excitation_hz = 5.0
update_s = 0.2
window_s = 0.5
"""
CAMPAIGN = (
    HARDWARE.replace("[acquisition.virtual]", LENGTH_CHANNEL + ACTUATOR + "\n[acquisition.virtual]")
    + ADAPTIVE_RUN
)


class Driver(FakeDriver):
    """The fake driver of test_acquire_daqmx with an NI-9215 voltage module for the length
    sensor, three channels per read (the length row in V) and an analog-output task."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        super().__init__(monkeypatch)
        voltage = _device(
            "cDAQ1Mod2", "NI 9215", serial_num=0xDEF, is_simulated=False,
            ai_physical_chans=[_channel(f"cDAQ1Mod2/ai{i}") for i in range(4)],
            ai_min_rate=0.0, ai_max_single_chan_rate=100000.0,
            ai_max_multi_chan_rate=100000.0, ai_couplings=[Coupling.DC],
            ai_current_int_excit_discrete_vals=[], ai_simultaneous_sampling_supported=True,
            ai_voltage_rngs=[-10.0, 10.0],
        )  # fmt: skip
        nidaqmx.system.System.local.return_value.devices.append(voltage)
        self.task.ai_channels.add_ai_voltage_chan.side_effect = self._add_chan
        self.out = mock.create_autospec(Task, instance=True)  # nidaqmx.Task is patched now
        self.out.ao_channels = mock.create_autospec(AOChannelCollection, instance=True)
        self.task_cls.side_effect = [self.task, self.out]
        self.task_cls.return_value = None
        self.on_read = None  # called with the read index before each read
        self.done = 0  # samples per channel delivered

    def _read(self, data, number_of_samples_per_channel=-1, timeout=10.0):
        assert data.flags.c_contiguous and data.shape == (3, number_of_samples_per_channel)
        if self.on_read is not None:
            self.on_read(self.reads)
        step = self.script[self.reads] if self.reads < len(self.script) else None
        t = (self.done + np.arange(data.shape[1])) / COERCED_HZ
        self.reads += 1
        self.done += data.shape[1]
        if isinstance(step, tuple):
            raise step[0]
        data[0] = 0.04 * np.sin(2 * np.pi * 5.0 * t)  # g
        data[1] = 0.2 * np.sin(2 * np.pi * 5.0 * t)
        data[2] = OFFSET_V + SENSITIVITY_V_PER_M * (0.02 + 0.001 * t)  # V: 2 cm, 1 mm/s
        return number_of_samples_per_channel

    def volts(self) -> list[float]:
        return [c.args[0] for c in self.out.write.call_args_list]


@pytest.fixture
def driver(monkeypatch: pytest.MonkeyPatch) -> Driver:
    return Driver(monkeypatch)


@pytest.fixture
def stand(tmp_path: Path):
    campaign = load_campaign(write_campaign(tmp_path, CAMPAIGN))
    return Layout(tmp_path), campaign


def test_a_length_sensor_is_a_voltage_channel_scaled_to_m(driver: Driver, stand) -> None:
    layout, campaign = stand
    summary = acquire(layout, campaign, run_ids=["l020"])
    assert summary.recorded[0].status == "complete"
    driver.task.ai_channels.add_ai_voltage_chan.assert_called_once_with(
        "cDAQ1Mod2/ai0", name_to_assign_to_channel="length",
        terminal_config=TerminalConfiguration.DEFAULT, min_val=-10.0, max_val=10.0,
        units=VoltageUnits.VOLTS,
    )  # fmt: skip
    assert driver.task.ai_channels.add_ai_accel_chan.call_count == 2
    raw = read_raw_run(layout.raw_run("demo", "l020"))
    t = raw.time_s
    np.testing.assert_allclose(raw.channels["length"], 0.02 + 0.001 * t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(raw.channels["frame"], 0.2 * G * np.sin(2 * np.pi * 5 * t))
    assert (
        raw.channel_meta["length"]["unit"] == "m" and raw.channel_meta["length"]["role"] == "length"
    )
    assert raw.channel_meta["length"]["sensitivity_v_per_m"] == SENSITIVITY_V_PER_M
    assert "sensitivity_mv_per_g" not in raw.channel_meta["length"]
    driver.out.write.assert_not_called()  # no policy: the actuator output is never opened


def test_a_policy_run_writes_the_command_once_per_read_and_holds(driver: Driver, stand) -> None:
    layout, campaign = stand
    summary = acquire(layout, campaign, run_ids=["l-adapt"])
    result = summary.recorded[0]
    assert result.status == "complete" and result.error is None
    driver.out.ao_channels.add_ao_voltage_chan.assert_called_once_with(
        "cDAQ1Mod3/ao0", min_val=-10.0, max_val=10.0
    )
    volts = driver.volts()
    assert len(volts) == 1 + driver.reads + 1  # the first command, one per read, the hold
    assert volts[0] == pytest.approx(-1.0 + 100.0 * 0.0136, abs=0.01)  # the policy's start
    assert volts[-1] == volts[-2]  # the hold repeats the last command
    # the controller identified the frame's 5 Hz and holds the length tuned to it
    assert -1.0 + 100 * 0.0130 < volts[-1] < -1.0 + 100 * 0.0142
    driver.out.close.assert_called_once_with()
    driver.task.close.assert_called_once_with()
    raw = read_raw_run(layout.raw_run("demo", "l-adapt"))
    assert raw.meta["source"]["policy"]["name"] == "peak-picking"
    assert raw.meta["source"]["actuator"]["output"]["physical_channel"] == "cDAQ1Mod3/ao0"
    assert raw.meta["settings"]["policy"] == "peak-picking"
    assert "length" in raw.channels


def test_a_driver_error_stops_the_run_and_holds_the_cable(driver: Driver, stand) -> None:
    layout, campaign = stand
    driver.script = [None] * 4 + [(nidaqmx.errors.DaqReadError("device gone", -201003, 0), 0)]
    summary = acquire(layout, campaign, run_ids=["l-adapt"])
    result = summary.recorded[0]
    assert result.status == "partial" and "device gone" in str(result.error)
    volts = driver.volts()
    assert len(volts) == 1 + 4 + 1 and volts[-1] == volts[-2]
    driver.out.close.assert_called_once_with()


@pytest.mark.parametrize("how", ["sigterm", "ctrl-c"])
def test_sigterm_and_ctrl_c_hold_the_cable(driver: Driver, stand, how: str) -> None:
    layout, campaign = stand

    def stop(index: int) -> None:
        if index == 3:
            if how == "sigterm":
                os.kill(os.getpid(), signal.SIGTERM)  # the stage's handler: stop at next read
            else:
                raise KeyboardInterrupt

    driver.on_read = stop
    if how == "sigterm":
        summary = acquire(layout, campaign, run_ids=["l-adapt"])
        assert summary.interrupted and summary.recorded[0].status == "partial"
    else:
        with pytest.raises(KeyboardInterrupt):
            acquire(layout, campaign, run_ids=["l-adapt"])
    volts = driver.volts()
    assert volts[-1] == volts[-2]  # held at the last command
    driver.out.close.assert_called_once_with()
    driver.task.close.assert_called_once_with()


def test_a_policy_run_on_hardware_needs_the_actuator_output(tmp_path: Path) -> None:
    text = CAMPAIGN.replace(ACTUATOR, "")
    with pytest.raises(ConfigError, match=r"add an \[acquisition.actuator\] table"):
        load_campaign(write_campaign(tmp_path, text))
    virtual = load_campaign(
        write_campaign(tmp_path, text.replace('backend = "daqmx"', 'backend = "virtual"'))
    )  # --backend daqmx on a virtual campaign: the stage says what is missing
    with pytest.raises(ConfigError, match=r"acquisition\.actuator\.physical_channel is missing"):
        open_source(virtual, virtual.run("l-adapt"), backend="daqmx")
    with pytest.raises(ConfigError, match="imposed on the virtual stand only"):
        load_campaign(write_campaign(tmp_path, CAMPAIGN + "stiffness_change = -0.2\n"))


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("volts_per_m = 100.0\noffset_v = -1.0", "volts_per_m = 500.0\noffset_v = -1.0",
         "acquisition.actuator.volts_per_m = 500.0: length 0.08 m maps to 39.000 V, outside the "
         "output's [-10.0, 10.0] V"),
        ('physical_channel = "cDAQ1Mod3/ao0"\n', "",
         "acquisition.actuator.physical_channel = None: is required for the daqmx backend"),
        ("max_length_m = 0.08", "max_length_m = 0.001",
         "acquisition.actuator.max_length_m = 0.001: must exceed min_length_m = 0.005"),
        ("sensitivity_v_per_m = 100.0", "sensitivity_v_per_m = 0.0",
         "acquisition.channels[2].sensitivity_v_per_m = 0.0: must not be zero"),
        ("sensitivity_v_per_m = 100.0\n", "",
         "acquisition.channels[2].sensitivity_v_per_m = None: is required for the daqmx backend"),
    ],
)  # fmt: skip
def test_bad_actuator_and_length_keys(tmp_path: Path, old: str, new: str, message: str) -> None:
    assert old in CAMPAIGN
    with pytest.raises(ConfigError) as info:
        load_campaign(write_campaign(tmp_path, CAMPAIGN.replace(old, new, 1)))
    assert message in str(info.value)
