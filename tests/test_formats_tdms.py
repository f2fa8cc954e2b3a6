"""TDMS reader: files written with npTDMS's writer, and the real recordings."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from nptdms import ChannelObject, GroupObject, RootObject, TdmsFile, TdmsWriter

from pipeline.errors import DataError
from pipeline.formats import read_recording
from pipeline.formats.tdms import read_tdms


def wave_props(rate_hz: float, unit: str = "g", **extra: object) -> dict[str, object]:
    return {
        "wf_increment": 1.0 / rate_hz,
        "wf_start_offset": 0.0,
        "wf_start_time": np.datetime64("2024-05-01T12:00:00.250000"),
        "unit_string": unit,
        **extra,
    }


def write_tdms(path: Path, segments: int = 1, n: int = 500, **props: object) -> Path:
    t = np.arange(segments * n) / 1000.0
    table = np.sin(2 * np.pi * 5 * t)
    frame = 0.5 * np.cos(2 * np.pi * 5 * t)
    with TdmsWriter(path) as writer:
        for k in range(segments):
            part = slice(k * n, (k + 1) * n)
            writer.write_segment(
                [
                    RootObject({"name": "demo"}),
                    GroupObject("Accel"),
                    ChannelObject("Accel", "ai0", table[part], wave_props(1000, **props)),
                    ChannelObject("Accel", "ai1", frame[part], wave_props(1000)),
                ]
            )
    return path


def test_channels_are_addressed_by_group_and_name(tmp_path: Path) -> None:
    with read_tdms(write_tdms(tmp_path / "a.tdms")) as rec:
        assert [c.name for c in rec.channels] == ["/'Accel'/'ai0'", "/'Accel'/'ai1'"]
        ch = rec.channel("/'Accel'/'ai0'")
        assert rec.channel("ai0") is ch  # the bare name is an alias when it is unique
        assert ch.unit == "g"
        assert ch.sample_rate_hz == pytest.approx(1000.0)
        assert ch.group == "Accel"
        assert ch.start_time == "2024-05-01T12:00:00.250000Z"
        np.testing.assert_allclose(ch.data, np.sin(2 * np.pi * 5 * np.arange(500) / 1000.0))
        assert rec.problems == [] and not rec.partial


def test_unknown_column_names_what_the_file_holds(tmp_path: Path) -> None:
    with read_tdms(write_tdms(tmp_path / "a.tdms")) as rec:
        with pytest.raises(DataError, match=r"column 'ai9': no such column; the file holds: "):
            rec.channel("ai9")


def test_start_offset_is_added_to_the_start_time(tmp_path: Path) -> None:
    with read_tdms(write_tdms(tmp_path / "a.tdms", wf_start_offset=1.5)) as rec:
        assert rec.channel("ai0").start_time == "2024-05-01T12:00:01.750000Z"


def test_segments_are_joined(tmp_path: Path) -> None:
    with read_tdms(write_tdms(tmp_path / "a.tdms", segments=4, n=100)) as rec:
        assert rec.channel("ai1").samples == 400


def test_lying_wf_samples_is_reported_and_the_data_trusted(tmp_path: Path) -> None:
    with read_tdms(write_tdms(tmp_path / "a.tdms", wf_samples=7)) as rec:
        assert rec.channel("ai0").samples == 500
        assert rec.problems == [
            "/'Accel'/'ai0': wf_samples says 7 but the file holds 500 samples; the data is trusted"
        ]


def test_truncated_file_reads_up_to_the_cut_and_is_partial(tmp_path: Path) -> None:
    path = write_tdms(tmp_path / "a.tdms", segments=3, n=1000)
    data = path.read_bytes()
    path.write_bytes(data[:-3000])
    with read_tdms(path) as rec:
        assert rec.partial
        assert "the file ends inside a segment (truncated): read up to the cut" in rec.problems
        assert rec.channel("ai0").samples == 3000
        assert 2000 < rec.channel("ai1").samples < 3000
        assert any("ai1'" in p and "of 1000 samples" in p for p in rec.problems)


def test_truncated_file_prints_nothing(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    path = write_tdms(tmp_path / "a.tdms", segments=2, n=1000)
    path.write_bytes(path.read_bytes()[:-100])
    with read_tdms(path) as rec:
        assert any(p.startswith("npTDMS: ") for p in rec.problems)
        captured = capsys.readouterr()
        assert captured.err == "" and captured.out == ""


def test_text_channels_are_left_out(tmp_path: Path) -> None:
    path = tmp_path / "a.tdms"
    with TdmsWriter(path) as writer:
        writer.write_segment(
            [
                ChannelObject("g", "label", np.array(["a", "b"])),
                ChannelObject("g", "x", np.array([1.0, 2.0]), properties=wave_props(10.0)),
            ]
        )
    with read_tdms(path) as rec:
        assert [c.name for c in rec.channels] == ["/'g'/'x'"]
        assert rec.problems == ["/'g'/'label': holds object values, not numbers; left out"]


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"", "the file is empty"),
        (b"TDSh\x00\x00", "a TDMS index file; give the .tdms data file beside it"),
        (b"TDSx\x00\x00", "not a TDMS file (it does not start with b'TDSm')"),
    ],
)
def test_bad_files_are_refused(tmp_path: Path, content: bytes, message: str) -> None:
    path = tmp_path / "bad.tdms"
    path.write_bytes(content)
    with pytest.raises(DataError) as err:
        read_recording(path)
    assert str(err.value) == f"{path}: {message}"


def test_corrupt_tail_is_refused(tmp_path: Path) -> None:
    path = write_tdms(tmp_path / "a.tdms")
    path.write_bytes(path.read_bytes() + b"\x00" * 64)
    with pytest.raises(DataError, match=r"a\.tdms: corrupt TDMS file, cannot be read \("):
        read_tdms(path)


def test_real_daqmx_raw_file_is_scaled(real_data: Path) -> None:
    path = real_data / "tdms" / "nptdms_raw1_daqmx_raw_scaled.tdms"
    with read_recording(path) as rec:
        raw = TdmsFile.read(path)["Layer Data"]["First  Channel"]
        slope = raw.properties["NI_Scale[1]_Linear_Slope"]
        (unscaled,) = raw.read_data(scaled=False).values()  # DAQmx raw data: one raw scaler
        ch = rec.channel("First  Channel")
        np.testing.assert_allclose(ch.data, np.asarray(unscaled, dtype=float) * slope, rtol=1e-12)
        assert ch.unit == "Volts" and ch.samples == 2000
        assert ch.sample_rate_hz == pytest.approx(50_000.0)
        assert any("wf_samples says 1 but the file holds 2000" in p for p in rec.problems)


def test_real_offshore_file(real_data: Path) -> None:
    with read_recording(
        real_data / "tdms" / "owi_offshore_wt_acc_30Hz_20200409_220000.tdms"
    ) as rec:
        assert rec.format == "tdms" and len(rec.channels) == 8
        assert {c.samples for c in rec.channels} == {18000}
        assert {c.unit for c in rec.channels} == {"g"}
        assert rec.channels[0].sample_rate_hz == pytest.approx(30.0)
        assert rec.start_time == "2020-04-09T22:00:00.000000Z"


def test_real_file_with_channels_of_other_rates(real_data: Path) -> None:
    with read_recording(real_data / "tdms" / "owi_scb_acc_250Hz_plus_ambient_20220604.tdms") as rec:
        rates = {c.name: c.sample_rate_hz for c in rec.channels}
        assert rates["/'acceleration'/'SCB_ALM_RS_ACC_HOR004_X_nr1'"] == pytest.approx(250.0)
        assert rates["/'ambient'/'pressure'"] == pytest.approx(1 / 60)
        assert rec.channel("pressure").samples == 1


def test_real_corrupt_file_is_refused(real_data: Path) -> None:
    path = real_data / "tdms" / "owi_faulty_tdms_01_NEGATIVE.tdms"
    with pytest.raises(DataError) as err:
        read_recording(path)
    assert str(err.value).startswith(f"{path}: corrupt TDMS file, cannot be read (")


def test_damaged_scaling_names_the_channel(tmp_path: Path) -> None:
    path = tmp_path / "s.tdms"
    props = {
        "NI_Scaling_Status": "unscaled",
        "NI_Number_Of_Scales": 2,
        "NI_Scale[1]_Scale_Type": "Linear",
        "NI_Scale[1]_Linear_Slope": 2.0,  # the intercept is missing
    }
    with TdmsWriter(path) as writer:
        writer.write_segment([ChannelObject("g", "x", np.arange(4.0), properties=props)])
    with pytest.raises(DataError) as err:
        read_tdms(path)
    assert str(err.value).startswith(f"{path}: channel /'g'/'x' cannot be read (KeyError(")


def test_samples_are_read_on_demand_until_the_recording_is_closed(tmp_path: Path) -> None:
    path = write_tdms(tmp_path / "a.tdms", segments=4, n=100)
    expected = np.sin(2 * np.pi * 5 * np.arange(400) / 1000.0)
    with read_tdms(path) as rec:
        data = rec.channel("ai0").data
        assert data.size == len(data) == 400 and data.dtype == np.float64
        np.testing.assert_allclose(data[150:260], expected[150:260])  # across segments
        assert data[-1] == pytest.approx(expected[-1]) and data[5] == pytest.approx(expected[5])
        np.testing.assert_allclose(data[::3], expected[::3])
        np.testing.assert_allclose(np.asarray(data), expected)
        assert data[390:999].size == 10 and data[400:].size == 0
        with pytest.raises(IndexError):
            data[400]
    with pytest.raises(DataError, match=r"a\.tdms: channel /'Accel'/'ai0' cannot be read \("):
        data[0:10]
