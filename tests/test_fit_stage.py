"""Fitting recovers the stand parameters of virtual-like runs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import CAMPAIGN_TOML, write_campaign
from test_process_stage import make_runs

from pipeline.config import load_campaign
from pipeline.errors import StageError
from pipeline.stages.fit import fit_campaign
from pipeline.stages.process import process_campaign

TRUE = {
    "frame_stiffness_n_per_m": 690.8723,
    "frame_damping_n_s_per_m": 1.759292,
    "pendulum_damping_n_m_s": 3.543558e-4,
}
SERIES = (
    CAMPAIGN_TOML.replace("duration_s = 4", "duration_s = 20").replace(
        "steady_window_s = 2.0", "steady_window_s = 5.0"
    )
    + '\n[[runs]]\nid = "l050"\nlength_m = 0.05\nexcitation_hz = 5.0\nreference = "ref"\n'
    + '\n[[runs]]\nid = "l070"\nlength_m = 0.07\nexcitation_hz = 5.0\nreference = "ref"\n'
)
# stated tolerances for 20 s runs with 0.02 m/s^2 noise: k 0.1 %, c 2 %, c_p 2 %
TOLERANCE = {"frame_stiffness_n_per_m": 0.001, "frame_damping_n_s_per_m": 0.02,
             "pendulum_damping_n_m_s": 0.02}  # fmt: skip


def _perturbed(text: str) -> str:
    return (
        text.replace("690.8723", "720.0")
        .replace("1.759292", "2.6")
        .replace("3.543558e-4", "1.0e-3")
    )


@pytest.fixture(scope="module")
def processed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("fit")
    campaign, layout, _ = make_runs(root, SERIES)
    process_campaign(campaign, layout)
    return root


@pytest.mark.parametrize("method", ["stepwise", "joint"])
def test_fit_recovers_known_parameters(processed: Path, method: str) -> None:
    from pipeline.layout import Layout

    start = load_campaign(write_campaign(processed, _perturbed(SERIES), name="start"))
    doc = fit_campaign(start, Layout(processed), method)
    for key, truth in TRUE.items():
        assert doc["stand"][key] == pytest.approx(truth, rel=TOLERANCE[key]), key
        # the stated uncertainty is honest: the error is within four of them
        assert 0 < doc["uncertainty"][key] < TOLERANCE[key] * truth
        assert abs(doc["stand"][key] - truth) < 4 * doc["uncertainty"][key]
    assert doc["stand"]["frame_mass_kg"] == 0.7  # weighed, not fitted
    assert doc["method"] == method
    assert doc["runs_used"] == ["l020", "l050", "l070", "ref"]
    freq = doc["derived"]["frame_frequency_hz"]
    assert freq["value"] == pytest.approx(5.0, rel=0.003)
    written = json.loads(Layout(processed).fitted_parameters("demo").read_text())
    assert written["stand"] == doc["stand"]
    from pipeline.model import StandParameters

    StandParameters(**written["stand"])  # what simulate does with it


def test_fit_without_metrics_or_transmissibility(tmp_path: Path) -> None:
    from pipeline.errors import DataError
    from pipeline.layout import Layout

    campaign = load_campaign(write_campaign(tmp_path))
    with pytest.raises(DataError, match="run the stage that produces it first"):
        fit_campaign(campaign, Layout(tmp_path))
    no_table = CAMPAIGN_TOML.replace(
        'name = "table"\nrole = "table"', 'name = "table"\nrole = "other"'
    )
    campaign, layout, _ = make_runs(tmp_path, no_table)
    process_campaign(campaign, layout)
    with pytest.raises(StageError, match="no run with a damper setting"):
        fit_campaign(campaign, layout)


def test_time_history_fit_recovers_known_parameters(processed: Path) -> None:
    from pipeline.layout import Layout

    start = load_campaign(write_campaign(processed, _perturbed(SERIES), name="start"))
    doc = fit_campaign(start, Layout(processed), "time")
    assert doc["method"] == "time"
    for key, truth in TRUE.items():
        assert doc["stand"][key] == pytest.approx(truth, rel=TOLERANCE[key]), key
        # within four uncertainties, plus the first-order-hold discretisation (1e-4)
        assert abs(doc["stand"][key] - truth) < 4 * doc["uncertainty"][key] + 1e-4 * truth
    assert set(doc["start"]) == set(TRUE)
    assert doc["uncertainty_note"].startswith("lower bounds")


def test_white_noise_level_is_read_off_a_recording_beside_its_signal() -> None:
    from pipeline.stages.fit_time import white_noise_std

    fs, rng = 12_800.0, np.random.default_rng(7)
    t = np.arange(round(60 * fs)) / fs
    signal = 5.0 * np.sin(2 * np.pi * 5.0 * t) + 0.8 * np.sin(2 * np.pi * 15.0 * t)
    x = signal + rng.normal(0.0, 0.02, t.size)
    x[::5000] += 3.0  # spikes left in: a robust scale
    assert white_noise_std(x) == pytest.approx(0.02, rel=0.02)


def test_bootstrap_uncertainties_cover_the_truth_and_exceed_the_lower_bounds(
    processed: Path,
) -> None:
    """The time fit's bootstrap: the stand's true values lie within three of its standard
    uncertainties, which are at least the Jacobian's lower bounds; seeded, so reproducible."""
    from pipeline.layout import Layout

    start = load_campaign(write_campaign(processed, _perturbed(SERIES), name="start"))
    doc = fit_campaign(start, Layout(processed), "time", bootstrap=12)
    boot = doc["bootstrap"]
    assert boot["refits"] == 12 and doc["uncertainty_note"].startswith("parametric bootstrap")
    for run, level in boot["noise_m_s2"].items():  # the virtual-like runs carry 0.02 m/s^2
        assert level["frame"] == pytest.approx(0.02, rel=0.1), run
    for key, truth in TRUE.items():
        sigma = doc["uncertainty"][key]
        assert sigma >= boot["jacobian_uncertainty"][key], key
        assert abs(doc["stand"][key] - truth) < 3 * sigma, key
    for item in doc["derived"].values():
        assert item["std"] > 0
    again = fit_campaign(start, Layout(processed), "time", bootstrap=12)
    assert again["uncertainty"] == doc["uncertainty"]


def test_bootstrap_is_for_the_time_method_only(processed: Path) -> None:
    from pipeline.errors import ConfigError
    from pipeline.layout import Layout

    campaign = load_campaign(processed / "campaigns" / "demo.toml")
    with pytest.raises(ConfigError, match="time method only"):
        fit_campaign(campaign, Layout(processed), "stepwise", bootstrap=5)
    with pytest.raises(ConfigError, match="at least 2 refits"):
        fit_campaign(campaign, Layout(processed), "time", bootstrap=1)


def test_a_salvaged_run_is_left_out_of_the_time_history_fit(
    processed: Path, tmp_path: Path
) -> None:
    """The clean file of a run with gaps holds its longest intact stretch, which may start
    after a gap, mid-motion: the time-history fit (the model from rest) leaves it out."""
    import shutil

    import pyarrow.parquet as pq

    from pipeline.layout import Layout
    from pipeline.stages.fit_time import histories
    from pipeline.store import RunWriter, read_run_schema, read_table

    root = tmp_path / "copy"
    shutil.copytree(processed, root)
    layout = Layout(root)
    campaign = load_campaign(root / "campaigns" / "demo.toml")
    metrics = read_table(layout.metrics("demo"))
    assert "l050" in [h.run for h in histories(campaign, layout, metrics)]
    path = layout.clean_run("demo", "l050")
    meta, fields = read_run_schema(path)
    meta["gaps"] = [{"after_sample": 100, "samples_lost": 50, "start_s": 0.1, "end_s": 0.15,
                     "journal_bytes": [0, 1]}]  # fmt: skip
    table = pq.read_table(path)
    names = [n for n in table.column_names if n != "time_s"]
    channels = [n for n in names if not n.endswith("_outlier")]
    extra = {n: table.schema.field(n).type for n in names if n.endswith("_outlier")}
    with RunWriter(path, channels, fields, meta, replace=True, extra_columns=extra) as writer:
        writer.write({n: table.column(n).to_numpy() for n in table.column_names})
    runs = [h.run for h in histories(campaign, layout, metrics)]
    assert "l050" not in runs and "l020" in runs
