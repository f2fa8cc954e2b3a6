"""The adaptive study through ``aptmd simulate``: its files, tables and numbers."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from pipeline.cli import app
from pipeline.store import read_table
from tests.conftest import CAMPAIGN_TOML, write_campaign

STUDY = """
[[studies]]
kind = "adaptive"
duration_s = 20.0
sample_rate_hz = 250.0
chunk_s = 0.2
excitation = "follow"
stiffness_change = -0.2
change_duration_s = 20.0
steady_window_s = 5.0
intervals = 5
fixed_lengths_m = [0.02]
robustness_samples = 2
"""


@pytest.fixture(scope="module")
def root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A campaign with the adaptive study, simulated once for the tests of this module."""
    tmp_path = tmp_path_factory.mktemp("adaptive")
    write_campaign(tmp_path, CAMPAIGN_TOML + STUDY)
    result = CliRunner().invoke(app, ["--root", str(tmp_path), "simulate", "demo", "--run", "ref"])
    assert result.exit_code == 0, result.output  # --run: studies skipped
    assert not (tmp_path / "processed" / "demo" / "studies").exists()
    result = CliRunner().invoke(app, ["--root", str(tmp_path), "simulate", "demo"])
    assert result.exit_code == 0, result.output
    return tmp_path


def test_the_adaptive_study_writes_its_tables(root: Path) -> None:
    folder = root / "processed" / "demo" / "studies" / "adaptive"
    metrics = read_table(folder / "metrics.parquet").set_index("policy")
    names = ["none", "nominal", "best-fixed", "oracle", "peak-picking", "zero-crossing",
             "fixed-2cm"]  # fmt: skip
    assert list(metrics.index) == names
    for name in names:
        series = read_table(folder / f"policy-{name}.parquet")
        assert {"time_s", "frame_m_s2", "commanded_length_m", "length_m", "identified_hz",
                "excitation_hz", "frame_hz"} <= set(series.columns)  # fmt: skip
        assert len(series) == 20 * 250 + 1
    # every damper beats no damper by far; the search beats the nominal design on its objective
    assert (metrics.drop("none")["vs_none_pct"] > 50).all()
    assert metrics.loc["best-fixed", "rms_m_s2"] <= metrics.loc["nominal", "rms_m_s2"] + 1e-12
    # the oracle and the controllers move the cable; fixed lengths do not
    assert metrics.loc["oracle", "cable_travel_m"] > 1e-3
    assert metrics.loc["fixed-2cm", "cable_travel_m"] == 0.0
    assert math.isnan(metrics.loc["nominal", "retune_s"])
    # the controllers end near the oracle's length (the drifted frame calls for ~1.57 cm)
    for name in ("peak-picking", "zero-crossing"):
        assert (
            abs(metrics.loc[name, "final_length_m"] - metrics.loc["oracle", "final_length_m"])
            < 5e-4
        )
    series = read_table(folder / "policy-peak-picking.parquet")
    identified = series["identified_hz"].to_numpy()[-1]
    # a 4 s window updated each second lags the falling frequency by about 3 s (0.03 Hz/s)
    assert abs(identified - series["frame_hz"].to_numpy()[-1]) < 0.12
    intervals = read_table(folder / "intervals.parquet")
    assert len(intervals) == 5 * len(names)
    robustness = read_table(folder / "robustness.parquet")
    assert sorted(robustness["sample"].unique()) == [0, 1]
    factors = robustness.groupby("sample")["stiffness_factor"].first().to_numpy()
    assert np.all(np.abs(factors - 1) <= 0.1) and np.ptp(factors) > 0
    assert len(read_table(folder / "search.parquet")) >= 5


def test_a_bad_study_key_is_one_error_line(tmp_path: Path) -> None:
    write_campaign(tmp_path, CAMPAIGN_TOML + STUDY.replace("chunk_s = 0.2", "chunk_s = 'fast'"))
    result = CliRunner().invoke(app, ["--root", str(tmp_path), "simulate", "demo"])
    assert result.exit_code == 1
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: ")
    assert "studies[0].chunk_s = 'fast': must be a finite number" in lines[0]
    assert not (tmp_path / "processed" / "demo" / "studies").exists()


def test_the_report_has_the_adaptive_section(root: Path) -> None:
    from pipeline.config import load_campaign
    from pipeline.layout import Layout
    from pipeline.report.render import render_html

    campaign = load_campaign(root / "campaigns" / "demo.toml")
    from test_report_fixtures import drawn_context

    context = drawn_context(campaign, Layout(root))
    html = render_html(context)
    assert '<section id="adaptive">' in html and "<h2>Adaptive retuning</h2>" in html
    for key in ("adaptive-length", "adaptive-response", "adaptive-intervals",
                "adaptive-robustness"):  # fmt: skip
        assert f'id="fig-{key}"' in html
    assert 'id="table-adaptive"' in html and 'id="table-adaptive-robustness"' in html
    # the summary sentence states the margin of the metrics table
    metrics = read_table(root / "processed/demo/studies/adaptive/metrics.parquet")
    rows = metrics.set_index("policy")
    best = max(("peak-picking", "zero-crossing"), key=lambda n: rows.loc[n, "vs_best_fixed_pct"])
    margin = rows.loc[best, "vs_best_fixed_pct"]
    sentence = context["adaptive"][0].summary
    assert f"{abs(margin):.1f} %" in sentence and sentence in html
    assert ("beats" if margin > 0 else "does not beat") in sentence
    # every axis of the section's figures is labelled
    for view in context["adaptive"]:
        for item in view.items:
            for x, y in getattr(item, "axis_labels", []):
                assert x and y, item.key


def test_the_study_files_are_the_same_bytes_when_simulated_again(root: Path) -> None:
    """``aptmd run --check`` compares them: nothing in them may depend on the clock."""
    folder = root / "processed" / "demo" / "studies" / "adaptive"
    before = {p.name: p.read_bytes() for p in sorted(folder.iterdir())}
    again = CliRunner().invoke(app, ["--root", str(root), "simulate", "demo"])
    assert again.exit_code == 0, again.output
    after = {p.name: p.read_bytes() for p in sorted(folder.iterdir())}
    assert before.keys() == after.keys()
    assert [name for name in before if before[name] != after[name]] == []
