"""Every real recording in shared/real-data ingested end to end and read back with plain pandas.

Expected values are the first samples as printed in each file (or read by npTDMS directly),
times the exact unit factor: an oracle independent of aptmd's readers.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from conftest import STAND_TOML, write_campaign
from nptdms import TdmsFile

from pipeline.config import load_campaign
from pipeline.errors import DataError
from pipeline.layout import Layout
from pipeline.stages.ingest import ingest_file, sha256_file

G0 = 9.80665
LBF_N = 4.4482216152605

CAMPAIGN = (
    """\
[campaign]
id = "foreign"

"""
    + STAND_TOML
    + """
[acquisition]
sample_rate_hz = 12800
duration_s = 100

[[acquisition.channels]]
name = "table"
role = "table"

[[acquisition.channels]]
name = "frame"
role = "frame"
sensitivity_mv_per_g = 100.0

[[acquisition.channels]]
name = "aux"
role = "other"

[[runs]]
id = "r"
source = "../recordings/r.tdms"
"""
)

# file: (columns, units, rate_hz, {channel: (first value in file units, factor, SI unit)},
#        samples, actual rate or None for irregular)
CASES = {
    "lvm/artslab_ds4_beam_NI9234_test3_ds32.lvm": (
        {"frame": "Acceleration", "aux": "Force"}, {}, None,
        {"frame": (0.024686, G0, "m/s^2"), "aux": (-6.304951, LBF_N, "N")}, 31521, 1600.0,
    ),
    "lvm/artslab_ds4_beam_NI9234_test3_ds256.lvm": (
        {"frame": "Acceleration"}, {}, None, {"frame": (0.024686, G0, "m/s^2")}, 3941, 200.0,
    ),
    "lvm/artslab_ds7_shaker_amp8_shock0_vib0.5.lvm": (
        {"table": "accelerometer_base", "frame": "accelerometer_board"},
        {"table": "g", "frame": "g"}, None,
        {"table": (0.350445, G0, "m/s^2"), "frame": (0.232931, G0, "m/s^2")}, 12375, 1652.9,
    ),
    "lvm/artslab_ds7_shaker_amp8_shock1_vib0.0.lvm": (
        {"table": "accelerometer_base", "frame": "accelerometer_board"},
        {"table": "g", "frame": "g"}, None,
        {"table": (0.062345, G0, "m/s^2"), "frame": (-0.001015, G0, "m/s^2")}, 12375, 1652.9,
    ),
    "lvm/artslab_ds7_shaker_amp8_shock1_vib0.5.lvm": (
        {"table": "accelerometer_base", "frame": "accelerometer_board"},
        {"table": "g", "frame": "g"}, None,
        {"table": (-0.099530, G0, "m/s^2"), "frame": (-0.131712, G0, "m/s^2")}, 12375, 1652.9,
    ),
    "lvm/ladisk_long_single_header_multi_ch.lvm": (
        {"table": "m_1", "frame": "m_2"}, {}, None,
        {"table": (0.234571, 1.0, "m/s^2"), "frame": (0.244440, 1.0, "m/s^2")}, 16384,
        1 / 0.000977,
    ),
    "lvm/ladisk_multi_time_column.lvm": (
        {"frame": "Acceleration", "aux": "Voltage"}, {}, None,
        {"frame": (0.532608, G0, "m/s^2"), "aux": (-0.035229, 1.0, "V")}, 3, 51200.0,
    ),
    "lvm/ladisk_short_decimal_comma.lvm": (
        {"frame": "Response (Trigger)", "aux": "Excitation (Trigger)"}, {}, None,
        {"frame": (1.204792, 1.0, "m/s^2"), "aux": (0.914018, 1.0, "N")}, 10, 25600.0,
    ),
    "lvm/ladisk_with_empty_fields.lvm": (
        {"frame": "Dev0/Ai0"}, {"frame": "g"}, None, {"frame": (-0.011923, G0, "m/s^2")}, 7,
        1000.0,
    ),
    "csv/iitgn_tmd_model_with_tmd.csv": (
        {"frame": "With TMD"}, {}, None, {"frame": (0.4079, 1.0, "m/s^2")}, 141, None,
    ),
    "csv/iitgn_tmd_model_without_tmd.csv": (
        {"frame": "Acceleration"}, {"frame": "m/s^2"}, None, {"frame": (0.0903, 1.0, "m/s^2")},
        184, None,
    ),
    "txt/unison_tower_hmd_whitenoise_wn_01.dat": (
        {"aux": "1", "frame": "3"}, {"aux": "V", "frame": "V"}, 100.0,
        {"aux": (-3.359, 1.0, "V"), "frame": (-0.013, 1000 / 100 * G0, "m/s^2")}, 40960, 100.0,
    ),
}  # fmt: skip

TDMS = {
    "tdms/owi_offshore_wt_acc_30Hz_20200409_220000.tdms": (
        {"table": "TP_ACC_LAT19_315deg_X", "frame": "/'acceleration'/'TW_ACC_LAT69_031deg_Y'"},
        G0, 30.0, "2020-04-09T22:00:00.000000Z",
    ),
    "tdms/owi_scb_acc_250Hz_plus_ambient_20220604.tdms": (
        {"table": "SCB_ALM_RS_ACC_HOR004_X_nr1", "frame": "SCB_ALM_RS_ACC_HOR008_Z_nr3"},
        G0, 250.0, None,
    ),
    "tdms/nptdms_raw1_daqmx_raw_scaled.tdms": (
        {"frame": "Second Chan", "aux": "First  Channel"}, None, 50_000.0,
        "2016-12-15T22:35:21.000000Z",
    ),
}  # fmt: skip


@pytest.fixture
def env(tmp_path: Path) -> tuple[object, Layout]:
    return load_campaign(write_campaign(tmp_path, CAMPAIGN, "foreign")), Layout(tmp_path)


@pytest.mark.parametrize("name", sorted(CASES))
def test_real_text_recordings(real_data: Path, env: tuple, name: str) -> None:
    campaign, layout = env
    columns, units, rate, expected, samples, actual = CASES[name]
    src = real_data / name
    result = ingest_file(campaign, layout, "r", src, columns, units, sample_rate_hz=rate)
    df = pd.read_parquet(result.path)
    assert list(df.columns) == ["time_s", *(c for c in ("table", "frame", "aux") if c in columns)]
    assert len(df) == samples and df["time_s"].iloc[0] == 0.0
    schema = pq.read_schema(result.path)
    for channel, (first, factor, unit) in expected.items():
        assert df[channel].iloc[0] == pytest.approx(first * factor, rel=1e-12)
        assert schema.field(channel).metadata[b"unit"] == unit.encode()
    meta = result_meta(result.path)
    if actual is None:
        assert meta["sample_rate_hz"]["actual"] is None
        assert any("irregular sampling" in w for w in meta["warnings"])
    else:
        assert meta["sample_rate_hz"]["actual"] == pytest.approx(actual, rel=1e-3)
    assert meta["source"]["sha256"] == sha256_file(src)
    assert meta["source"]["file"] == str(src.resolve())


@pytest.mark.parametrize("name", sorted(TDMS))
def test_real_tdms_recordings(real_data: Path, env: tuple, name: str) -> None:
    campaign, layout = env
    columns, factor, rate, start = TDMS[name]
    src = real_data / name
    result = ingest_file(campaign, layout, "r", src, columns)
    df = pd.read_parquet(result.path)
    tdms = TdmsFile.read(src)
    by_name = {c.name: c for g in tdms.groups() for c in g.channels()}
    by_path = {c.path: c for c in by_name.values()}
    for channel, address in columns.items():
        reference = (by_path.get(address) or by_name[address])[:].astype(float)
        if factor is None:  # the raw DAQmx file holds volts: frame via 100 mV/g, aux kept in V
            factor_here = 1000 / 100 * G0 if channel == "frame" else 1.0
        else:
            factor_here = factor
        np.testing.assert_allclose(df[channel].to_numpy(), reference * factor_here, rtol=1e-15)
    meta = result_meta(result.path)
    assert meta["sample_rate_hz"]["actual"] == pytest.approx(rate)
    assert meta["start_time"] == start
    assert np.diff(df["time_s"].to_numpy()) == pytest.approx(1 / rate)


def test_real_corrupt_tdms_is_refused_and_nothing_written(real_data: Path, env: tuple) -> None:
    campaign, layout = env
    src = real_data / "tdms" / "owi_faulty_tdms_01_NEGATIVE.tdms"
    with pytest.raises(DataError) as err:
        ingest_file(campaign, layout, "r", src, {"frame": "x"})
    assert str(err.value).startswith(f"{src}: corrupt TDMS file, cannot be read (")
    assert not (layout.root / "raw").exists()


def test_real_empty_lvm_channel_is_refused(real_data: Path, env: tuple) -> None:
    campaign, layout = env
    src = real_data / "lvm" / "ladisk_with_empty_fields.lvm"
    with pytest.raises(DataError, match=r"column 'Untitled' is empty; map another column"):
        ingest_file(campaign, layout, "r", src, {"frame": "Untitled"}, {"frame": "g"})


def test_real_mislabelled_units_need_an_override(real_data: Path, env: tuple) -> None:
    campaign, layout = env
    src = real_data / "lvm" / "artslab_ds7_shaker_amp8_shock0_vib0.5.lvm"
    with pytest.raises(DataError) as err:
        ingest_file(campaign, layout, "r", src, {"frame": "accelerometer_board"})
    message = str(err.value)
    assert "unit 's' (time) cannot be an acceleration on a frame" in message
    # the fix names the campaign key and the command-line option, for this channel, on one line
    assert 'give the run units = { frame = "g" }' in message and "--unit frame=g" in message
    assert "\n" not in message


def result_meta(path: Path) -> dict:
    import json

    return json.loads(pq.read_schema(path).metadata[b"aptmd"])
