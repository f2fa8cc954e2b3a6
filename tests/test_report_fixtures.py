"""Small stores for the report tests: raw, cleaned and simulated runs, metrics and error tables
written through ``pipeline.store`` exactly as the processing and simulation stages do.

The signals are closed-form (a sine table, a frame response settling exponentially onto a sine)
so that the numbers the report must show are known in advance.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.config import Campaign, load_campaign
from pipeline.layout import Layout
from pipeline.store import channel_metadata, run_metadata, write_run, write_table

# Steady frame amplitude (m/s^2) per run id of the conftest campaign, and the transient's time
# constant (s).
FRAME_AMPLITUDE = {"ref": 4.8, "l020": 1.9}
TAU_S = 0.15
START = "2025-03-04T10:20:30Z"


def _signals(campaign, run, n: int, fs: float, seed: int):
    t = np.arange(n) / fs
    f = run.excitation_hz or 5.0
    table = campaign.table_amplitude_m_s2(run) * np.sin(2 * np.pi * f * t)
    amp = FRAME_AMPLITUDE.get(run.id, 3.0)
    rise = 1.0 - np.exp(-np.maximum(t - run.activation_s, 0.0) / TAU_S)
    frame = amp * np.sin(2 * np.pi * f * t - 0.3) * (0.3 + 0.7 * rise)
    frame += np.random.default_rng(seed).normal(0.0, 0.01, n)
    return t, {"table": table, "frame": frame}


def _meta(campaign, run, *, status="complete", warnings=(), fs=1000.0):
    return run_metadata(
        campaign,
        run,
        source={"kind": "virtual", "seed": 1},
        status=status,
        requested_hz=fs,
        actual_hz=fs,
        start_time=START,
        warnings=list(warnings),
    )


def write_raw(layout, campaign, run, *, status="complete", duration_s=None, warnings=()):
    fs = campaign.acquisition.sample_rate_hz
    n = round((duration_s or campaign.acquisition.duration_s) * fs)
    t, ch = _signals(campaign, run, n, fs, seed=len(run.id))
    cmeta = {c.name: channel_metadata(c) for c in campaign.acquisition.channels}
    meta = _meta(campaign, run, status=status, warnings=warnings, fs=fs)
    write_run(layout.raw_run(campaign.id, run.id), t, ch, cmeta, meta, replace=True)
    flags = {f"{k}_outlier": np.zeros(n, dtype=bool) for k in ch}
    flags["frame_outlier"][::997] = True
    clean_meta = dict(meta)
    clean_meta["processing"] = {"cleaning": {k: _spec(campaign, k, ch[k]) for k in ch}}
    write_run(layout.clean_run(campaign.id, run.id), t, ch, cmeta, clean_meta, replace=True,
              extra=flags)  # fmt: skip
    return t, ch


def _spec(campaign, name, x):
    """The cleaning spec the process stage would store for this channel."""
    from pipeline.signal.cleaning import plan_cleaning

    fs = campaign.acquisition.sample_rate_hz
    spec, _ = plan_cleaning(campaign.processing, fs, x.size, x, 0, None)
    return spec.as_metadata()


def write_sim(layout, campaign, run, t, ch, scale: float = 1.05):
    cmeta = {c.name: channel_metadata(c) for c in campaign.acquisition.channels}
    meta = _meta(campaign, run)
    meta.update({"equations": "correct", "solver": "exact-discretisation", "tolerance": 1e-10})
    sim = {"table": ch["table"], "frame": ch["frame"] * scale}
    states = {k: np.zeros_like(t) for k in ("x_m", "phi_rad", "xd_m_s", "phid_rad_s")}
    write_run(layout.sim_run(campaign.id, run.id), t, sim, cmeta, meta, replace=True, extra=states)


STUDY_TOML = """
[[studies]]
kind = "activation"
length_m = 0.02
excitation_hz = 5.0
activation_s = [0.0, 2.0]
duration_s = 4.0
"""


def write_study(layout, campaign) -> None:
    """The activation study as the simulate stage writes it: one run-format file per
    activation time (``activation_s`` in the metadata) and a spectra table."""
    study = campaign.studies[0]
    fs = campaign.acquisition.sample_rate_hz
    t = np.arange(round(study.duration_s * fs)) / fs
    cmeta = {c.name: channel_metadata(c) for c in campaign.acquisition.channels}
    folder = layout.study_dir(campaign.id, "activation")
    rows = []
    for t0 in study.activation_s:
        frame = np.where(t < t0, 4.8, 1.9) * np.sin(2 * np.pi * 5.0 * t)
        meta = _meta(campaign, campaign.runs[0])
        meta.update(activation_s=t0, study={"index": 0, "activation_s": t0})
        channels = {"table": 0.383 * np.sin(2 * np.pi * 5.0 * t), "frame": frame}
        write_run(folder / f"t0-{t0:g}s.parquet", t, channels, cmeta, meta, replace=True)
        f = np.fft.rfftfreq(t.size, 1 / fs)
        amp = 2 * np.abs(np.fft.rfft(frame * np.hanning(t.size))) / np.hanning(t.size).sum()
        rows.append(pd.DataFrame({"activation_s": t0, "frequency_hz": f, "amplitude_m_s2": amp}))
    write_table(folder / "spectra.parquet", pd.concat(rows, ignore_index=True))


def metrics_frame(campaign) -> pd.DataFrame:
    rows = []
    ref_amp = FRAME_AMPLITUDE["ref"]
    for i, run in enumerate(campaign.runs):
        amp = FRAME_AMPLITUDE.get(run.id, 3.0)
        for channel in campaign.acquisition.channels:
            frame = channel.role == "frame"
            a = amp if frame else campaign.table_amplitude_m_s2(run)
            reduce = frame and run.reference is not None
            rows.append(
                {
                    "run": run.id,
                    "channel": channel.name,
                    "role": channel.role,
                    "length_m": run.length_m,
                    "excitation_hz": run.excitation_hz,
                    "excitation_hz_measured": 5.0123 + 0.001 * i,
                    "peak_m_s2": a * 1.0314,
                    "steady_peak_m_s2": a * 1.004,
                    "steady_amplitude_m_s2": a,
                    "rms_m_s2": a / np.sqrt(2),
                    "settling_time_s": 0.4567 + 0.01 * i if frame else np.nan,
                    "outliers": 5 if frame else 0,
                    "reference": run.reference,
                    "reduction_peak_pct": 100 * (1 - amp / ref_amp) + 1.234 if reduce else np.nan,
                    "reduction_steady_pct": 100 * (1 - amp / ref_amp) if reduce else np.nan,
                    "transmissibility": a / campaign.table_amplitude_m_s2(run),
                    "model_error_pct": 4.321 + i if frame else np.nan,
                    "model_nrmse_pct": 7.5 + i if frame else np.nan,
                    "warnings": "steady window shorter than asked" if run.id == "ref" else "",
                }
            )
    return pd.DataFrame(rows)


def errors_frame(campaign, windows: int = 4, duration_s: float = 4.0) -> pd.DataFrame:
    rows = [
        {"run": "ref", "channel": "frame", "kind": "steady_nrmse", "interval": 0, "error_pct": 99.0}
    ]
    for i, run in enumerate(campaign.runs):
        for k in range(windows):
            rows.append(
                {
                    "run": run.id,
                    "channel": "frame",
                    "kind": "interval",
                    "interval": k,
                    "start_s": k * duration_s / windows,
                    "end_s": (k + 1) * duration_s / windows,
                    "error_pct": 2.0 + i + 0.5 * k,
                }
            )
    return pd.DataFrame(rows)


def build_store(
    campaign_path: Path,
    *,
    raw: bool = True,
    sim: bool = True,
    tables: bool = True,
    fitted: bool = False,
) -> tuple:
    """Write a complete (or partial) store for the campaign; return (campaign, layout)."""
    campaign = load_campaign(campaign_path)
    layout = Layout(campaign_path.parent.parent)
    for run in campaign.runs:
        if not raw:
            break
        t, ch = write_raw(layout, campaign, run)
        if sim:
            write_sim(layout, campaign, run, t, ch)
    if campaign.studies and raw:
        write_study(layout, campaign)
    if tables:
        metrics = metrics_frame(campaign)
        write_table(layout.metrics(campaign.id), metrics)
        metrics.to_csv(layout.metrics(campaign.id).with_suffix(".csv"), index=False)
        write_table(layout.errors(campaign.id), errors_frame(campaign))
    if fitted:
        stand = dict(vars(campaign.stand))
        stand.update(frame_stiffness_n_per_m=701.5, frame_damping_n_s_per_m=1.81)
        doc = {
            "schema": "aptmd-fitted-parameters/1",
            "method": "stepwise",
            "data": "frame/table transmissibility at the measured excitation frequency",
            "stand": stand,
            "fitted": ["frame_stiffness_n_per_m", "frame_damping_n_s_per_m"],
            "uncertainty": {"frame_stiffness_n_per_m": 3.2, "frame_damping_n_s_per_m": 0.07},
            "runs_used": ["l020", "ref"],
            "derived": {"frame_frequency_hz": {"value": 5.0377, "std": 0.0115}},
        }
        path = layout.fitted_parameters(campaign.id)
        path.write_text(json.dumps(doc))
    return campaign, layout


@pytest.fixture
def store(campaign_file: Path) -> tuple:
    """The conftest campaign with raw, cleaned and simulated runs, metrics and errors."""
    return build_store(campaign_file)


@pytest.fixture(scope="module")
def shared_store(tmp_path_factory: pytest.TempPathFactory) -> tuple:
    """Like ``store``, built once per test module: for tests that only read it."""
    from conftest import CAMPAIGN_TOML, write_campaign

    root = tmp_path_factory.mktemp("report")
    return build_store(write_campaign(root, CAMPAIGN_TOML + STUDY_TOML))


def drawn_context(campaign: Campaign, layout: Layout) -> dict:
    """The report's context after its figures are drawn, as ``aptmd report`` builds it."""
    from pipeline.report.context import build_context
    from pipeline.report.figure_files import draw_figures

    draw_figures(campaign, layout)
    return build_context(campaign, layout)


@pytest.fixture(scope="module")
def shared_context(shared_store: tuple) -> dict:
    return drawn_context(*shared_store)


@pytest.fixture(scope="module")
def shared_html(shared_context: dict) -> str:
    from pipeline.report.render import render_html

    return render_html(shared_context)


def test_fixture_store_is_readable(store) -> None:
    from pipeline.store import read_raw_run, read_table

    campaign, layout = store
    raw = read_raw_run(layout.raw_run(campaign.id, "l020"))
    assert raw.meta["status"] == "complete"
    assert set(raw.channels) == {"table", "frame"}
    assert len(read_table(layout.metrics(campaign.id))) == 4
