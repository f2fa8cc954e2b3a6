"""Where the spectra end: 1 kHz by default, ``[processing] spectrum_max_hz`` when given, at most
each run's Nyquist frequency; PSD peaks found beside a spectrum that rises to its edge."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import write_campaign

from pipeline.config import load_campaign
from pipeline.layout import Layout
from pipeline.signal.spectra import spectral_peaks
from pipeline.stages.ingest import ingest_campaign
from pipeline.stages.process import process_campaign

FOREIGN = """
[campaign]
id = "beam"
{processing}
[[runs]]
id = "shaken"
source = "shaken.csv"
time_column = "t"
columns = {{ frame = "a" }}
units = {{ frame = "m/s^2" }}
"""


def _frame_row(tmp_path: Path, processing: str = "") -> pd.Series:
    """A 20 s record at 1600 Hz with lines at 40, 120 and 150 Hz (the largest two above
    100 Hz, as on the shaker-driven beam of the real recordings)."""
    t = np.arange(32000) / 1600.0
    rng = np.random.default_rng(1)
    a = (0.2 * np.sin(2 * np.pi * 40 * t) + np.sin(2 * np.pi * 120 * t)
         + 0.7 * np.sin(2 * np.pi * 150 * t) + 0.01 * rng.standard_normal(t.size))  # fmt: skip
    pd.DataFrame({"t": t, "a": a}).to_csv(tmp_path / "campaigns" / "shaken.csv", index=False)
    campaign = load_campaign(
        write_campaign(tmp_path, FOREIGN.format(processing=processing), "beam")
    )
    layout = Layout(tmp_path)
    ingest_campaign(campaign, layout)
    metrics = process_campaign(campaign, layout).metrics
    spectra = pd.read_parquet(layout.spectra("beam"))
    row = metrics[metrics["role"] == "frame"].iloc[0].copy()
    row["psd_max_hz"] = spectra[spectra["kind"] == "psd"]["frequency_hz"].max()
    return row


def test_by_default_the_spectra_reach_a_nyquist_frequency_below_1_khz(tmp_path: Path) -> None:
    (tmp_path / "campaigns").mkdir()
    row = _frame_row(tmp_path)
    assert row["psd_max_hz"] == pytest.approx(800.0)
    assert row["psd_peak_1_hz"] == pytest.approx(120.0, abs=0.05)
    assert row["psd_peak_2_hz"] == pytest.approx(150.0, abs=0.05)


def test_spectrum_max_hz_bounds_the_tables_and_the_peaks(tmp_path: Path) -> None:
    (tmp_path / "campaigns").mkdir()
    row = _frame_row(tmp_path, "[processing]\nspectrum_max_hz = 100.0\n")
    assert row["psd_max_hz"] == pytest.approx(100.0)
    assert row["psd_peak_1_hz"] == pytest.approx(40.0, abs=0.05)


def test_a_spectrum_rising_to_its_edge_keeps_its_peaks() -> None:
    """Peaks are weighed against the largest peak, not against the value at the band's edge
    (a line just past the band, or DC leakage, is no peak within it)."""
    f = np.linspace(0.0, 100.0, 1001)
    v = 1e-6 + 1e-3 / (1 + (f - 40) ** 2) + 2e-4 / (1 + (f - 70) ** 2) + np.exp(-((f - 101) ** 2))
    peaks, _ = spectral_peaks(f, v, max_peaks=2)
    np.testing.assert_allclose(peaks, [40.0, 70.0], atol=0.05)


def test_the_band_is_1_khz_by_default_at_most_the_nyquist_frequency(tmp_path: Path) -> None:
    from pipeline.stages.run_data import spectrum_max_hz

    text = FOREIGN.format(processing="")
    campaign = load_campaign(write_campaign(tmp_path, text, "beam"))
    assert spectrum_max_hz(campaign, 51200.0) == 1000.0
    assert spectrum_max_hz(campaign, 1600.0) == 800.0
    given = FOREIGN.format(processing="[processing]\nspectrum_max_hz = 5000.0\n")
    campaign = load_campaign(write_campaign(tmp_path, given, "beam"))
    assert spectrum_max_hz(campaign, 51200.0) == 5000.0
    assert spectrum_max_hz(campaign, 1600.0) == 800.0
