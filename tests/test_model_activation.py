"""Activation: the damper inactive (no pendulum mass) until t0, then released at its length."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import ConfigError
from pipeline.model import (
    Sampled,
    Sine,
    StandParameters,
    simulate,
    simulate_activation,
    transmissibility,
)

STAND = StandParameters(0.7, 0.1, 690.8723, 1.759292, 3.543558e-4)
FS = 1280.0
SINE = Sine(0.383, 5.0)


def steady(t: np.ndarray, y: np.ndarray, f_hz: float) -> complex:
    w = 2 * np.pi * f_hz
    (re, im), *_ = np.linalg.lstsq(np.column_stack([np.sin(w * t), np.cos(w * t)]), y, rcond=None)
    return complex(re, im)


def test_inactive_then_released_reaches_both_closed_forms() -> None:
    t = np.arange(int(60 * FS)) / FS
    run = simulate_activation(STAND, t, excitation=SINE, length_m=0.02, activation_s=30.0)
    before = (t > 20) & (t < 30)
    after = t > 50
    t_absent = transmissibility(STAND, None, 5.0, pendulum="absent")[0] * 0.383
    t_free = transmissibility(STAND, 0.02, 5.0)[0] * 0.383
    assert abs(steady(t[before], run.frame_accel_m_s2[before], 5.0) - t_absent) < 1e-6
    assert abs(steady(t[after], run.frame_accel_m_s2[after], 5.0) - t_free) < 1e-6
    assert np.all(run.phi_rad[t < 30] == 0) and np.abs(run.phi_rad[after]).max() > 0
    assert np.all(np.isnan(run.length_m[t < 30])) and np.all(run.length_m[t >= 30] == 0.02)
    assert run.metadata["activation"] == {
        "activation_s": 30.0,
        "before": "absent",
        "length_m": 0.02,
    }


def test_release_is_continuous_in_position_and_velocity() -> None:
    t = np.arange(int(4 * FS)) / FS
    t0 = 2.0003  # between samples: the join is exact anyway
    run = simulate_activation(STAND, t, excitation=SINE, length_m=0.05, activation_s=t0)
    absent = simulate(STAND, t, excitation=SINE, pendulum="absent")
    i = np.searchsorted(t, t0)
    np.testing.assert_array_equal(run.x_m[:i], absent.x_m[:i])
    # just after the release: the frame continues smoothly, the pendulum starts from rest
    assert abs(run.x_m[i] - absent.x_m[i]) < 1e-6 * np.abs(absent.x_m).max()
    assert abs(run.phi_rad[i]) < 1e-4
    assert run.time_s.size == t.size and np.all(np.diff(run.time_s) > 0)


@pytest.mark.parametrize(("t0", "mode"), [(0.0, "free"), (-1.0, "free"), (4.0, "absent")])
def test_extreme_activation_times(t0: float, mode: str) -> None:
    t = np.arange(int(4 * FS)) / FS
    run = simulate_activation(STAND, t, excitation=SINE, length_m=0.02, activation_s=t0)
    plain = simulate(STAND, t, excitation=SINE, length=0.02, pendulum=mode)
    np.testing.assert_array_equal(run.frame_accel_m_s2, plain.frame_accel_m_s2)


def test_locked_before_activation() -> None:
    t = np.arange(int(4 * FS)) / FS
    run = simulate_activation(
        STAND, t, excitation=SINE, length_m=0.02, activation_s=2.0, before="locked"
    )
    locked = simulate(STAND, t, excitation=SINE, pendulum="locked")
    i = np.searchsorted(t, 2.0)
    np.testing.assert_array_equal(run.frame_accel_m_s2[:i], locked.frame_accel_m_s2[:i])
    with pytest.raises(ConfigError, match="before"):
        simulate_activation(STAND, t, excitation=SINE, length_m=0.02, activation_s=1, before="x")


def test_sampled_drive_matches_the_sine_when_t0_is_a_sample() -> None:
    fs = 12800.0
    t = np.arange(int(3 * fs)) / fs
    exact = simulate_activation(STAND, t, excitation=SINE, length_m=0.02, activation_s=1.5)
    sampled = simulate_activation(
        STAND, t, excitation=Sampled(SINE(t), fs), length_m=0.02, activation_s=1.5
    )
    scale = np.abs(exact.frame_accel_m_s2).max()
    assert np.abs(sampled.frame_accel_m_s2 - exact.frame_accel_m_s2).max() < 1e-6 * scale
