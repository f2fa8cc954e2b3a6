"""The NI-DAQmx backend against autospecs of the real nidaqmx classes (a wrong call fails)."""

from __future__ import annotations

from pathlib import Path
from unittest import mock

import nidaqmx
import nidaqmx.errors
import nidaqmx.stream_readers
import nidaqmx.system
import numpy as np
import pytest
from conftest import CAMPAIGN_TOML, write_campaign
from nidaqmx.constants import (
    AccelSensitivityUnits,
    AccelUnits,
    AcquisitionType,
    Coupling,
    ExcitationSource,
    TerminalConfiguration,
)
from nidaqmx.stream_readers import AnalogMultiChannelReader
from nidaqmx.system import Device, System
from nidaqmx.system.physical_channel import PhysicalChannel
from nidaqmx.task import InStream, Timing
from nidaqmx.task.channels import AIChannel
from nidaqmx.task.collections import AIChannelCollection
from typer.testing import CliRunner

from pipeline.acquire.daqmx import DaqmxSource, list_devices
from pipeline.acquire.recorder import record_run
from pipeline.cli import app
from pipeline.config import load_campaign
from pipeline.errors import HardwareError
from pipeline.layout import Layout
from pipeline.store import read_raw_run

G = 9.80665
COERCED_HZ = 12800 / 12  # the NI-9230 runs at 12.8 kHz / n: a 1000 Hz request becomes this

HARDWARE = (
    CAMPAIGN_TOML.replace('backend = "virtual"', 'backend = "daqmx"')
    .replace(
        'name = "table"\nrole = "table"',
        'name = "table"\nrole = "table"\nphysical_channel = "cDAQ1Mod1/ai0"\n'
        "sensitivity_mv_per_g = 100.0\nrange_g = 5.0",
    )
    .replace(
        'name = "frame"\nrole = "frame"',
        'name = "frame"\nrole = "frame"\nphysical_channel = "cDAQ1Mod1/ai1"\n'
        'sensitivity_mv_per_g = 98.5\nrange_g = 10.0\ncoupling = "ac"',
    )
    .replace("duration_s = 4", "duration_s = 1")
)


def _device(name: str, product: str, **props) -> mock.NonCallableMagicMock:
    device = mock.create_autospec(Device, instance=True)
    device.name, device.product_type = name, product
    for key, value in props.items():
        setattr(device, key, value)
    return device


def _channel(name: str) -> mock.NonCallableMagicMock:
    channel = mock.create_autospec(PhysicalChannel, instance=True)
    channel.name = name
    return channel


class FakeDriver:
    """Autospecced Task, reader and System; ``script`` lists per read: a fill value, or an
    exception to raise; ``overloads`` maps a read index to the channel names that clip."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        self.script: list = []
        self.overloads: dict[int, list[str]] = {}
        self.backlog: dict[int, int] = {}  # read index -> samples waiting in the driver buffer
        self.reads = 0
        chassis = _device("cDAQ1", "cDAQ-9174", serial_num=0x1F2E3D, is_simulated=False)
        unsupported = nidaqmx.errors.DaqError("Specified property is not supported", -200197)
        for prop in (
            "ai_physical_chans",
            "ai_couplings",
            "ai_min_rate",
            "ai_max_single_chan_rate",
            "ai_max_multi_chan_rate",
            "ai_current_int_excit_discrete_vals",
            "ai_simultaneous_sampling_supported",
            "ai_voltage_rngs",
            "compact_daq_chassis_device",
            "compact_daq_slot_num",
        ):  # a chassis has no analog inputs: the driver raises for these
            setattr(type(chassis), prop, mock.PropertyMock(side_effect=unsupported))
        self.module = _device(
            "cDAQ1Mod1",
            "NI 9230",
            serial_num=0xABC,
            is_simulated=False,
            compact_daq_chassis_device=chassis,
            compact_daq_slot_num=1,
            ai_physical_chans=[_channel(f"cDAQ1Mod1/ai{i}") for i in range(3)],
            ai_min_rate=1.613,
            ai_max_single_chan_rate=12800.0,
            ai_max_multi_chan_rate=12800.0,
            ai_couplings=[Coupling.AC],
            ai_current_int_excit_discrete_vals=[0.002],
            ai_simultaneous_sampling_supported=True,
            ai_voltage_rngs=[-4.2, 4.2],
        )
        system = mock.create_autospec(System, instance=True)
        system.devices = [chassis, self.module]
        monkeypatch.setattr(nidaqmx.system.System, "local", mock.Mock(return_value=system))

        self.task = mock.create_autospec(nidaqmx.Task, instance=True)
        self.task.ai_channels = mock.create_autospec(AIChannelCollection, instance=True)
        self.chans: list = []
        self.task.ai_channels.add_ai_accel_chan.side_effect = self._add_chan
        self.task.timing = mock.create_autospec(Timing, instance=True)
        self.task.timing.samp_clk_rate = COERCED_HZ
        self.task.in_stream = mock.create_autospec(InStream, instance=True)
        type(self.task.in_stream).overloaded_chans_exist = mock.PropertyMock(
            side_effect=lambda: self.reads - 1 in self.overloads
        )
        type(self.task.in_stream).overloaded_chans = mock.PropertyMock(
            side_effect=lambda: self.overloads[self.reads - 1]
        )
        type(self.task.in_stream).avail_samp_per_chan = mock.PropertyMock(
            side_effect=lambda: self.backlog.get(self.reads, 0)
        )
        self.task_cls = mock.create_autospec(nidaqmx.Task, return_value=self.task)
        monkeypatch.setattr(nidaqmx, "Task", self.task_cls)
        self.reader = mock.create_autospec(AnalogMultiChannelReader, instance=True)
        self.reader.read_many_sample.side_effect = self._read
        self.reader_cls = mock.create_autospec(AnalogMultiChannelReader, return_value=self.reader)
        monkeypatch.setattr(nidaqmx.stream_readers, "AnalogMultiChannelReader", self.reader_cls)

    def _add_chan(self, *args, **kwargs):
        chan = mock.create_autospec(AIChannel, instance=True)
        self.chans.append(chan)
        return chan

    def _read(self, data, number_of_samples_per_channel=-1, timeout=10.0):
        assert data.flags.c_contiguous and data.dtype == np.float64
        assert data.shape == (2, number_of_samples_per_channel)
        step = self.script[self.reads] if self.reads < len(self.script) else float(self.reads)
        self.reads += 1
        if isinstance(step, tuple):  # (exception, samples read before it)
            exc, done = step
            data[:, :done] = -1.0
            raise exc
        data[0], data[1] = step, -step
        return number_of_samples_per_channel


@pytest.fixture
def driver(monkeypatch: pytest.MonkeyPatch) -> FakeDriver:
    return FakeDriver(monkeypatch)


@pytest.fixture
def hardware(tmp_path: Path):
    campaign = load_campaign(write_campaign(tmp_path, HARDWARE))
    return Layout(tmp_path), campaign, campaign.run("l020")


def test_task_is_configured_as_the_campaign_says(driver: FakeDriver, hardware) -> None:
    _, campaign, run = hardware
    source = DaqmxSource(campaign, run)
    driver.task_cls.assert_called_once_with("aptmd-demo-l020")
    common = dict(
        terminal_config=TerminalConfiguration.DEFAULT,
        units=AccelUnits.G,
        sensitivity_units=AccelSensitivityUnits.MILLIVOLTS_PER_G,
        current_excit_source=ExcitationSource.INTERNAL,
        current_excit_val=0.002,
    )
    assert driver.task.ai_channels.add_ai_accel_chan.call_args_list == [
        mock.call(
            "cDAQ1Mod1/ai0",
            name_to_assign_to_channel="table",
            min_val=-5.0,
            max_val=5.0,
            sensitivity=100.0,
            **common,
        ),
        mock.call(
            "cDAQ1Mod1/ai1",
            name_to_assign_to_channel="frame",
            min_val=-10.0,
            max_val=10.0,
            sensitivity=98.5,
            **common,
        ),
    ]
    assert [c.ai_coupling for c in driver.chans] == [Coupling.AC, Coupling.AC]
    driver.task.timing.cfg_samp_clk_timing.assert_called_once_with(
        1000.0, sample_mode=AcquisitionType.CONTINUOUS, samps_per_chan=10000
    )
    driver.reader_cls.assert_called_once_with(driver.task.in_stream)
    assert source.actual_rate_hz == COERCED_HZ and source.total_samples == 1067
    assert source.chunk == 107  # about ten reads a second
    assert "coerced" in source.warnings[0] and "1066.67" in source.warnings[0]


def test_recording_stores_coerced_rate_and_overloads(driver: FakeDriver, hardware) -> None:
    layout, campaign, run = hardware
    driver.overloads = {3: ["frame"], 4: ["frame", "cDAQ1Mod1/ai0"]}
    result = record_run(layout, campaign, run, DaqmxSource(campaign, run))
    assert result.status == "complete" and result.samples == 1067
    driver.task.start.assert_called_once_with()
    driver.task.close.assert_called_once_with()
    raw = read_raw_run(layout.raw_run("demo", "l020"))
    assert raw.meta["sample_rate_hz"] == {"requested": 1000.0, "actual": COERCED_HZ}
    assert raw.meta["source"]["kind"] == "daqmx"
    assert raw.meta["source"]["devices"] == {"cDAQ1": "cDAQ-9174", "cDAQ1Mod1": "NI 9230"}
    np.testing.assert_allclose(np.diff(raw.time_s), 1 / COERCED_HZ, rtol=1e-9)
    np.testing.assert_array_equal(raw.channels["table"][107:214], 1.0 * G)  # g -> m/s^2
    np.testing.assert_array_equal(raw.channels["frame"][107:214], -1.0 * G)
    assert raw.meta["overloads"] == {
        "table": {"chunks": 1, "first_time_s": round(428 / COERCED_HZ, 6)},
        "frame": {"chunks": 2, "first_time_s": round(321 / COERCED_HZ, 6)},
    }
    assert any("coerced" in w for w in raw.meta["warnings"])


def test_falling_behind_mid_run_gives_a_partial_run(driver: FakeDriver, hardware) -> None:
    layout, campaign, run = hardware
    behind = nidaqmx.errors.DaqReadError(
        "The application is not able to keep up with the hardware acquisition.", -200279, 40
    )
    driver.script = [0.0, 1.0, 2.0, (behind, 40)]
    result = record_run(layout, campaign, run, DaqmxSource(campaign, run))
    assert result.status == "partial" and result.samples == 3 * 107 + 40
    assert isinstance(result.error, HardwareError) and "-200279" in str(result.error)
    assert "fell behind" in str(result.error)
    driver.task.close.assert_called_once_with()
    raw = read_raw_run(layout.raw_run("demo", "l020"))
    assert raw.meta["status"] == "partial"
    np.testing.assert_array_equal(raw.channels["table"][-40:], -G)  # the salvaged samples


def test_backlog_is_read_in_one_larger_read(driver: FakeDriver, hardware) -> None:
    layout, campaign, run = hardware
    driver.backlog = {2: 500, 3: 5000}  # a stalled disk let samples pile up
    sizes = []
    result = record_run(
        layout,
        campaign,
        run,
        DaqmxSource(campaign, run),
        on_chunk=lambda chunk, samples: sizes.append(chunk.samples),
    )
    assert sizes == [107, 107, 500, 353] and result.samples == 1067
    table = read_raw_run(layout.raw_run("demo", "l020")).channels["table"]
    np.testing.assert_array_equal(table[214:714], 2.0 * G)
    np.testing.assert_array_equal(table[714:], 3.0 * G)


def test_configuration_mismatches_are_all_explained(driver: FakeDriver, tmp_path: Path) -> None:
    text = (
        HARDWARE.replace("sample_rate_hz = 1000", "sample_rate_hz = 25600")
        .replace('coupling = "ac"', 'coupling = "dc"\niepe_current_ma = 4.0')
        .replace("cDAQ1Mod1/ai0", "cDAQ2Mod1/ai0")
        .replace("range_g = 10.0", "range_g = 50.0")
    )
    campaign = load_campaign(write_campaign(tmp_path, text))
    with pytest.raises(HardwareError) as info:
        DaqmxSource(campaign, campaign.run("l020"))
    message = str(info.value)
    assert "no device 'cDAQ2Mod1' (devices present: cDAQ1, cDAQ1Mod1)" in message
    assert "iepe_current_ma = 4 is not offered by NI 9230; allowed: 2 mA" in message
    assert "coupling = 'dc' is not offered by NI 9230; allowed: ac" in message
    assert (
        "range_g = 50 at 98.5 mV/g is 4.925 V, beyond NI 9230's +-4.2 V input; "
        "use range_g <= 42.6396" in message
    )
    assert "sample_rate_hz = 25600 exceeds cDAQ1Mod1 (NI 9230)'s maximum of 12800 Hz" in message
    driver.task_cls.assert_not_called()


def test_list_devices_reports_capabilities(driver: FakeDriver) -> None:
    chassis, module = list_devices()
    assert (chassis.name, chassis.product_type, chassis.ai_channels) == ("cDAQ1", "cDAQ-9174", [])
    assert module.chassis == "cDAQ1" and module.slot == 1
    assert module.iepe_currents_ma == [2.0] and module.couplings == ["ac"]
    result = CliRunner().invoke(app, ["devices"])
    assert result.exit_code == 0
    assert result.output.splitlines()[1] == (
        "cDAQ1Mod1 (NI 9230) in cDAQ1 slot 1, serial ABC: inputs ai0, ai1, ai2; "
        "rates 1.613-12800 Hz; coupling ac; IEPE 2 mA; simultaneous sampling"
    )


def test_cli_records_from_hardware_with_yes(driver: FakeDriver, hardware) -> None:
    layout, _, _ = hardware
    root = str(layout.root)
    result = CliRunner().invoke(app, ["--root", root, "acquire", "demo", "--run", "ref", "--yes"])
    assert result.exit_code == 0, result.output
    assert "ref: complete, 1,067 samples per channel" in result.output
    prompted = CliRunner().invoke(app, ["--root", root, "acquire", "demo", "--run", "l020"])
    assert prompted.exit_code == 1
    assert "Set the stand for run 'l020'" in prompted.output
    assert "cable length 2 cm" in prompted.output and "pass --yes" in prompted.output


def test_without_the_driver_one_clear_message(hardware) -> None:
    """The real nidaqmx package on a machine without NI-DAQmx."""
    try:
        nidaqmx.system.System.local().devices  # noqa: B018
    except nidaqmx.errors.DaqNotFoundError:
        pass
    else:
        pytest.skip("NI-DAQmx is installed here")
    _, campaign, run = hardware
    with pytest.raises(HardwareError, match="not installed") as info:
        DaqmxSource(campaign, run)
    assert "--backend virtual" in str(info.value) and "aptmd ingest" in str(info.value)
    result = CliRunner().invoke(app, ["devices"])
    assert result.exit_code == 1
    (line,) = result.output.strip().splitlines()
    assert line.startswith("Error: the NI-DAQmx driver is not installed")


@pytest.mark.hardware
def test_one_second_from_real_hardware(tmp_path: Path) -> None:
    """Records from the first IEPE module found; skipped without the driver or a device."""
    try:
        devices = list_devices()
    except HardwareError as exc:
        pytest.skip(f"no NI-DAQmx here: {exc}")
    module = next((d for d in devices if len(d.ai_channels) >= 2 and d.iepe_currents_ma), None)
    if module is None:
        pytest.skip("no IEPE accelerometer module with two inputs is connected")
    rate_hz = min(12800.0, module.max_single_rate_hz or 12800.0)
    text = HARDWARE.replace("cDAQ1Mod1/ai0", module.ai_channels[0]).replace(
        "cDAQ1Mod1/ai1", module.ai_channels[1]
    )
    text = text.replace("sample_rate_hz = 1000", f"sample_rate_hz = {rate_hz}").replace(
        "range_g = 10.0", "range_g = 5.0"
    )
    iepe = f"iepe_current_ma = {module.iepe_currents_ma[0]}"
    for role in ("table", "frame"):
        text = text.replace(f'role = "{role}"', f'role = "{role}"\n{iepe}')
    campaign = load_campaign(write_campaign(tmp_path, text))
    run = campaign.run("ref")
    source = DaqmxSource(campaign, run)
    result = record_run(Layout(tmp_path), campaign, run, source)
    assert result.status == "complete" and result.samples == source.total_samples
    raw = read_raw_run(Layout(tmp_path).raw_run("demo", "ref"))
    assert np.all(np.isfinite(raw.channels["frame"]))
