"""The virtual stand: deterministic, chunk-size independent, and physically the model's stand."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import CAMPAIGN_TOML, write_campaign

from pipeline.acquire.virtual import ADC_BITS, G_M_S2, CrankTable, VirtualSource
from pipeline.config import load_campaign
from pipeline.layout import Layout
from pipeline.model import StandParameters, simulate_base, transmissibility
from pipeline.stages.acquire import acquire
from pipeline.store import read_raw_run

QUIET = CAMPAIGN_TOML.replace("noise_rms_m_per_s2 = 0.02", "noise_rms_m_per_s2 = 0.0").replace(
    "spikes_per_s = 0.5", "spikes_per_s = 0.0"
)


def _campaign(tmp_path: Path, text: str = CAMPAIGN_TOML, **replacements: str):
    for old, new in replacements.items():
        text = text.replace(old, new)
    return load_campaign(write_campaign(tmp_path, text))


def _all(source: VirtualSource) -> np.ndarray:
    source.start()
    parts = []
    while (chunk := source.read()) is not None:
        parts.append(chunk.data)
    return np.concatenate(parts, axis=1)


def test_deterministic_per_seed_and_run_and_chunk_size_independent(tmp_path: Path) -> None:
    campaign = _campaign(tmp_path)
    run = campaign.run("l020")
    first = _all(VirtualSource(campaign, run))
    assert first.shape == (2, 4000)
    np.testing.assert_array_equal(first, _all(VirtualSource(campaign, run)))
    np.testing.assert_array_equal(first, _all(VirtualSource(campaign, run, chunk=37)))
    other_run = _all(VirtualSource(campaign, campaign.run("ref")))
    assert not np.allclose(first[0], other_run[0])
    reseeded = _campaign(tmp_path / "b", **{"seed = 1": "seed = 2"})
    assert not np.allclose(first[0], _all(VirtualSource(reseeded, reseeded.run("l020")))[0])


def _fit(signal: np.ndarray, t_s: np.ndarray, frequency_hz: float) -> complex:
    """Complex amplitude of the component at frequency_hz (least squares, with an offset)."""
    w = 2 * math.pi * frequency_hz
    basis = np.column_stack([np.cos(w * t_s), np.sin(w * t_s), np.ones_like(t_s)])
    (c, s, _), *_ = np.linalg.lstsq(basis, signal, rcond=None)
    return complex(c, -s)


@pytest.mark.parametrize(
    ("pendulum", "length_m", "frequency_hz"),
    [("absent", None, 5.0), ("free", 0.02, 5.0), ("free", 0.05, 4.2), ("locked", None, 6.0)],
)
def test_frame_response_matches_model_transmissibility(
    tmp_path: Path, pendulum: str, length_m: float | None, frequency_hz: float
) -> None:
    campaign = _campaign(tmp_path, QUIET, **{"duration_s = 4": "duration_s = 12"})
    run = dataclasses.replace(
        campaign.run("l020"), pendulum=pendulum, length_m=length_m, excitation_hz=frequency_hz
    )
    table = CrankTable(0.383, frequency_hz, rod_ratio=0.0, wobble=0.0, phase_rad=0.3)
    data = _all(VirtualSource(campaign, run, table=table))
    t_s = np.arange(data.shape[1]) / 1000.0
    steady = t_s >= 8.0
    ratio = _fit(data[1, steady], t_s[steady], frequency_hz) / _fit(
        data[0, steady], t_s[steady], frequency_hz
    )
    params = StandParameters(**dataclasses.asdict(campaign.stand))
    expected = transmissibility(params, length_m, frequency_hz, pendulum=pendulum)[0]
    assert abs(ratio - expected) / abs(expected) < 5e-4  # first-order hold: (w dt)^2 / 12


def test_activation_locks_then_releases_the_pendulum(tmp_path: Path) -> None:
    campaign = _campaign(tmp_path, QUIET)
    run = dataclasses.replace(campaign.run("l020"), activation_s=1.5)
    data = _all(VirtualSource(campaign, run))
    params = StandParameters(**dataclasses.asdict(campaign.stand))
    locked = simulate_base(params, None, data[0], 1000.0, pendulum="locked").frame_accel_m_s2
    free = simulate_base(params, 0.02, data[0], 1000.0, pendulum="free").frame_accel_m_s2
    lsb = 2 * 30 * G_M_S2 / 2**ADC_BITS
    before, after = slice(0, 1500), slice(2500, 4000)
    np.testing.assert_allclose(data[1, before], locked[before], atol=2 * lsb)
    assert np.max(np.abs(data[1, after] - locked[after])) > 0.1  # released: not locked any more
    assert np.max(np.abs(data[1, after] - free[after])) > 0.01  # but started later than t = 0


def test_crank_table_has_the_slider_crank_harmonic() -> None:
    table = CrankTable(1.0, 5.0, rod_ratio=0.1, wobble=0.0)
    t_s = np.arange(10_000) / 1000.0
    a = table(t_s)
    assert abs(_fit(a, t_s, 5.0)) == pytest.approx(1.0, rel=1e-6)
    assert abs(_fit(a, t_s, 10.0)) == pytest.approx(0.1, rel=1e-6)
    # the wobble moves the crank's instantaneous frequency by +-0.4 %
    wobbly = CrankTable(1.0, 5.0, wobble=0.004, wobble_hz=0.3)
    x = wobbly(np.arange(40_000) / 4000.0)
    crossings = np.flatnonzero(np.diff(np.sign(x)) > 0)
    periods_s = np.diff(crossings) / 4000.0
    assert periods_s.min() < 0.2 < periods_s.max()
    assert np.all(np.abs(periods_s - 0.2) < 0.2 * 0.006)


def test_noise_spikes_quantisation_and_clipping(tmp_path: Path) -> None:
    text = CAMPAIGN_TOML.replace("spikes_per_s = 0.5", "spikes_per_s = 5.0").replace(
        'name = "frame"\nrole = "frame"', 'name = "frame"\nrole = "frame"\nrange_g = 0.2'
    )
    campaign = _campaign(tmp_path, text, **{"duration_s = 4": "duration_s = 20"})
    source = VirtualSource(campaign, campaign.run("ref"))
    source.start()
    chunks = []
    while (chunk := source.read()) is not None:
        chunks.append(chunk)
    data = np.concatenate([c.data for c in chunks], axis=1)
    table = data[0]
    lsb = 2 * 30 * G_M_S2 / 2**ADC_BITS
    np.testing.assert_allclose(table / lsb, np.round(table / lsb), atol=1e-6)
    spikes = np.abs(table) > 0.4 * G_M_S2
    assert 60 <= np.count_nonzero(spikes) <= 140  # Poisson, mean 100 over 20 s
    clean = table[~spikes]
    residual = clean - _fit_wave(clean, source, ~spikes)
    assert np.std(residual) == pytest.approx(0.02, rel=0.1)
    frame_range = 0.2 * G_M_S2  # the absent-pendulum frame swings about 4.8 m/s^2: clips
    assert data[1].max() < frame_range and data[1].max() > frame_range - 1e-3
    assert all(1 in c.overloaded for c in chunks[20:])
    assert not any(0 in c.overloaded for c in chunks)


@pytest.mark.parametrize("reads_per_s", [1, 10, 7])
def test_raw_file_bytes_do_not_depend_on_the_read_size(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, reads_per_s: int
) -> None:
    """The journal's reads are joined into row groups of a fixed size, so an unpaced run (a
    second per read) writes the same raw file as one read at the hardware's ten a second."""
    import pipeline.acquire.recorder as recorder
    import pipeline.stages.acquire as stage
    import pipeline.store as store

    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")
    monkeypatch.setattr(recorder, "ROW_GROUP_ROWS", 1500)  # several row groups in 4 s at 1 kHz
    monkeypatch.setattr(store, "ROW_GROUP_ROWS", 1500)
    files = {}
    for reads in (reads_per_s, 10):
        monkeypatch.setattr(stage, "UNPACED_READS_PER_S", reads)
        root = tmp_path / f"reads-{reads}"
        campaign = _campaign(root)
        acquire(Layout(root), campaign, run_ids=["l020"])
        files[reads] = Layout(root).raw_run("demo", "l020").read_bytes()
    assert files[reads_per_s] == files[10]


def _fit_wave(clean: np.ndarray, source: VirtualSource, keep: np.ndarray) -> np.ndarray:
    t_s = (np.arange(keep.size) / source.actual_rate_hz)[keep]
    return source.table(t_s)


def test_virtual_stage_records_every_run_with_overload_metadata(tmp_path: Path) -> None:
    text = CAMPAIGN_TOML.replace(
        'name = "frame"\nrole = "frame"', 'name = "frame"\nrole = "frame"\nrange_g = 0.2'
    )
    campaign = _campaign(tmp_path, text)
    layout = Layout(tmp_path)
    summary = acquire(layout, campaign)
    assert [r.run_id for r in summary.recorded] == ["ref", "l020"]
    ref = read_raw_run(layout.raw_run("demo", "ref"))
    # unpaced, the virtual stand reads a second at a time: the frame clips in each of the 4
    assert ref.meta["overloads"]["frame"]["chunks"] == 4
    assert ref.meta["overloads"]["frame"]["first_time_s"] < 1.0
    assert any("overloaded" in w for w in ref.meta["warnings"])
    assert ref.meta["source"]["kind"] == "virtual" and ref.meta["status"] == "complete"
    assert ref.channel_meta["frame"]["range_g"] == 0.2
    again = acquire(layout, campaign)
    assert again.recorded == [] and len(again.skipped) == 2


@pytest.mark.parametrize("pendulum", ["free", "locked"])
def test_stepper_blocks_equal_the_whole_signal_solution(pendulum: str) -> None:
    from pipeline.model.solve_lti import propagate_sampled, state_space
    from pipeline.model.stepper import SampledStepper

    params = StandParameters(0.7, 0.1, 690.8723, 1.759292, 3.543558e-4)
    a, b = state_space(params, 0.03, kind="base", pendulum=pendulum)
    rng = np.random.default_rng(3)
    u = rng.standard_normal(5000)
    s0 = rng.standard_normal(a.shape[0]) * 1e-3
    whole, _ = propagate_sampled(a, b, u, 1e-3, initial_state=s0)
    stepper = SampledStepper(a, b, 1e-3, s0)
    cuts = np.sort(rng.choice(np.arange(1, 5000), size=40, replace=False))
    parts = [stepper.step(block) for block in np.split(u, cuts)]
    np.testing.assert_allclose(np.concatenate(parts, axis=1), whole, rtol=0, atol=1e-12)
    # the state after the last block, given the next input, continues the same solution
    longer, _ = propagate_sampled(a, b, np.append(u, 0.5), 1e-3, initial_state=s0)
    np.testing.assert_allclose(stepper.state_at(0.5), longer[:, -1], rtol=0, atol=1e-12)
