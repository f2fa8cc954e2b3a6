"""Real recordings ingested and processed end to end (skipped when the folder is absent)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import STAND_TOML, write_campaign

from pipeline.config import load_campaign
from pipeline.layout import Layout
from pipeline.stages.ingest import ingest_campaign
from pipeline.stages.process import process_campaign

CAMPAIGN = (
    """\
[campaign]
id = "real"

"""
    + STAND_TOML
    + """
[acquisition]
backend = "virtual"
sample_rate_hz = 1000
duration_s = 10

[[acquisition.channels]]
name = "table"
role = "table"

[[acquisition.channels]]
name = "frame"
role = "frame"
coupling = "dc"

[processing]
outlier_window_s = 0.005
steady_window_s = 3.0

[[runs]]
id = "shaker"
excitation_hz = 5.0
source = "{data}/lvm/artslab_ds7_shaker_amp8_shock0_vib0.5.lvm"
columns = {{ table = "accelerometer_base", frame = "accelerometer_board" }}
units = {{ table = "g", frame = "g" }}

[[runs]]
id = "with-tmd"
source = "{data}/csv/iitgn_tmd_model_with_tmd.csv"
columns = {{ frame = "With TMD (m/s^2)" }}

[[runs]]
id = "daqmx"
excitation_hz = 5.0
source = "{data}/tdms/nptdms_raw1_daqmx_raw_scaled.tdms"
columns = {{ table = "/'Layer Data'/'First  Channel'", frame = "/'Layer Data'/'Second Chan'" }}
units = {{ table = "g", frame = "g" }}

[[runs]]
id = "without-tmd"
source = "{data}/csv/iitgn_tmd_model_without_tmd.csv"
columns = {{ frame = "Acceleration" }}
units = {{ frame = "m/s^2" }}
"""
)


@pytest.fixture(scope="module")
def processed(tmp_path_factory: pytest.TempPathFactory) -> tuple:
    from conftest import REAL_DATA

    if not REAL_DATA.is_dir():
        pytest.skip(f"real recordings not present at {REAL_DATA}")
    root = tmp_path_factory.mktemp("real")
    campaign = load_campaign(write_campaign(root, CAMPAIGN.format(data=REAL_DATA), "real"))
    layout = Layout(root)
    ingest_campaign(campaign, layout)
    result = process_campaign(campaign, layout)
    return result, result.metrics.set_index(["run", "channel"])


def test_shaker_sine_metrics(processed: tuple) -> None:
    _, m = processed
    frame = m.loc[("shaker", "frame")]
    assert frame["excitation_hz_measured"] == pytest.approx(5.0096, abs=2e-3)
    assert frame["transmissibility"] == pytest.approx(0.96, abs=0.05)
    assert abs(frame["transmissibility_phase_deg"]) < 5
    assert frame["steady_fit_amplitude_m_s2"] == pytest.approx(0.445 * 9.80665, rel=0.05)
    assert frame["sample_rate_hz"] == pytest.approx(1652.89, abs=0.01)
    # the board is declared DC-coupled: its offset (mean of the steady window, the last 3 s)
    # is removed and reported
    assert frame["dc_offset_m_s2"] == pytest.approx(-0.131, abs=0.01)
    assert frame["outlier_fraction"] < 0.005  # a clean recording: nothing to replace


def test_irregular_phone_records_are_resampled_and_compared(processed: tuple) -> None:
    result, m = processed
    with_tmd, without = m.loc[("with-tmd", "frame")], m.loc[("without-tmd", "frame")]
    assert with_tmd["sample_rate_hz"] == pytest.approx(19.23, abs=0.05)
    assert with_tmd["peak_m_s2"] < 0.8 * without["peak_m_s2"]
    assert with_tmd["rms_m_s2"] < without["rms_m_s2"]
    assert with_tmd["settling_kind"] == "free decay"
    assert with_tmd["response_kind"] == without["response_kind"] == "free_decay"
    # 6 samples per cycle: a settling time all the same, with its resolution (half a period)
    assert 0 < with_tmd["settling_time_s"] < without["settling_time_s"]
    assert with_tmd["settling_time_resolution_s"] == pytest.approx(0.5 / 3.1, rel=0.1)
    # the same building, the same natural frequency; the damping ratios are close (the decay
    # rates in the two records hardly differ: the damper lowers the peak, not the decay rate)
    assert with_tmd["natural_frequency_hz"] == pytest.approx(3.1, abs=0.15)
    assert without["natural_frequency_hz"] == pytest.approx(3.1, abs=0.15)
    assert with_tmd["damping_ratio_envelope"] == pytest.approx(0.030, abs=0.003)
    assert without["damping_ratio_envelope"] == pytest.approx(0.028, abs=0.003)
    assert without["damping_ratio_logdec"] == pytest.approx(0.028, abs=0.003)
    assert "irregular sampling: resampled" in with_tmd["warnings"]
    assert "taken on the 141 recorded samples" in with_tmd["warnings"]
    assert "steady window" not in with_tmd["warnings"]  # a free decay has no steady state
    assert any(w.startswith("with-tmd: ") for w in result.warnings)


def test_a_very_short_daqmx_record_gives_metrics_and_warnings(processed: tuple) -> None:
    # 0.04 s at 50 kHz (2000 samples): a fifth of one 5 Hz cycle, Welch bins 25 Hz wide
    result, m = processed
    frame = m.loc[("daqmx", "frame")]
    assert frame["sample_rate_hz"] == pytest.approx(50_000)
    # DC-coupled: the peak is the largest excursion from the mean (aptmd inspect on the raw
    # run: 5.4021 to 12.301 m/s^2)
    dc = frame["dc_offset_m_s2"]
    assert frame["peak_m_s2"] == pytest.approx(max(12.301 - dc, dc - 5.4021), rel=1e-4)
    assert np.isnan(frame["steady_amplitude_m_s2"])
    # the spectra end at 1 kHz by default: 25 Hz bins, the PSD peaks above twice the first
    # bin, those of scipy's Welch PSD over the whole record (one 2000-sample segment)
    # (400 Hz, refined within its bin)
    assert frame["psd_peak_1_hz"] == pytest.approx(400.0, abs=25.0)
    assert "the window holds 0.20 cycles of 5 Hz" in frame["warnings"]
    assert any(w.startswith("daqmx: ") for w in result.warnings)
