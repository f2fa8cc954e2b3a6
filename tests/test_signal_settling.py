"""Settling times against closed forms and python-control's step_info."""

from __future__ import annotations

import control
import numpy as np
import pytest

from pipeline.signal import (
    InsufficientSignalError,
    forced_settling_time_s,
    free_decay_settling_time_s,
    settling_time_s,
)

FS = 2000.0


@pytest.mark.parametrize(("wn", "zeta"), [(2 * np.pi * 5, 0.04), (6.0, 0.3), (20.0, 0.7)])
def test_step_response_matches_control_step_info(wn: float, zeta: float) -> None:
    sys = control.tf([wn**2], [1, 2 * zeta * wn, wn**2])
    t = np.arange(0, 40.0 / (zeta * wn), 1 / FS)
    resp = control.step_response(sys, T=t)
    y = np.squeeze(resp.outputs)
    info = control.step_info(sys, T=t, SettlingTimeThreshold=0.02)
    ts = settling_time_s(np.abs(y - 1.0), FS, 0.0, 0.02)
    assert ts == pytest.approx(info["SettlingTime"], abs=1.5 / FS)
    # and the classical estimate 4 / (zeta wn) for light damping, within a cycle
    if zeta < 0.1:
        assert ts == pytest.approx(4 / (zeta * wn), abs=2 * np.pi / wn)


def test_forced_build_down_closed_form() -> None:
    f, a, k, tau, band = 5.0, 1.8, 1.5, 0.4, 0.05
    t = np.arange(0, 20.0, 1 / 12800.0)
    start = 3.0
    amp = np.where(t < start, a * (1 + k), a * (1 + k * np.exp(-(t - start) / tau)))
    x = amp * np.sin(2 * np.pi * f * t)
    expected = tau * np.log(k / band)  # envelope reaches a (1 + band)
    ts = forced_settling_time_s(x, 12800.0, f, a, band, start_s=start)
    # the one-period peak envelope resolves time to half a period
    assert expected - 1e-3 <= ts <= expected + 0.5 / f + 1e-3


def test_forced_build_up_from_rest() -> None:
    f, a, tau = 5.0, 2.0, 0.6
    t = np.arange(0, 15.0, 1 / 12800.0)
    x = a * (1 - np.exp(-t / tau)) * np.sin(2 * np.pi * f * t)
    expected = tau * np.log(1 / 0.02)
    ts = forced_settling_time_s(x, 12800.0, f, a, 0.02)
    # a growing envelope is seen up to half a period early
    assert expected - 0.5 / f - 1e-3 <= ts <= expected + 1e-3


def test_free_decay_band_relative_to_peak() -> None:
    fd, sigma, release = 4.0, 0.5, 1.0
    t = np.arange(0, 12.0, 1 / FS)
    x = np.where(
        t < release, 0.0, np.exp(-sigma * (t - release)) * np.cos(2 * np.pi * fd * (t - release))
    )
    expected = np.log(1 / 0.05) / sigma
    ts = free_decay_settling_time_s(x, FS, 0.05, start_s=release)
    assert expected - 1e-3 <= ts <= expected + 0.5 / fd + 1e-3
    ts_given = free_decay_settling_time_s(x, FS, 0.05, frequency_hz=fd, start_s=release)
    assert ts_given == pytest.approx(ts, abs=2 / FS)


def test_not_settled_is_nan_and_bad_start_raises() -> None:
    t = np.arange(0, 4.0, 1 / FS)
    growing = (1 + t) * np.sin(2 * np.pi * 5 * t)
    assert np.isnan(forced_settling_time_s(growing, FS, 5.0, 2.0, 0.05))
    assert settling_time_s(np.ones(100), FS, 1.0, 0.1) == 0.0
    with pytest.raises(InsufficientSignalError, match="outside the"):
        settling_time_s(np.ones(100), FS, 1.0, 0.1, start_s=5.0)
