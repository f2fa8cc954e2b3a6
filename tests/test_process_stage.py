"""The process stage on small virtual-like runs written with the store."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import CAMPAIGN_TOML, write_campaign

from pipeline import store
from pipeline.config import load_campaign
from pipeline.errors import StageError
from pipeline.layout import Layout
from pipeline.model import StandParameters, simulate_base
from pipeline.model.frequency import transmissibility
from pipeline.signal import window_samples
from pipeline.signal.cleaning import CleaningSpec, extreme_z
from pipeline.stages import run_source as run_source_module
from pipeline.stages.process import process_campaign

REQUIRED = [
    "run", "channel", "role", "length_m", "excitation_hz", "excitation_hz_measured",
    "peak_m_s2", "steady_peak_m_s2", "steady_amplitude_m_s2", "rms_m_s2", "settling_time_s",
    "outliers", "reference", "reduction_peak_pct", "reduction_steady_pct", "transmissibility",
    "model_error_pct",
]  # fmt: skip
F_TABLE = 5.02


def make_runs(
    root: Path,
    text: str = CAMPAIGN_TOML,
    *,
    spikes: int = 5,
    offsets: dict[str, float] | None = None,
    clip_g: float | None = None,
    sims: bool = False,
    sim_delay: int = 0,
    status: str = "complete",
) -> tuple[object, Layout, dict[str, np.ndarray]]:
    """Raw runs from the model driven by a noisy sine table, with spikes at known samples."""
    campaign = load_campaign(write_campaign(root, text))
    layout = Layout(root)
    fs = campaign.acquisition.sample_rate_hz
    n = round(campaign.acquisition.duration_s * fs)
    t = np.arange(n) / fs
    params = StandParameters(**dataclasses.asdict(campaign.stand))
    spike_at: dict[str, np.ndarray] = {}
    for k, run in enumerate(campaign.runs):
        rng = np.random.default_rng(k)
        table = 0.383 * np.sin(2 * np.pi * F_TABLE * t)
        frame = simulate_base(params, run.length_m, table, fs, pendulum=run.pendulum)
        chans = {
            "table": table + 0.02 * rng.standard_normal(n),
            "frame": frame.frame_accel_m_s2 + 0.02 * rng.standard_normal(n),
        }
        pos = np.sort(rng.choice(np.arange(50, n - 50, 40), spikes, replace=False))
        chans["frame"][pos] += 8.0 * rng.choice([-1.0, 1.0], spikes)
        spike_at[run.id] = pos
        if clip_g is not None:
            chans["frame"] = np.clip(chans["frame"], -clip_g * 9.81, clip_g * 9.81)
        for name, off in (offsets or {}).items():
            chans[name] = chans[name] + off
        meta = store.run_metadata(
            campaign, run, source={"kind": "virtual"}, status=status,
            requested_hz=fs, actual_hz=fs, start_time=None, warnings=[],
        )  # fmt: skip
        cmeta = {c.name: store.channel_metadata(c) for c in campaign.acquisition.channels}
        store.write_run(layout.raw_run(campaign.id, run.id), t, chans, cmeta, meta, replace=True)
        if sims:
            delayed = np.r_[np.zeros(sim_delay), frame.frame_accel_m_s2[: n - sim_delay]]
            sim_table = np.r_[np.zeros(sim_delay), table[: n - sim_delay]]
            store.write_run(
                layout.sim_run(campaign.id, run.id), t,
                {"table": sim_table, "frame": delayed}, cmeta, meta, replace=True,
            )  # fmt: skip
    return campaign, layout, spike_at


LONG = CAMPAIGN_TOML.replace("duration_s = 4", "duration_s = 20").replace(
    "steady_window_s = 2.0", "steady_window_s = 5.0"
)


def test_outputs_columns_and_closed_form_metrics(tmp_path: Path) -> None:
    # 20 s: the start-up transient (time constant 0.8 s) is gone from the last 5 s
    campaign, layout, spikes = make_runs(tmp_path, LONG)
    result = process_campaign(campaign, layout)
    m = result.metrics
    assert all(col in m.columns for col in REQUIRED)
    assert list(zip(m["run"], m["channel"], strict=True)) == [
        ("ref", "table"),
        ("ref", "frame"),
        ("l020", "table"),
        ("l020", "frame"),
    ]
    for path in (layout.metrics("demo"), layout.errors("demo"), layout.spectra("demo")):
        assert path.exists()
    csv = pd.read_csv(layout.metrics("demo").with_suffix(".csv"))
    assert list(csv.columns) == list(m.columns)
    np.testing.assert_allclose(m["excitation_hz_measured"], F_TABLE, atol=2e-3)
    params = StandParameters(**dataclasses.asdict(campaign.stand))
    t_ref = transmissibility(params, None, F_TABLE, pendulum="absent")[0]
    t_tuned = transmissibility(params, 0.02, F_TABLE)[0]
    frame = m[m["role"] == "frame"].set_index("run")
    assert frame.at["ref", "transmissibility"] == pytest.approx(abs(t_ref), rel=0.01)
    assert frame.at["l020", "transmissibility_phase_deg"] == pytest.approx(
        np.degrees(np.angle(t_tuned)), abs=1.5
    )
    expected = 100 * (1 - abs(t_tuned) / abs(t_ref))
    assert frame.at["l020", "reduction_steady_pct"] == pytest.approx(expected, abs=2.0)
    assert np.isnan(frame.at["ref", "reduction_steady_pct"])
    assert frame.at["ref", "settling_time_s"] > 0
    # every injected spike is flagged in the clean file, which keeps the time axis
    clean = store.read_raw_run(layout.clean_run("demo", "l020"))
    raw = store.read_raw_run(layout.raw_run("demo", "l020"))
    np.testing.assert_array_equal(clean.time_s, raw.time_s)
    assert clean.channels["frame_outlier"][spikes["l020"]].all()
    # cleaned by the spec stored in the clean file: the campaign's 10 ms window (11 samples),
    # the default threshold and the floor from the channel's own noise (0.02 m/s^2)
    spec = CleaningSpec.from_metadata(clean.meta["processing"]["cleaning"]["frame"])
    assert spec.applied and spec.window_samples == window_samples(0.01, 1000.0) == 11
    assert spec.threshold == pytest.approx(extreme_z(20_000))
    assert spec.noise_sigma == pytest.approx(0.02, rel=0.1)
    expected = spec.clean(raw.channels["frame"]).cleaned
    np.testing.assert_array_equal(clean.channels["frame"], expected)
    # noise alone is not a gross error: the table channel keeps every sample
    assert not clean.channels["table_outlier"].any()


def test_streamed_by_small_row_groups_equals_whole(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    campaign, layout, _ = make_runs(tmp_path / "a")
    whole = process_campaign(campaign, layout).metrics
    monkeypatch.setattr(store, "ROW_GROUP_ROWS", 777)
    monkeypatch.setattr(run_source_module, "IN_MEMORY_ROWS", 0)  # read by row groups
    campaign_b, layout_b, _ = make_runs(tmp_path / "b")
    import pyarrow.parquet as pq

    assert pq.ParquetFile(layout_b.raw_run("demo", "ref")).num_row_groups > 4
    chunked = process_campaign(campaign_b, layout_b).metrics
    pd.testing.assert_frame_equal(whole, chunked)


def test_progress_moves_within_a_run_read_by_row_groups(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """An hour-long run takes half a minute to clean: the bar moves with each block read,
    labelled with the run and its place among the runs, and ends full."""
    monkeypatch.setattr(store, "ROW_GROUP_ROWS", 1000)
    monkeypatch.setattr(run_source_module, "IN_MEMORY_ROWS", 0)  # read by row groups
    campaign, layout, _ = make_runs(tmp_path)
    calls: list[tuple[str, int, int]] = []
    process_campaign(campaign, layout, progress=lambda *call: calls.append(call))
    ref = [(done, total) for label, done, total in calls if label == "ref (1 of 2)"]
    assert ref == [(0, 1), (1000, 4000), (2000, 4000), (3000, 4000), (4000, 4000)]
    assert any(label == "l020 (2 of 2)" for label, _, _ in calls)


def test_model_error_with_delayed_simulation(tmp_path: Path) -> None:
    campaign, layout, _ = make_runs(tmp_path, sims=True, sim_delay=7)
    result = process_campaign(campaign, layout)
    e = result.errors
    intervals = e[(e["kind"] == "interval") & (e["run"] == "l020")]
    assert list(intervals["interval"]) == [1, 2, 3, 4, 5]
    assert intervals["error_pct"].max() < 5.0
    nr = e[(e["kind"] == "steady_nrmse")].set_index("run")
    assert nr.at["l020", "shift_s"] == pytest.approx(0.007, abs=2e-4)
    assert nr.at["l020", "error_pct"] < 3.0  # noise only, once aligned
    frame = result.metrics[result.metrics["role"] == "frame"].set_index("run")
    assert frame.at["l020", "model_error_pct"] < 3.0
    assert frame.at["l020", "model_nrmse_pct"] == pytest.approx(nr.at["l020", "error_pct"])


def test_dc_offset_removed_and_clipping_reported(tmp_path: Path) -> None:
    text = CAMPAIGN_TOML.replace(
        'name = "frame"\nrole = "frame"', 'name = "frame"\nrole = "frame"\ncoupling = "dc"'
    )
    campaign, layout, _ = make_runs(tmp_path, text, offsets={"frame": 9.81}, clip_g=0.45)
    result = process_campaign(campaign, layout)
    frame = result.metrics[result.metrics["role"] == "frame"].set_index("run")
    assert frame.at["l020", "dc_offset_m_s2"] == pytest.approx(9.81, abs=0.05)
    assert frame.at["l020", "peak_m_s2"] < 2.5
    assert frame.at["ref", "clipped_samples"] > 0
    assert any("ref: frame: clipped" in w for w in result.warnings)
    assert "clipped" in frame.at["ref", "warnings"]


def test_repeats_free_decay_and_missing_runs(tmp_path: Path) -> None:
    text = CAMPAIGN_TOML + (
        '\n[[runs]]\nid = "l020-b"\nlength_m = 0.02\nexcitation_hz = 5.0\nreference = "ref"\n'
        '\n[[runs]]\nid = "never"\nlength_m = 0.05\nexcitation_hz = 5.0\n'
    )
    campaign, layout, _ = make_runs(tmp_path, text)
    layout.raw_run("demo", "never").unlink()
    result = process_campaign(campaign, layout)
    assert any("never: no raw file" in s for s in result.skipped)
    rep = result.errors[result.errors["kind"] == "repeat"]
    assert sorted(rep["run"]) == ["l020", "l020-b"]
    assert rep["error_pct"].max() < 1.0
    for path in layout.raw_dir("demo").glob("*.parquet"):
        path.unlink()
    with pytest.raises(StageError, match="no raw runs"):
        process_campaign(campaign, layout)


def test_free_decay_run_settles_around_zero(tmp_path: Path) -> None:
    fs, n = 1000.0, 20_000
    t = np.arange(n) / fs
    text = CAMPAIGN_TOML.replace("duration_s = 4", "duration_s = 20")
    campaign, layout, _ = make_runs(
        tmp_path, text + '\n[[runs]]\nid = "decay"\npendulum = "absent"\n'
    )
    decay = np.exp(-0.8 * t) * np.cos(2 * np.pi * 3.0 * t)
    run = campaign.run("decay")
    meta = store.run_metadata(
        campaign, run, source={"kind": "virtual"}, status="complete",
        requested_hz=fs, actual_hz=fs, start_time=None, warnings=[],
    )  # fmt: skip
    cmeta = {c.name: store.channel_metadata(c) for c in campaign.acquisition.channels}
    store.write_run(
        layout.raw_run("demo", "decay"), t, {"table": 0 * t, "frame": decay}, cmeta, meta,
        replace=True,
    )  # fmt: skip
    m = process_campaign(campaign, layout).metrics.set_index(["run", "channel"])
    row = m.loc[("decay", "frame")]
    assert row["settling_kind"] == "free decay"
    expected = np.log(1 / 0.05) / 0.8
    assert row["settling_time_s"] == pytest.approx(expected, abs=0.5 / 3.0)
    assert np.isnan(row["excitation_hz_measured"])


def test_too_small_outlier_window_is_not_applied_and_warned(tmp_path: Path) -> None:
    text = CAMPAIGN_TOML.replace("outlier_window_s = 0.01", "outlier_window_s = 0.003")
    campaign, layout, _ = make_runs(tmp_path, text)
    result = process_campaign(campaign, layout)
    said = [w for w in result.warnings if w.startswith("ref: frame: outlier removal not applied")]
    assert len(said) == 1
    assert "outlier_window_s = 0.003 s is a 3-sample window at 1000 Hz" in said[0]
    frame = result.metrics.set_index(["run", "channel"]).loc[("ref", "frame")]
    assert frame["outliers"] == 0  # passed unchanged, spikes and all


def test_more_outliers_than_noise_explains_is_warned(tmp_path: Path) -> None:
    campaign, layout, _ = make_runs(tmp_path, LONG)
    raw = store.read_raw_run(layout.raw_run("demo", "l020"))
    rng = np.random.default_rng(5)
    chans = dict(raw.channels)
    burst = np.arange(1000, 1000 + 25 * 60, 25)  # 60 spikes within 1.5 s (a loose connector)
    chans["table"] = chans["table"].copy()
    chans["table"][burst] += rng.choice([-2.0, 2.0], burst.size)
    cmeta = {c.name: store.channel_metadata(c) for c in campaign.acquisition.channels}
    store.write_run(layout.raw_run("demo", "l020"), raw.time_s, chans, cmeta, raw.meta,
                    replace=True)  # fmt: skip
    result = process_campaign(campaign, layout)
    flagged = [w for w in result.warnings if "flagged as outliers" in w]
    assert len(flagged) == 1, result.warnings  # the heavy-tailed channel only
    assert flagged[0].startswith("l020: table: 0.30% of the samples flagged as outliers, more ")
    frame = result.metrics.set_index(["run", "channel"])
    assert "flagged as outliers" in frame.at[("l020", "table"), "warnings"]
    assert "flagged as outliers" not in frame.at[("ref", "table"), "warnings"]


def test_very_short_run_gives_warnings_not_errors(tmp_path: Path) -> None:
    text = CAMPAIGN_TOML.replace("duration_s = 4", "duration_s = 0.3")
    campaign, layout, _ = make_runs(tmp_path, text, spikes=1, status="partial")
    result = process_campaign(campaign, layout)
    frame = result.metrics[result.metrics["role"] == "frame"].set_index("run")
    assert np.isnan(frame.at["ref", "steady_amplitude_m_s2"])
    assert frame.at["ref", "peak_m_s2"] > 0
    text_warnings = frame.at["ref", "warnings"]
    assert "steady window: steady_window_s = 2 s is not shorter than the 0.3 s run" in text_warnings
    assert "1.50 cycles of 5 Hz" in text_warnings  # the steady amplitude says why it is missing
    assert "the nominal 5 Hz is used" in text_warnings  # too short to measure the frequency
    assert "the raw run is partial" in text_warnings
    assert np.isnan(frame.at["ref", "settling_time_s"])
    assert "settling time: no steady amplitude to centre the band on" in text_warnings


@pytest.mark.parametrize("bins", [64001, 10, 5])
def test_kept_psd_gives_the_tables_the_same_peaks_and_spectra(bins: int) -> None:
    """The summary file keeps the PSD up to the tables' highest frequency (spectrum_max_hz =
    100 here; at least 8 bins): the PSD peaks and the spectra table come out the same as from
    the whole PSD."""
    from types import SimpleNamespace

    from pipeline.stages.process_tables import _psd_peaks, spectra_pieces
    from pipeline.stages.run_data import _kept

    psd_hz = np.linspace(0.0, 6400.0, bins)
    psd = 1.0 / (1.0 + (psd_hz - 5.0) ** 2) + 0.5 / (1.0 + (psd_hz - 41.0) ** 2)
    whole = {"psd_hz": psd_hz, "psd": psd, "cycle_peaks": np.zeros(3)}
    kept = _kept(whole, 100.0)
    assert kept["psd_hz"].size == {64001: 1001, 10: 8, 5: 5}[bins]
    r = SimpleNamespace(spectrum_hz=psd_hz, spectrum=psd)
    full_s, kept_s = SimpleNamespace(**whole), SimpleNamespace(**kept)
    np.testing.assert_array_equal(_psd_peaks(full_s, 100.0), _psd_peaks(kept_s, 100.0))
    pieces = [spectra_pieces("r", "c", r, s, 100.0) for s in (full_s, kept_s)]
    for a, b in zip(*pieces, strict=True):
        np.testing.assert_array_equal(a[4], b[4])
        np.testing.assert_array_equal(a[5], b[5])
    if bins == 64001:
        assert _psd_peaks(kept_s, 100.0)[0] == pytest.approx(5.0, abs=0.1)


def test_the_metric_definitions_page_lists_every_metrics_column(tmp_path: Path) -> None:
    """docs/metric-definitions.md names the metrics table's columns, in their order."""
    import re

    campaign, layout, _ = make_runs(tmp_path, spikes=1)
    columns = list(process_campaign(campaign, layout).metrics.columns)
    page = (Path(__file__).resolve().parents[1] / "docs" / "metric-definitions.md").read_text()
    listed = re.search(r"has no row\): `([^`]+)`", page)
    assert listed is not None
    assert [c.strip() for c in listed.group(1).split(",")] == columns


def test_a_run_s_own_steady_window_is_used_for_that_run_only(tmp_path: Path) -> None:
    """runs[].steady_window_s: l020's steady window is its last 1 s, ref's [processing]'s
    2 s; the report's settings say so."""
    from pipeline.report.context import _settings
    from pipeline.report.inputs import ReportInputs
    from pipeline.stages.run_data import read_run_data

    text = CAMPAIGN_TOML.replace('reference = "ref"', 'reference = "ref"\nsteady_window_s = 1.0')
    campaign, layout, _ = make_runs(tmp_path, text, spikes=1)
    assert campaign.processing_for(campaign.run("l020")).steady_window_s == 1.0
    assert campaign.processing_for(campaign.run("ref")) is campaign.processing
    result = process_campaign(campaign, layout)
    frame = result.metrics[result.metrics["role"] == "frame"].set_index("run")
    fs = campaign.acquisition.sample_rate_hz
    for run_id, window_s in (("l020", 1.0), ("ref", 2.0)):
        data = read_run_data(layout, campaign, campaign.run(run_id))
        assert data.steady_start == data.samples - round(window_s * fs)
        assert "steady window" not in str(frame.at[run_id, "warnings"])
    rows = dict(_settings(campaign, ReportInputs(campaign, layout, [])))
    assert rows["Steady window"] == "last 2 s (l020: last 1 s)"
