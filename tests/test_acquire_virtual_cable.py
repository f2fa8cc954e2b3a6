"""The virtual stand with a policy retuning its cable while the run records."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import CAMPAIGN_TOML, write_campaign

from pipeline.acquire.recorder import record_run
from pipeline.acquire.virtual import VirtualSource
from pipeline.acquire.virtual_cable import controlled_virtual_source
from pipeline.adaptive.actuator import Actuator
from pipeline.adaptive.policies import FixedLength, PeakPicking
from pipeline.config import load_campaign
from pipeline.layout import Layout
from pipeline.store import read_raw_run

QUIET = (
    CAMPAIGN_TOML.replace("noise_rms_m_per_s2 = 0.02", "noise_rms_m_per_s2 = 0.0")
    .replace("spikes_per_s = 0.5", "spikes_per_s = 0.0")
    .replace("duration_s = 4", "duration_s = 12")
)


def _all(source) -> np.ndarray:
    source.start()
    parts = []
    while (chunk := source.read()) is not None:
        parts.append(chunk.data)
    source.close()
    return np.concatenate(parts, axis=1)


def test_a_held_cable_gives_the_plain_virtual_stand(tmp_path: Path) -> None:
    campaign = load_campaign(write_campaign(tmp_path, QUIET))
    run = campaign.run("l020")
    plain = _all(VirtualSource(campaign, run))
    held = _all(controlled_virtual_source(campaign, run, FixedLength(0.02), Actuator()))
    scale = np.max(np.abs(plain[1]))
    # the same stand through the variable-length solver at a constant length (ADC steps apart)
    assert np.max(np.abs(held - plain)) < 1e-6 * scale + 2 * 60 * 9.81 / 2**24


def test_peak_picking_retunes_the_virtual_cable_and_the_run_records(tmp_path: Path) -> None:
    campaign = load_campaign(write_campaign(tmp_path, QUIET))
    run = campaign.run("l020")
    source = controlled_virtual_source(
        campaign, run, PeakPicking(update_s=1.0, window_s=4.0), Actuator(), chunk=100
    )
    result = record_run(Layout(tmp_path), campaign, run, source)
    assert result.status == "complete"
    raw = read_raw_run(Layout(tmp_path).raw_run("demo", "l020"))
    assert raw.meta["source"]["policy"]["policy"] == "PeakPicking"
    # the crank at 5 Hz is identified, and the cable goes from 2 cm to the 5 Hz length, 1.36 cm
    _, length, identified = source.commands[-1]
    assert identified == pytest.approx(5.0, abs=0.05)
    assert length == pytest.approx(0.0136, abs=3e-4)
    produced = np.concatenate(source.output.structure.length_m)
    assert produced.size == 12 * 1000
    assert produced[0] == pytest.approx(0.02) and produced[-1] == pytest.approx(length, abs=1e-4)
    assert np.max(np.abs(np.diff(produced))) <= Actuator().max_rate_m_s / 1000 + 1e-12
    # retuned, the frame moves less than with the cable held at 2 cm
    held = _all(controlled_virtual_source(campaign, run, FixedLength(0.02), Actuator()))
    frame = raw.channels["frame"]
    assert frame.size == 12 * 1000
    assert np.std(frame[-2000:]) < 0.9 * np.std(held[1, -2000:])
