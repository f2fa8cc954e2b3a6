"""Adaptive runs on the virtual stand: the length role (config, units, ingest, process), a run
with a policy recorded with the controller in the loop, the measured length's smoothing and
differentiation against a closed form, and the matching case driven by the measured length."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from conftest import CAMPAIGN_TOML, write_campaign

from pipeline.config import load_campaign
from pipeline.errors import ConfigError, DataError
from pipeline.layout import Layout
from pipeline.stages.acquire import acquire
from pipeline.stages.measured_length import SampledLength, smoothed_length
from pipeline.stages.process import process_campaign
from pipeline.stages.simulate import simulate_campaign
from pipeline.store import read_raw_run
from pipeline.units import to_si

LENGTH = '\n[[acquisition.channels]]\nname = "length"\nrole = "length"\n'
ADAPTIVE = """
[[runs]]
id = "l-adapt"
label = "peak picking"
policy = "peak-picking"
length_m = 0.02
excitation_hz = 5.0
reference = "ref"
duration_s = 12.0
update_s = 0.5
window_s = 2.0
"""
TEXT = (
    CAMPAIGN_TOML.replace("duration_s = 4", "duration_s = 12")
    .replace("steady_window_s = 2.0", "steady_window_s = 4.0")
    .replace("[acquisition.virtual]", LENGTH + "\n[acquisition.virtual]")
    + ADAPTIVE
)


def _error(tmp_path: Path, text: str) -> str:
    with pytest.raises(ConfigError) as info:
        load_campaign(write_campaign(tmp_path, text))
    return str(info.value)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ('policy = "peak-picking"', 'policy = "oracle"',
         "runs[2].policy = 'oracle': must be one of nominal, peak-picking, zero-crossing (the "
         "oracle needs the true structure"),
        ('policy = "peak-picking"\n', "",
         "runs[2].update_s = 0.5: applies only to a run with a policy"),
        ('policy = "peak-picking"', 'policy = "peak-picking"\npendulum = "locked"',
         "runs[2].policy = 'peak-picking': needs a free pendulum"),
        ("window_s = 2.0", "window_s = 12.0", "runs[2].window_s = 12.0: must be shorter than"),
        ('role = "length"\n', 'role = "length"\nsensitivity_mv_per_g = 100.0\n',
         "acquisition.channels[2].sensitivity_mv_per_g = 100.0: does not apply to a length "
         "channel"),
        ("duration_s = 12.0", "duration_s = 12.0\nstiffness_change = -1.5",
         "runs[2].stiffness_change = -1.5: must be greater than -1.0"),
        ("duration_s = 12.0", "duration_s = 12.0\nactivation_s = 3.0",
         "runs[2].policy = 'peak-picking': needs a damper free from the start (activation_s = 3 "
         "releases it later)"),
    ],
)  # fmt: skip
def test_bad_policy_and_length_keys_give_one_line(tmp_path: Path, old, new, message) -> None:
    assert old in TEXT
    assert message in _error(tmp_path, TEXT.replace(old, new, 1))


def test_a_policy_run_needs_a_length_channel(tmp_path: Path) -> None:
    text = TEXT.replace(LENGTH, "")
    assert "needs a channel of role length (records the cable)" in _error(tmp_path, text)


def test_length_units() -> None:
    mm = to_si(np.array([20.0]), "mm", role="length")
    assert mm.unit == "m" and mm.values[0] == pytest.approx(0.02)
    volts = to_si(np.array([2.5]), "V", role="length", sensitivity_v_per_m=100.0, offset_v=0.5)
    assert volts.values[0] == pytest.approx(0.02) and "sensitivity_v_per_m" in volts.warnings[0]
    with pytest.raises(DataError, match="cannot be a cable length"):
        to_si(np.array([1.0]), "g", role="length", where="f.csv: column 'l'")
    with pytest.raises(DataError, match="declare sensitivity_v_per_m"):
        to_si(np.array([1.0]), "V", role="length")
    with pytest.raises(DataError, match="cannot be an acceleration"):
        to_si(np.array([1.0]), "mm", role="frame")


def test_savitzky_golay_length_meets_its_stated_accuracy() -> None:
    """l(t) = 2 cm + 5 mm sin(2 pi 0.2 t) at 1 kHz with 10 um of noise, 0.1 s window: the
    accuracy the module docstring states (interior and ends)."""
    fs, w = 1000.0, 2 * np.pi * 0.2
    t = np.arange(int(30 * fs)) / fs
    exact = (0.02 + 0.005 * np.sin(w * t), 0.005 * w * np.cos(w * t),
             -0.005 * w**2 * np.sin(w * t))  # fmt: skip
    noisy = exact[0] + 1e-5 * np.random.default_rng(1).standard_normal(t.size)
    l, ld, ldd = smoothed_length(noisy, fs, 0.1)  # noqa: E741
    assert np.max(np.abs(l - exact[0])) < 1e-5
    assert np.max(np.abs(ld - exact[1])) < 5e-4
    assert np.max(np.abs(ldd - exact[2])) < 2.5e-2
    rms = [float(np.sqrt(np.mean((a - b) ** 2))) for a, b in zip((l, ld, ldd), exact, strict=True)]
    assert rms[0] < 2e-6 and rms[1] < 1.2e-4 and rms[2] < 4e-3
    # a 0.5 s window: l'' to a tenth of its 7.9 mm/s^2 amplitude, at the cost of a smeared step
    rough = smoothed_length(noisy, fs, 0.5)[2]
    assert float(np.sqrt(np.mean((rough - exact[2])[500:-500] ** 2))) < 8e-4
    schedule = SampledLength(l, ld, ldd, fs)
    mid = schedule(t[:-1] + 0.5 / fs)[0]  # linear between samples
    assert np.max(np.abs(mid - 0.5 * (l[:-1] + l[1:]))) < 1e-15


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory):
    root = tmp_path_factory.mktemp("adaptive-runs")
    campaign = load_campaign(write_campaign(root, TEXT))
    layout = Layout(root)
    summary = acquire(layout, campaign)
    assert [r.status for r in summary.recorded] == ["complete"] * 3
    simulate_campaign(campaign, layout)
    process_campaign(campaign, layout)
    return layout, campaign


def test_a_policy_run_records_the_produced_cable_length(recorded) -> None:
    layout, _ = recorded
    raw = read_raw_run(layout.raw_run("demo", "l-adapt"))
    length, t = raw.channels["length"], raw.time_s
    assert raw.channel_meta["length"]["unit"] == "m" and raw.time_s[-1] == pytest.approx(
        12.0, abs=1e-2
    )
    assert length[:10].mean() == pytest.approx(0.02, abs=5e-5)  # from length_m
    # peak picking identifies the crank's 5 Hz: the length tuned to it on [stand], 1.36 cm
    assert np.median(length[t > 4]) == pytest.approx(0.0136, abs=3e-4)
    assert np.std(length[t > 8]) < 3e-5  # standing still, the sensor's 10 um noise
    assert raw.meta["source"]["policy"]["name"] == "peak-picking"
    fixed = read_raw_run(layout.raw_run("demo", "l020")).channels["length"]
    assert np.mean(fixed) == pytest.approx(0.02, abs=1e-5) and np.std(fixed) < 2e-5
    absent = read_raw_run(layout.raw_run("demo", "ref")).channels["length"]
    assert abs(np.mean(absent)) < 2e-6  # no cable: zero, with the sensor's noise


def test_a_policy_run_keeps_its_commands_in_the_raw_file(recorded) -> None:
    """What the controller decided, as it decided it: the commanded length from each read on
    and the frequency it identified, within the actuator's range, the first at the start."""
    layout, _ = recorded
    raw = read_raw_run(layout.raw_run("demo", "l-adapt"))
    commands = raw.meta["source"]["commands"]
    sample = np.asarray(commands["sample"])
    length = np.asarray(commands["commanded_length_m"])
    assert sample[0] == 0 and np.all(np.diff(sample) > 0) and sample[-1] <= raw.time_s.size
    assert sample.size == 12 * 10 + 1  # the start, then one command per 0.1 s read of 12 s
    assert np.all((length >= 0.005) & (length <= 0.08))
    identified = [hz for hz in commands["identified_hz"] if hz is not None]
    assert identified and np.median(identified) == pytest.approx(5.0, abs=0.1)  # the crank
    produced = raw.channels["length"][raw.time_s > 8]  # the cable reached the last command
    assert np.median(produced) == pytest.approx(length[-1], abs=1e-4)
    assert "commands" not in read_raw_run(layout.raw_run("demo", "l020")).meta["source"]


def test_commands_cut_by_a_kill_keep_those_before(tmp_path: Path) -> None:
    from pipeline.acquire.commands import COMMANDS_NAME, add_commands

    (tmp_path / COMMANDS_NAME).write_text(
        '{"sample": 0, "commanded_length_m": 0.02, "identified_hz": null}\n'
        '{"sample": 100, "commanded_length_m": 0.015, "identified_hz": 5.0}\n'
        '{"sample": 120, "commanded_length_m": 0.0'
    )
    meta: dict = {"source": {"kind": "virtual"}}
    add_commands(meta, tmp_path, samples=150)
    assert meta["source"]["commands"] == {
        "sample": [0, 100], "commanded_length_m": [0.02, 0.015], "identified_hz": [None, 5.0],
    }  # fmt: skip
    (tmp_path / COMMANDS_NAME).write_text('{"sample": 0}\n')  # damaged: not a command
    meta = {"source": {"kind": "virtual"}}
    add_commands(meta, tmp_path, samples=150)
    assert "commands" not in meta["source"]


def test_a_policy_run_is_the_same_twice(recorded, tmp_path: Path) -> None:
    layout, _ = recorded
    campaign = load_campaign(write_campaign(tmp_path, TEXT))
    acquire(Layout(tmp_path), campaign, run_ids=["l-adapt"])
    again = read_raw_run(Layout(tmp_path).raw_run("demo", "l-adapt"))
    first = read_raw_run(layout.raw_run("demo", "l-adapt"))
    for name in ("table", "frame", "length"):
        np.testing.assert_array_equal(again.channels[name], first.channels[name])


def test_processing_keeps_the_length_and_measures_only_accelerations(recorded) -> None:
    layout, _ = recorded
    metrics = pd.read_parquet(layout.metrics("demo"))
    assert "length" not in set(metrics["channel"])
    assert set(metrics[metrics["run"] == "l-adapt"]["policy"]) == {"peak-picking"}
    clean = pq.read_table(layout.clean_run("demo", "l-adapt"))
    raw = read_raw_run(layout.raw_run("demo", "l-adapt"))
    np.testing.assert_array_equal(clean.column("length").to_numpy(), raw.channels["length"])
    assert not clean.column("length_outlier").to_numpy().any()
    errors = pd.read_parquet(layout.errors("demo"))
    assert "l-adapt" not in set(errors[errors["kind"] == "repeat"]["run"])  # not a repeat


def test_the_matching_case_with_the_measured_length_reproduces_the_run(recorded) -> None:
    """Consistency: driven by the recorded table and cable length, the model reproduces the
    recorded frame as closely as it does a fixed-length run's; holding the start length
    instead (the length channel ignored) misses by far more."""
    layout, _ = recorded
    errors = pd.read_parquet(layout.errors("demo"))
    frame = errors[(errors["channel"] == "frame") & (errors["kind"] == "interval")]
    adaptive = frame[frame["run"] == "l-adapt"]["error_pct"].to_numpy()
    fixed = frame[frame["run"] == "l020"]["error_pct"].to_numpy()
    assert adaptive.max() < 4.0 and adaptive.max() < fixed.max() + 2.0
    sim = pq.read_table(layout.sim_run("demo", "l-adapt"))
    meta = read_raw_run(layout.sim_run("demo", "l-adapt")).meta
    assert meta["measured_length"]["used"] == "smoothed trace"
    assert "Magnus" in meta["model"]["solver"]
    recorded_length = read_raw_run(layout.raw_run("demo", "l-adapt")).channels["length"]
    assert np.max(np.abs(sim.column("length").to_numpy() - recorded_length)) < 1e-3
    still = read_raw_run(layout.sim_run("demo", "l020")).meta["measured_length"]
    assert still["used"] == "median (cable still)"
    ignored = frame[frame["run"] == "l-adapt"]["measured_m_s2"].to_numpy()
    held = frame[frame["run"] == "l020"]["compared_m_s2"].to_numpy()  # the model at 2 cm
    assert np.min(np.abs(held - ignored) / ignored) > 0.2


def test_a_recorded_length_column_is_ingested_in_m(tmp_path: Path) -> None:
    """CSV in mm (a foreign campaign: channels named by role), and a voltage through the
    channel's sensitivity and offset."""
    from pipeline.stages.ingest import ingest_campaign

    t = np.arange(4000) / 1000.0
    length_mm = 20.0 - 6.4 * np.clip(t - 1.0, 0.0, 0.5) / 0.5  # 2 cm, then 1.36 cm
    frame_g = 0.1 * np.sin(2 * np.pi * 5 * t)
    (tmp_path / "rec").mkdir()
    pd.DataFrame({"t": t, "a_g (g)": 0.04 * np.sin(2 * np.pi * 5 * t), "a_f (g)": frame_g,
                  "wire (mm)": length_mm, "pot (V)": 0.5 + 0.1 * length_mm}).to_csv(
        tmp_path / "rec" / "adaptive.csv", index=False)  # fmt: skip
    text = """
[campaign]
id = "old"

[[runs]]
id = "adaptive"
length_m = 0.02
excitation_hz = 5.0
source = "../rec/adaptive.csv"
time_column = "t"
columns = { table = "a_g (g)", frame = "a_f (g)", length = "wire (mm)" }
"""
    campaign = load_campaign(write_campaign(tmp_path, text, "old"))
    assert campaign.channel_for_role("length").name == "length"
    ingest_campaign(campaign, Layout(tmp_path))
    raw = read_raw_run(Layout(tmp_path).raw_run("old", "adaptive"))
    np.testing.assert_allclose(raw.channels["length"], length_mm / 1000, rtol=1e-12)
    assert raw.channel_meta["length"]["unit"] == "m"
    assert raw.channel_meta["length"]["source_unit"] == "mm"
    volts = text.replace('length = "wire (mm)"', 'length = "pot (V)"')
    volts = volts.replace("[[runs]]", '[acquisition]\nsample_rate_hz = 1000\nduration_s = 4\n\n'
                          '[[acquisition.channels]]\nname = "table"\nrole = "table"\n\n'
                          '[[acquisition.channels]]\nname = "frame"\nrole = "frame"\n\n'
                          '[[acquisition.channels]]\nname = "length"\nrole = "length"\n'
                          "sensitivity_v_per_m = 100.0\noffset_v = 0.5\n\n[[runs]]")  # fmt: skip
    other = tmp_path / "v"
    (other / "rec").mkdir(parents=True)
    (other / "rec" / "adaptive.csv").write_bytes((tmp_path / "rec" / "adaptive.csv").read_bytes())
    campaign = load_campaign(write_campaign(other, volts, "old"))
    ingest_campaign(campaign, Layout(other))
    raw = read_raw_run(Layout(other).raw_run("old", "adaptive"))
    np.testing.assert_allclose(raw.channels["length"], length_mm / 1000, rtol=1e-9)
    assert raw.channel_meta["length"]["sensitivity_v_per_m"] == 100.0


def test_without_sensor_noise_the_matching_case_is_the_recorded_frame(tmp_path: Path) -> None:
    """Consistency without the noise: a policy run on a drifting virtual frame (k -20 % over
    the run), simulated from its recorded table and cable length, gives the recorded frame
    amplitude per interval to better than 0.1 % (the smoothed length and the virtual stand's
    chunk-wise held k(t) are all that differ); with the noise the per-cycle peaks of both are
    biased by it (tests above)."""
    text = (
        TEXT.replace("noise_rms_m_per_s2 = 0.02", "noise_rms_m_per_s2 = 0.0")
        .replace("spikes_per_s = 0.5", "spikes_per_s = 0.0")
        .replace(
            "window_s = 2.0", "window_s = 2.0\nstiffness_change = -0.2\nchange_duration_s = 12.0"
        )
    )
    campaign = load_campaign(write_campaign(tmp_path, text))
    layout = Layout(tmp_path)
    acquire(layout, campaign)
    simulate_campaign(campaign, layout, run_ids=["l-adapt"])
    process_campaign(campaign, layout)
    errors = pd.read_parquet(layout.errors("demo"))
    rows = errors[(errors["run"] == "l-adapt") & (errors["kind"] == "interval")]
    assert len(rows) == 5 and rows["error_pct"].max() < 0.1
    frame = rows["measured_m_s2"].to_numpy()
    assert frame[-1] < 0.8 * frame[0]  # the frame did drift away from the crank's 5 Hz
    assert read_raw_run(layout.sim_run("demo", "l-adapt")).meta["imposed_drift"] is not None
    # its frame drifted and ref's did not: no reduction against ref, and a word saying why
    metrics = pd.read_parquet(layout.metrics("demo")).set_index(["run", "channel"])
    adapt, tuned = metrics.loc[("l-adapt", "frame")], metrics.loc[("l020", "frame")]
    assert np.isnan(adapt["reduction_steady_pct"]) and np.isnan(adapt["reduction_peak_pct"])
    assert (
        "reduction: not computed against 'ref': the virtual stand's frame drifted in run "
        "'l-adapt' (stiffness -20 %)" in adapt["warnings"]
    )
    assert tuned["reduction_steady_pct"] > 0


def test_the_fft_savitzky_golay_is_scipys_filter() -> None:
    from scipy.signal import savgol_filter

    from pipeline.stages.measured_length import _savgol

    x = np.random.default_rng(2).standard_normal(20000).cumsum() * 1e-6 + 0.02
    for deriv in (0, 1, 2):
        want = savgol_filter(x, 101, 3, deriv=deriv, delta=1e-3, mode="interp")
        got = _savgol(x, 101, deriv, 1e-3)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9 * np.max(np.abs(want)))


def test_the_live_panel_shows_the_cable_length_in_cm(tmp_path: Path) -> None:
    from rich.console import Console

    from pipeline.acquire.base import Chunk
    from pipeline.acquire.controlled import controlled_source
    from pipeline.cli.acquire import RichRunDisplay
    from pipeline.stages.acquire import LiveStats

    campaign = load_campaign(write_campaign(tmp_path, TEXT))
    run = campaign.run("l-adapt")
    source = controlled_source(campaign, run, "virtual")
    display = RichRunDisplay(run, source)
    stats = LiveStats(display.names)
    stats.add(Chunk(np.array([[0.1, -0.2], [1.0, 2.0], [0.0200, 0.0136]])))
    display.samples, display.stats = 2, stats
    console = Console(width=100, record=True)
    console.print(display._render())
    text = console.export_text()
    assert "1.36 cm now" in text and "0.014" not in text  # not a peak in m/s^2
    assert "2.000" in text  # the frame's peak


def test_a_released_run_is_simulated_at_its_measured_still_length(tmp_path: Path) -> None:
    """A fixed run released at 4 s with a length sensor: its matching case holds the measured
    median length (the sensor's reading, not the campaign's length_m) and is released there."""
    text = TEXT.replace(ADAPTIVE, "").replace('reference = "ref"', 'reference = "ref"\n'
                                               "activation_s = 4.0")  # fmt: skip
    campaign = load_campaign(write_campaign(tmp_path, text))
    layout = Layout(tmp_path)
    acquire(layout, campaign)
    simulate_campaign(campaign, layout, run_ids=["l020"])
    meta = read_raw_run(layout.sim_run("demo", "l020")).meta
    assert meta["measured_length"]["used"] == "median (cable still)"
    assert meta["model"]["activation"]["activation_s"] == 4.0


def test_a_released_run_whose_cable_moved_has_no_matching_case(tmp_path: Path) -> None:
    """An ingested release test whose length channel moves by 6.4 mm: no matching case at one
    length pretends to match it; one error names the file, the run and the fix."""
    t = np.arange(4000) / 1000.0
    length_mm = 20.0 - 6.4 * np.clip(t - 1.0, 0.0, 0.5) / 0.5
    (tmp_path / "rec").mkdir()
    pd.DataFrame({"t": t, "a_g (g)": 0.04 * np.sin(2 * np.pi * 5 * t),
                  "a_f (g)": 0.1 * np.sin(2 * np.pi * 5 * t), "wire (mm)": length_mm}).to_csv(
        tmp_path / "rec" / "release.csv", index=False)  # fmt: skip
    text = (
        CAMPAIGN_TOML.split("[[runs]]")[0].replace(
            "[acquisition.virtual]", LENGTH + "\n[acquisition.virtual]"
        )
        + """
[[runs]]
id = "release"
length_m = 0.02
excitation_hz = 5.0
activation_s = 2.0
source = "../rec/release.csv"
time_column = "t"
columns = { table = "a_g (g)", frame = "a_f (g)", length = "wire (mm)" }
"""
    )
    from pipeline.stages.ingest import ingest_campaign

    campaign = load_campaign(write_campaign(tmp_path, text))
    layout = Layout(tmp_path)
    ingest_campaign(campaign, layout)
    with pytest.raises(DataError) as info:
        simulate_campaign(campaign, layout, run_ids=["release"])
    message = str(info.value)
    assert "release.parquet: run 'release' is released at activation_s = 2 s" in message
    assert "departs from its median by up to 6.4 mm" in message
    assert "remove activation_s" in message and not layout.sim_run("demo", "release").exists()
