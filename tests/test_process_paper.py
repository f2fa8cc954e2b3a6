"""The paper's qualitative findings from the virtual stand, through acquire, simulate, process
and fit (the 5 Hz series of campaigns/paper-5hz.toml, shortened and at a lower rate)."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
from conftest import STAND_TOML, write_campaign

from pipeline.config import load_campaign
from pipeline.layout import Layout
from pipeline.stages.acquire import acquire
from pipeline.stages.fit import fit_campaign
from pipeline.stages.process import process_campaign
from pipeline.stages.simulate import simulate_campaign
from pipeline.store import read_raw_run

SERIES = (
    """\
[campaign]
id = "paper-5hz"

"""
    + STAND_TOML
    + """
[acquisition]
backend = "virtual"
sample_rate_hz = 2560
duration_s = 30

[[acquisition.channels]]
name = "table"
role = "table"

[[acquisition.channels]]
name = "frame"
role = "frame"

[acquisition.virtual]
seed = 1
spikes_per_s = 0.5

[processing]
outlier_window_s = 0.004
steady_window_s = 10.0

[[runs]]
id = "ref"
pendulum = "absent"
excitation_hz = 5.0

[[runs]]
id = "l020"
length_m = 0.02
excitation_hz = 5.0
reference = "ref"

[[runs]]
id = "l050"
length_m = 0.05
excitation_hz = 5.0
reference = "ref"

[[runs]]
id = "l070"
length_m = 0.07
excitation_hz = 5.0
reference = "ref"

[[runs]]
id = "l020-late"
length_m = 0.02
excitation_hz = 5.0
reference = "ref"
activation_s = 12.0
"""
)


@pytest.fixture(scope="module")
def series(tmp_path_factory: pytest.TempPathFactory) -> tuple:
    root = tmp_path_factory.mktemp("paper")
    campaign = load_campaign(write_campaign(root, SERIES, "paper-5hz"))
    layout = Layout(root)
    acquire(layout, campaign)
    simulate_campaign(campaign, layout, parameters="campaign")
    return campaign, layout, process_campaign(campaign, layout)


@pytest.mark.slow
def test_tuned_length_best_detuned_in_between(series: tuple) -> None:
    _, layout, result = series
    frame = result.metrics[result.metrics["role"] == "frame"].set_index("run")
    red = frame["reduction_steady_pct"]
    assert 55 < red["l020"] < 68  # paper: 60-63 % measured; this model set gives about 62 %
    assert 0 < red["l070"] < red["l020"] and 0 < red["l050"] < red["l020"]
    assert frame["peak_m_s2"].idxmax() == "ref"
    assert frame["steady_amplitude_m_s2"]["ref"] == pytest.approx(4.8, rel=0.05)  # paper 4.8
    assert frame["steady_amplitude_m_s2"]["l020"] == pytest.approx(1.85, rel=0.08)  # 1.8-2.0
    assert (frame["excitation_hz_measured"] - 5.0).abs().max() < 0.01
    assert (frame["settling_time_s"] > 0).all()
    # the spikes the virtual stand injects (0.5 per s and channel, 0.5-1.5 g) are flagged, and
    # hardly anything else: flagged samples depart from their replacement by more than 0.4 g,
    # on the table channel as on the frame, but for the noise sample or two per record that
    # exceeds the floor (noise alone reaches it about once in two records)
    m = result.metrics
    assert m["outliers"].between(5, 30).all()
    for run in ("ref", "l020"):
        raw = read_raw_run(layout.raw_run("paper-5hz", run))
        clean = read_raw_run(layout.clean_run("paper-5hz", run))
        for ch in ("table", "frame"):
            flagged = clean.channels[f"{ch}_outlier"]
            jump = np.abs(raw.channels[ch][flagged] - clean.channels[ch][flagged])
            assert np.count_nonzero(jump > 0.4 * 9.81) >= 5
            assert np.count_nonzero(jump < 0.4 * 9.81) <= 2
    # model vs experiment: the matching case predicts the measured amplitude closely
    assert frame["model_error_pct"].max() < 4.0
    intervals = result.errors[result.errors["kind"] == "interval"]
    assert len(intervals) == 5 * 5
    # released at 12 s: settles from there; the same steady state as l020, so a repeat
    assert 0.2 < frame.at["l020-late", "settling_time_s"] < 8.0
    assert frame.at["l020-late", "repeat_error_pct"] < 1.0
    assert frame.at["l020", "repeat_error_pct"] < 1.0


@pytest.mark.slow
def test_fit_recovers_the_virtual_stand(series: tuple) -> None:
    campaign, layout, _ = series
    doc = fit_campaign(campaign, layout)
    stand = doc["stand"]
    assert stand["frame_stiffness_n_per_m"] == pytest.approx(690.8723, rel=0.002)
    assert stand["frame_damping_n_s_per_m"] == pytest.approx(1.759292, rel=0.05)
    assert stand["pendulum_damping_n_m_s"] == pytest.approx(3.543558e-4, rel=0.05)


@pytest.mark.slow
def test_processing_again_gives_identical_files(series: tuple) -> None:
    campaign, layout, _ = series

    def digests() -> dict[str, str]:
        return {
            p.name: hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(layout.processed_dir(campaign.id).rglob("*"))
            if p.is_file() and p.suffix in (".parquet", ".csv") and "sim" not in p.parts
        }

    before = digests()
    process_campaign(campaign, layout)
    assert digests() == before
    assert {"metrics.parquet", "metrics.csv", "errors.parquet", "spectra.parquet"} <= set(before)
