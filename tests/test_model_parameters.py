"""Stand parameters, length schedules and excitation signals: validation and derivatives."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from pipeline.errors import ConfigError
from pipeline.model import (
    ConstantLength,
    FunctionLength,
    RampLength,
    Sampled,
    Sine,
    SmoothLength,
    StandParameters,
    StepLength,
    simulate,
)

STAND = StandParameters(0.7, 0.1, 690.8723, 1.759292, 3.543558e-4)


def test_helpers() -> None:
    assert STAND.frame_frequency_hz == pytest.approx(5.0, rel=1e-8)
    assert STAND.frame_damping_ratio == pytest.approx(0.04, rel=1e-6)
    assert STAND.mass_ratio == pytest.approx(1 / 7)
    assert STAND.replace(pendulum_mass_kg=0.2).pendulum_mass_kg == 0.2
    assert STAND.effective("locked").frame_mass_kg == pytest.approx(0.8)
    assert STAND.effective("absent").pendulum_mass_kg == 0.0
    assert dataclasses.asdict(STAND) == STAND.as_dict()


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("frame_mass_kg", 0.0),
        ("pendulum_mass_kg", -0.1),
        ("frame_stiffness_n_per_m", float("nan")),
        ("frame_damping_n_s_per_m", -1.0),
        ("pendulum_damping_n_m_s", float("inf")),
        ("gravity_m_per_s2", 0.0),
        ("frame_mass_kg", "0.7"),
        ("frame_mass_kg", True),
    ],
)
def test_validation_names_the_field(field: str, value: object) -> None:
    with pytest.raises(ConfigError, match=f"stand.{field}"):
        STAND.replace(**{field: value})


def test_campaign_stand_converts() -> None:
    from pipeline.config import Stand

    stand = Stand(0.7, 0.1, 690.8723, 1.759292, 3.543558e-4)
    assert StandParameters(**dataclasses.asdict(stand)) == STAND


def numeric_derivatives(schedule, t: np.ndarray, h: float = 1e-5):
    l_plus, _, _ = schedule(t + h)
    l_minus, _, _ = schedule(t - h)
    _, ld_p, _ = schedule(t + h)
    _, ld_m, _ = schedule(t - h)
    return (l_plus - l_minus) / (2 * h), (ld_p - ld_m) / (2 * h)


@pytest.mark.parametrize(
    ("schedule", "step_s"),
    [
        (ConstantLength(0.05), 1e-5),
        (SmoothLength(0.05, 0.02, 0.3, 0.4), 1e-5),
        (StepLength(0.02, 0.07, 0.5), 1e-8),  # a 10 ms transition: a much finer difference
        (FunctionLength(lambda t: 0.05 + 0.01 * np.sin(3 * t)), 1e-5),
    ],
    ids=["constant", "smooth", "step", "function"],
)
def test_schedule_derivatives(schedule, step_s: float) -> None:
    t = np.concatenate([np.linspace(0.0, 1.0, 997), np.linspace(0.5, 0.51, 101)])
    _, ld, ldd = schedule(t)
    ld_num, ldd_num = numeric_derivatives(schedule, t, step_s)
    scale = max(np.abs(ld).max(), 1e-12)
    np.testing.assert_allclose(ld, ld_num, atol=1e-5 * scale + 1e-12)
    np.testing.assert_allclose(ldd, ldd_num, atol=1e-3 * max(np.abs(ldd).max(), 1e-9))
    for ti in (0.0, 0.31, 0.55, 0.9):
        np.testing.assert_allclose(schedule.scalar(ti), [float(v) for v in schedule(ti)])


def test_step_is_a_fast_smooth_transition_and_ramp_has_corners() -> None:
    step = StepLength(0.02, 0.07, 1.0)
    assert step.duration_s == 0.01
    assert step(0.999)[0] == 0.02 and step(1.011)[0] == 0.07
    ramp = RampLength(0.05, 0.02, 1.0, 2.0)
    np.testing.assert_allclose(ramp.kinks, ((1.0, -0.015), (3.0, 0.015)), rtol=1e-12)
    np.testing.assert_allclose(ramp.scalar(2.0), (0.035, -0.015, 0.0), rtol=1e-12)
    assert ramp.varying_interval == (1.0, 3.0)


@pytest.mark.parametrize(
    "make",
    [
        lambda: ConstantLength(0.0),
        lambda: SmoothLength(0.05, -0.02, 0.0, 1.0),
        lambda: RampLength(0.05, 0.02, 0.0, 0.0),
        lambda: Sampled(np.array([1.0, np.nan]), 100.0),
        lambda: Sampled(np.zeros(5), -1.0),
        lambda: Sine(1.0, -5.0),
    ],
)
def test_bad_schedules_and_signals(make) -> None:
    with pytest.raises(ConfigError):
        make()


def test_length_must_stay_positive_on_the_grid() -> None:
    shrinking = FunctionLength(lambda t: 0.05 - 0.1 * t, lambda t: -0.1 + 0 * t, lambda t: 0 * t)
    with pytest.raises(ConfigError, match="must stay > 0"):
        simulate(STAND, np.linspace(0, 1, 11), excitation=Sine(1, 5), length=shrinking)


@given(st.floats(0.0, 0.999))
def test_first_order_hold_interpolates(position: float) -> None:
    signal = Sampled(np.array([0.0, 1.0, 4.0, 9.0]), 10.0)
    t = (1 + position) / 10.0
    assert signal(t) == pytest.approx(1.0 + 3.0 * position)
    assert signal.scalar(t) == pytest.approx(float(signal(t)))
    held = Sampled(signal.values, 10.0, hold="zoh")
    assert held(t) == 1.0 and held.scalar(t) == 1.0


def test_sampled_signal_is_zero_outside_its_record() -> None:
    signal = Sampled(np.ones(4), 10.0, start_s=1.0)
    assert signal(0.5) == 0.0 and signal(1.31) == 0.0 and signal(1.3) == 1.0
    assert signal.scalar(0.5) == 0.0 and signal.scalar(1.3) == 1.0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"solver": "magic"}, "solver"),
        ({"kind": "shove"}, "kind"),
        ({"equations": "wrong"}, "equations"),
        ({"initial_state": [0, 0, 0]}, "initial_state"),
        ({"solver": "exact", "nonlinear": True}, "exact"),
        ({"pendulum": "absent", "initial_state": [0, 0.1, 0, 0]}, "phi"),
    ],
)
def test_simulate_rejects_bad_options(kwargs: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        simulate(STAND, np.linspace(0, 1, 11), excitation=Sine(1, 5), length=0.05, **kwargs)


def test_simulate_rejects_a_non_increasing_grid() -> None:
    with pytest.raises(ConfigError, match="increasing"):
        simulate(STAND, np.array([0.0, 0.2, 0.1]), excitation=Sine(1, 5), length=0.05)
