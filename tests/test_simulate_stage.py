"""The simulate stage: matching cases (measured or nominal drive) and the activation study."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pipeline.config import load_campaign
from pipeline.errors import ConfigError, DataError
from pipeline.layout import Layout
from pipeline.model import StandParameters, simulate_base, transmissibility
from pipeline.signal.cleaning import CleaningSpec
from pipeline.signal.outliers import hampel, window_samples
from pipeline.stages.simulate import simulate_campaign
from pipeline.stages.simulation_files import stand_parameters
from pipeline.stages.studies import simulate_studies
from pipeline.store import channel_metadata, read_raw_run, read_table, run_metadata, write_run
from tests.conftest import CAMPAIGN_TOML, rewrite_in_row_groups, write_campaign

STUDY = """
[[runs]]
id = "late"
length_m = 0.02
excitation_hz = 5.0
activation_s = 10.0

[[runs]]
id = "foreign"
excitation_hz = 5.0
source = "elsewhere.csv"
columns = { table = "a", frame = "b" }

[[runs]]
id = "decay"
length_m = 0.05

[[studies]]
kind = "activation"
length_m = 0.02
excitation_hz = 5.0
activation_s = [0.0, 10.0, 20.0]
duration_s = 20.0
"""


@pytest.fixture
def setup(tmp_path: Path) -> tuple:
    text = CAMPAIGN_TOML.replace("duration_s = 4", "duration_s = 30") + STUDY
    campaign = load_campaign(write_campaign(tmp_path, text))
    return campaign, Layout(tmp_path)


def write_raw(campaign, layout: Layout, run_id: str, table: np.ndarray, fs: float) -> Path:
    run = campaign.run(run_id)
    t = np.arange(table.size) / fs
    meta = run_metadata(
        campaign, run, source={"kind": "virtual"}, status="complete", requested_hz=fs,
        actual_hz=fs, start_time="2026-01-01T00:00:00Z", warnings=[],
    )  # fmt: skip
    channels = {"table": table, "frame": np.zeros_like(table)}
    cmeta = {c.name: channel_metadata(c) for c in campaign.acquisition.channels}
    path = layout.raw_run(campaign.id, run_id)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_run(path, t, channels, cmeta, meta)


def steady(t: np.ndarray, y: np.ndarray, f_hz: float) -> complex:
    w = 2 * np.pi * f_hz
    (re, im), *_ = np.linalg.lstsq(np.column_stack([np.sin(w * t), np.cos(w * t)]), y, rcond=None)
    return complex(re, im)


def test_nominal_matching_cases(setup: tuple) -> None:
    campaign, layout = setup
    paths = simulate_campaign(campaign, layout)
    names = sorted(p.stem for p in paths)
    assert names == ["l020", "late", "ref"]  # foreign data and the unexcited decay are skipped
    run = read_raw_run(layout.sim_run(campaign.id, "l020"))
    assert list(run.channels) == ["table", "frame", "x_m", "phi_rad", "xd_m_s", "phid_rad_s"]
    assert run.time_s.size == 30 * 1000 and run.meta["sample_rate_hz"]["actual"] == 1000.0
    keep = run.time_s > 20
    expected = transmissibility(stand_parameters(campaign)[0], 0.02, 5.0)[0] * 0.383
    assert abs(steady(run.time_s[keep], run.channels["frame"][keep], 5.0) - expected) < 1e-6
    model = run.meta["model"]
    assert model["equations"] == "correct" and "closed form" in model["solver"]
    assert model["parameters"]["frame_mass_kg"] == 0.7 and "tolerance" in model
    assert run.meta["source"]["drive"]["kind"] == "nominal sine"
    assert run.channel_meta["frame"]["role"] == "frame"


def test_measured_drive_is_cleaned_and_keeps_the_raw_grid(setup: tuple) -> None:
    campaign, layout = setup
    fs = 2000.0  # not the campaign's rate: the raw run's rate wins
    t = np.arange(int(5 * fs)) / fs
    table = 0.383 * np.sin(2 * np.pi * 5.02 * t)
    table[3000] += 50.0  # a gross error
    table[3107:3109] -= 30.0  # two more, across a row-group boundary of the file
    raw = write_raw(campaign, layout, "l020", table, fs)
    rewrite_in_row_groups(raw, 777)  # read in 13 blocks
    (path,) = simulate_campaign(campaign, layout, run_ids=["l020"])
    sim = read_raw_run(path)
    np.testing.assert_array_equal(sim.time_s, t)
    assert sim.meta["sample_rate_hz"]["actual"] == fs
    assert sim.meta["start_time"] == "2026-01-01T00:00:00Z"
    whole = hampel(table, window_samples(0.01, fs), 3.0)
    assert sim.meta["source"]["drive"]["outliers_replaced"] == whole.count >= 3
    np.testing.assert_array_equal(sim.channels["table"], whole.cleaned)
    cleaned = whole.cleaned
    params, _ = stand_parameters(campaign)
    direct = simulate_base(params, 0.02, cleaned, fs)
    np.testing.assert_allclose(sim.channels["frame"], direct.frame_accel_m_s2, rtol=0, atol=1e-12)


def test_late_activation_run(setup: tuple) -> None:
    campaign, layout = setup
    (path,) = simulate_campaign(campaign, layout, run_ids=["late"])
    sim = read_raw_run(path)
    phi = sim.channels["phi_rad"]
    assert np.all(phi[sim.time_s < 10.0] == 0) and np.abs(phi[sim.time_s > 11]).max() > 0
    assert sim.meta["model"]["activation"]["before"] == "locked"  # the mass is on the frame
    assert "length_m" not in sim.channels  # locked, then one length: nothing varies


def test_activation_study(setup: tuple) -> None:
    campaign, layout = setup
    paths = simulate_studies(campaign, layout)
    folder = layout.study_dir(campaign.id, "activation")
    assert sorted(p.name for p in folder.iterdir()) == [
        "spectra.parquet", "t0-0s.parquet", "t0-10s.parquet", "t0-20s.parquet",
    ]  # fmt: skip
    assert set(folder.iterdir()) <= set(paths)
    peaks = {}
    for t0 in (0, 10, 20):
        case = read_raw_run(folder / f"t0-{t0}s.parquet")
        assert case.meta["activation_s"] == t0 and case.meta["study"]["activation_s"] == t0
        frame = case.channels["frame"]
        peaks[t0] = np.abs(frame[case.time_s > 15]).max()
    assert peaks[0] < peaks[10] < peaks[20]  # a later activation leaves more vibration
    spectra = read_table(folder / "spectra.parquet")
    assert sorted(spectra["activation_s"].unique()) == [0.0, 10.0, 20.0]
    inactive = spectra[spectra["activation_s"] == 20.0]
    assert inactive.loc[inactive["amplitude_m_s2"].idxmax(), "frequency_hz"] == pytest.approx(
        5, 0.01
    )


def test_stale_study_files_are_removed(setup: tuple) -> None:
    campaign, layout = setup
    folder = layout.study_dir(campaign.id, "activation")
    folder.mkdir(parents=True)
    (folder / "t0-45s.parquet").write_bytes(b"old")
    simulate_studies(campaign, layout)
    assert not (folder / "t0-45s.parquet").exists()


def test_a_run_without_damper_setting_cannot_be_simulated(setup: tuple) -> None:
    campaign, layout = setup
    with pytest.raises(ConfigError, match="no damper setting"):
        simulate_campaign(campaign, layout, run_ids=["foreign"])
    with pytest.raises(ConfigError, match="no run 'nope'"):
        simulate_campaign(campaign, layout, run_ids=["nope"])


def _write_fit(campaign, layout: Layout, sha: str, stiffness: float) -> None:
    stand = {**StandParameters(0.7, 0.1, stiffness, 1.7, 3e-4).as_dict()}
    doc = {"campaign_sha256": sha, "stand": stand, "method": "joint"}
    path = layout.fitted_parameters(campaign.id)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc))


def test_fitted_parameters_are_used_when_current(setup: tuple) -> None:
    campaign, layout = setup
    _write_fit(campaign, layout, campaign.sha256, 700.0)
    params, origin = stand_parameters(campaign, layout, "auto")
    assert params.frame_stiffness_n_per_m == 700.0 and origin["source"].startswith("fitted")
    (path,) = simulate_campaign(campaign, layout, run_ids=["l020"])
    sim = read_raw_run(path)
    assert sim.meta["model"]["parameters"]["frame_stiffness_n_per_m"] == 700.0
    assert sim.meta["parameters_source"]["source"].startswith("fitted")
    params, _ = stand_parameters(campaign, layout, "campaign")
    assert params.frame_stiffness_n_per_m == 690.8723


def test_stale_fitted_parameters_are_ignored_or_refused(setup: tuple) -> None:
    campaign, layout = setup
    _write_fit(campaign, layout, "0" * 64, 700.0)
    params, origin = stand_parameters(campaign, layout, "auto")
    assert params.frame_stiffness_n_per_m == 690.8723 and "ignored" in origin["note"]
    with pytest.raises(DataError, match="another version"):
        stand_parameters(campaign, layout, "fitted")


def test_matching_case_reproduces_a_noise_free_virtual_stand(tmp_path: Path) -> None:
    """Measurement and model line up without glue: on a virtual stand without noise or spikes
    the matching case, driven by the recorded table, gives the recorded frame to within a few
    steps of the 24-bit quantisation (the virtual stand uses the same model, locked before the
    activation)."""
    from pipeline.acquire.virtual import ADC_BITS, DEFAULT_RANGE_G, G_M_S2
    from pipeline.stages.acquire import acquire

    text = CAMPAIGN_TOML.replace("noise_rms_m_per_s2 = 0.02", "noise_rms_m_per_s2 = 0.0")
    text = text.replace("spikes_per_s = 0.5", "spikes_per_s = 0.0")
    text += '\n[[runs]]\nid = "late"\nlength_m = 0.02\nexcitation_hz = 5.0\nactivation_s = 2.0005\n'
    campaign = load_campaign(write_campaign(tmp_path, text))
    layout = Layout(tmp_path)
    acquire(layout, campaign)
    simulate_campaign(campaign, layout)
    for run_id in ("ref", "l020", "late"):
        raw = read_raw_run(layout.raw_run(campaign.id, run_id))
        sim = read_raw_run(layout.sim_run(campaign.id, run_id))
        np.testing.assert_array_equal(sim.time_s, raw.time_s)
        np.testing.assert_array_equal(sim.channels["table"], raw.channels["table"])
        # both channels are quantised (the channels give no range_g): the frame's own half
        # step plus the table's, which drives the model and passes to the frame
        lsb = 2 * DEFAULT_RANGE_G * G_M_S2 / 2**ADC_BITS
        assert np.abs(sim.channels["frame"] - raw.channels["frame"]).max() < 3 * lsb


CHUNKED_RUNS = """
[[runs]]
id = "locked"
pendulum = "locked"
excitation_hz = 5.0

[[runs]]
id = "late"
length_m = 0.02
excitation_hz = 5.0
activation_s = 2.0005

[[runs]]
id = "edge"
length_m = 0.03
excitation_hz = 4.5
activation_s = 1.0

[[runs]]
id = "nominal"
length_m = 0.02
excitation_hz = 5.0
activation_s = 1.2
"""


@pytest.mark.parametrize("chunk", [500, 333])
def test_a_run_simulated_in_chunks_is_the_run_simulated_whole(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, chunk: int
) -> None:
    """Long runs are simulated chunk by chunk (bounded memory), each chunk continuing from the
    state the one before ended in: the file is the one a whole-run simulation writes, to
    round-off, for every pendulum mode, a release inside a chunk or on a chunk's first sample
    (500: the "edge" run's release at sample 1000), a nominal-sine drive, and raw files read in
    several row groups (the outlier filter carried across them)."""

    from pipeline.stages import drive
    from pipeline.stages.acquire import acquire

    campaign = load_campaign(write_campaign(tmp_path, CAMPAIGN_TOML + CHUNKED_RUNS))
    layout = Layout(tmp_path)
    acquire(layout, campaign)
    layout.raw_run(campaign.id, "nominal").unlink()
    for run in campaign.runs[:-1]:
        path = layout.raw_run(campaign.id, run.id)
        rewrite_in_row_groups(path, 700)
    whole = {}
    for size in (10**9, chunk):
        monkeypatch.setattr(drive, "CHUNK_SAMPLES", size)
        simulate_campaign(campaign, layout)
        sims = {r.id: read_raw_run(layout.sim_run(campaign.id, r.id)) for r in campaign.runs}
        whole = whole or sims
    for run_id, sim in sims.items():
        assert sim.meta == whole[run_id].meta, run_id
        np.testing.assert_array_equal(sim.time_s, whole[run_id].time_s)
        np.testing.assert_array_equal(sim.channels["table"], whole[run_id].channels["table"])
        for name, values in sim.channels.items():
            expected = whole[run_id].channels[name]
            scale = np.abs(expected).max()
            np.testing.assert_allclose(values, expected, rtol=0, atol=1e-9 * scale, err_msg=name)
    released = sims["edge"].channels["phi_rad"]
    assert np.all(released[:1000] == 0) and abs(released[1000]) < 1e-15  # released at sample
    assert abs(released[1001]) > 1e-9  # 1000, hanging straight down
    assert sims["late"].meta["model"]["activation"]["activation_s"] == 2.001  # the next sample
    assert sims["nominal"].meta["source"]["drive"]["kind"] == "nominal sine"


def test_an_irregular_dc_coupled_table_is_resampled_and_its_offset_removed(setup: tuple) -> None:
    """A raw run off a uniform grid (an ingested file with jitter) is resampled at its median
    step before it drives the model, and a DC-coupled table channel loses its mean: the drive
    is exactly the resampled, offset-free, cleaned table, and the metadata says so."""

    campaign, layout = setup
    fs, n = 1000.0, 5000
    rng = np.random.default_rng(7)
    t = np.arange(n) / fs + rng.uniform(-1e-3, 1e-3, n) / fs  # a thousandth of a step
    table = 0.5 + 0.383 * np.sin(2 * np.pi * 5.0 * t)
    table[1234] += 40.0
    run = campaign.run("l020")
    meta = run_metadata(
        campaign, run, source={"kind": "csv"}, status="complete", requested_hz=None,
        actual_hz=None, start_time=None, warnings=[],
    )  # fmt: skip
    cmeta = {c.name: channel_metadata(c) for c in campaign.acquisition.channels}
    cmeta["table"]["coupling"] = "dc"
    path = layout.raw_run(campaign.id, "l020")
    path.parent.mkdir(parents=True, exist_ok=True)
    write_run(path, t, {"table": table, "frame": np.zeros(n)}, cmeta, meta)
    rewrite_in_row_groups(path, 700)
    (sim_path,) = simulate_campaign(campaign, layout, run_ids=["l020"])
    sim = read_raw_run(sim_path)
    step = float(np.median(np.diff(t)))
    uniform = t[0] + np.arange(n) / (1 / step)
    resampled = np.interp(uniform, t, table)
    drive = sim.meta["source"]["drive"]
    # the process stage's rule: the mean of the cleaned steady window (the last 2 s)
    spec = CleaningSpec.from_metadata(drive["cleaning"])
    assert spec.dc_removed and spec.window_samples == window_samples(0.01, 1 / step)
    steady = resampled[-round(2.0 / step) :]
    assert spec.dc_offset == pytest.approx(np.mean(steady[np.abs(steady - 0.5) < 1]), abs=1e-6)
    offset = spec.dc_offset
    expected = hampel(resampled - offset, spec.window_samples, spec.threshold, floor=spec.floor)
    np.testing.assert_array_equal(sim.time_s, uniform)
    np.testing.assert_array_equal(sim.channels["table"], expected.cleaned)
    assert drive["offset_removed_m_s2"] == pytest.approx(0.5, abs=0.01)
    assert drive["outliers_replaced"] == expected.count >= 1
    assert any("irregular sampling" in w for w in sim.meta["warnings"])


def test_a_raw_run_of_one_sample_is_one_clear_error_naming_it(setup: tuple) -> None:
    campaign, layout = setup
    raw = write_raw(campaign, layout, "l020", np.array([0.1]), 1000.0)
    with pytest.raises(DataError, match=rf"{raw.name}: 1 sample\(s\); a simulation needs"):
        simulate_campaign(campaign, layout, run_ids=["l020"])
    assert not layout.sim_run(campaign.id, "l020").exists()


def test_progress_moves_within_a_long_run(setup: tuple, monkeypatch: pytest.MonkeyPatch) -> None:
    """An hour-long run takes half a minute to simulate: the bar moves chunk by chunk, labelled
    with the run and its place among the runs, and ends full."""
    from pipeline.stages import drive

    campaign, layout = setup
    monkeypatch.setattr(drive, "CHUNK_SAMPLES", 7000)
    calls: list[tuple[str, int, int]] = []
    simulate_campaign(campaign, layout, run_ids=["ref", "l020"],
                      progress=lambda *call: calls.append(call))  # fmt: skip
    l020 = [(done, total) for label, done, total in calls if label == "l020 (2 of 2)"]
    assert l020[0] == (0, 1) and l020[-1] == (30_000, 30_000)  # 30 s at 1 kHz
    moves = [done for done, total in l020[1:]]
    assert len(moves) == 5 and moves == sorted(moves)  # 30 000 samples in chunks of 7000
    assert any(label == "ref (1 of 2)" for label, _, _ in calls)


@pytest.mark.parametrize("chunk", [500, 333])
def test_the_activation_study_simulated_in_chunks_is_the_study_simulated_whole(
    setup: tuple, monkeypatch: pytest.MonkeyPatch, chunk: int
) -> None:
    """A study's cases are simulated chunk by chunk too: the files and spectra are those of
    whole-case simulations, to round-off, with the same metadata, for a release in the first
    chunk, inside a later one or on a chunk's first sample (500: t0 = 10 s is sample 10000),
    and one never within the study (t0 = 20 s)."""
    from pipeline.stages import drive

    campaign, layout = setup
    folder = layout.study_dir(campaign.id, "activation")
    cases = []
    for size in (10**9, chunk):
        monkeypatch.setattr(drive, "CHUNK_SAMPLES", size)
        simulate_studies(campaign, layout)
        cases.append({p.name: read_raw_run(p) for p in sorted(folder.glob("t0-*.parquet"))})
        cases[-1]["spectra"] = read_table(folder / "spectra.parquet")
    whole, chunked = cases
    assert len(whole) == 4
    for name, case in chunked.items():
        if name == "spectra":
            np.testing.assert_allclose(case["amplitude_m_s2"], whole[name]["amplitude_m_s2"],
                                       rtol=0, atol=1e-12)  # fmt: skip
            continue
        assert case.meta == whole[name].meta, name
        np.testing.assert_array_equal(case.time_s, whole[name].time_s)
        for channel, values in case.channels.items():
            expected = whole[name].channels[channel]
            scale = np.abs(expected).max()
            np.testing.assert_allclose(values, expected, rtol=0, atol=1e-9 * scale)
    assert chunked["t0-20s.parquet"].meta["model"]["pendulum"] == "absent"  # never released
    assert chunked["t0-10s.parquet"].meta["model"]["pendulum"] == "free"
