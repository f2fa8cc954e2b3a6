"""A drifting frame: k(t) and c(t) schedules, exact at constant values, energy balance with
the explicit 1/2 k'(t) x^2 term, and the adaptive excitation scenarios."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import cumulative_simpson

from pipeline.errors import ConfigError
from pipeline.model import (
    ConstantCoefficient,
    RampCoefficient,
    Sampled,
    Sine,
    SmoothLength,
    StandParameters,
    StepCoefficient,
    simulate,
    simulate_base,
)
from pipeline.model.invariants import energy_terms, jacobi_rate
from pipeline.model.scenarios import (
    band_limited_random,
    following_resonance,
    frequency_step,
    sweep,
)

STAND = StandParameters(0.7, 0.1, 690.8723, 1.759292, 3.543558e-4)
K = STAND.frame_stiffness_n_per_m
C = STAND.frame_damping_n_s_per_m
FS = 2000.0


def _table(seconds: float) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(round(seconds * FS)) / FS
    return t, 0.4 * np.sin(2 * np.pi * 5.0 * t) + 0.1 * np.sin(2 * np.pi * 7.3 * t)


@pytest.mark.parametrize("solver", ["magnus", "ode"])
def test_schedules_at_constant_values_reproduce_the_exact_lti_solution(solver: str) -> None:
    t, u = _table(4.0)
    exact = simulate_base(STAND, 0.02, u, FS)
    # ramps that do not change the value: the varying-frame paths, at constant k and c
    run = simulate(
        STAND, t, excitation=Sampled(u, FS), length=0.02, solver=solver,
        stiffness=RampCoefficient(K, K, 1.0, 2.0), damping=RampCoefficient(C, C, 0.5, 1.0),
    )  # fmt: skip
    scale = np.max(np.abs(exact.frame_accel_m_s2))
    error = np.max(np.abs(run.frame_accel_m_s2 - exact.frame_accel_m_s2)) / scale
    assert error < (1e-9 if solver == "magnus" else 1e-6)
    assert "frame_drift" in run.metadata


def test_constant_schedules_take_the_exact_path_with_those_values() -> None:
    t, u = _table(2.0)
    stiff = STAND.replace(frame_stiffness_n_per_m=0.8 * K, frame_damping_n_s_per_m=2 * C)
    run = simulate(STAND, t, excitation=Sampled(u, FS), length=0.02,
                   stiffness=ConstantCoefficient(0.8 * K), damping=2 * C)  # fmt: skip
    exact = simulate_base(stiff, 0.02, u, FS)
    assert run.metadata["solver"].startswith("exact")
    np.testing.assert_allclose(run.frame_accel_m_s2, exact.frame_accel_m_s2, rtol=0, atol=1e-12)


def test_magnus_and_ode_agree_on_a_stiffness_step_with_a_varying_length() -> None:
    t, u = _table(3.0)
    common = {
        "excitation": Sampled(u, FS), "length": SmoothLength(0.02, 0.015, 0.5, 1.5),
        "stiffness": StepCoefficient(K, 0.8 * K, 1.2, 0.05),
        "damping": RampCoefficient(C, 1.5 * C, 0.0, 3.0),
    }  # fmt: skip
    magnus = simulate(STAND, t, solver="magnus", **common)
    ode = simulate(STAND, t, solver="ode", rtol=1e-10, atol=1e-13, **common)
    scale = np.max(np.abs(ode.frame_accel_m_s2))
    assert np.max(np.abs(magnus.frame_accel_m_s2 - ode.frame_accel_m_s2)) < 1e-6 * scale
    # the step changed the response: a frame at 0.8 k differs from the nominal one
    nominal = simulate(STAND, t, solver="magnus", excitation=common["excitation"],
                       length=common["length"])  # fmt: skip
    assert np.max(np.abs(nominal.frame_accel_m_s2 - magnus.frame_accel_m_s2)) > 0.05 * scale


def test_energy_balance_with_varying_stiffness_damping_and_length() -> None:
    """dh/dt = -dL/dt|explicit (l terms and +1/2 k' x^2) + F x' - c(t) x'^2 - c_p phi'^2."""
    stand = STAND.replace(pendulum_damping_n_m_s=2e-4)
    t = np.linspace(0, 2.0, 20001)
    stiffness = RampCoefficient(K, 0.6 * K, 0.2, 1.6)
    damping = StepCoefficient(C, 0.3 * C, 0.7, 0.2)
    length = SmoothLength(0.05, 0.03, 0.1, 1.5)
    force = Sine(0.3, 3.0)
    run = simulate(
        stand, t, excitation=force, length=length, kind="force", nonlinear=True,
        stiffness=stiffness, damping=damping, initial_state=[2e-3, 0.5, 0.0, 1.0],
        rtol=1e-11, atol=1e-14,
    )  # fmt: skip
    k, k_rate = stiffness(t)
    h = energy_terms(stand, run.state, length(t), stiffness_n_per_m=k)["jacobi"]
    rate = jacobi_rate(stand, run.state, length(t), force(t), frame=(k, k_rate, damping(t)[0]))
    balance = h - h[0] - cumulative_simpson(rate, x=t, initial=0.0)
    scale = np.max(np.abs(h - h[0]))
    assert scale > 1e-3
    assert np.max(np.abs(balance)) < 1e-6 * scale
    # without the explicit stiffness term the balance fails by far more
    wrong = jacobi_rate(stand, run.state, length(t), force(t), frame=(k, 0 * k, damping(t)[0]))
    off = h - h[0] - cumulative_simpson(wrong, x=t, initial=0.0)
    assert np.max(np.abs(off)) > 1e-3 * scale


def test_a_stiffness_that_reaches_zero_is_refused() -> None:
    t = np.linspace(0, 1, 101)
    with pytest.raises(ConfigError, match="stiffness must stay > 0"):
        simulate(STAND, t, excitation=Sine(0.1, 5.0), length=0.02,
                 stiffness=RampCoefficient(K, -1.0, 0.0, 1.0))  # fmt: skip
    with pytest.raises(ConfigError, match="free pendulum"):
        simulate(STAND, t, excitation=Sine(0.1, 5.0), pendulum="absent",
                 stiffness=RampCoefficient(K, 0.5 * K, 0.0, 1.0))  # fmt: skip


def _zero_crossing_frequency(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    i = np.flatnonzero((y[:-1] < 0) & (y[1:] >= 0))
    times = t[i] - y[i] * (t[i + 1] - t[i]) / (y[i + 1] - y[i])
    return 1 / np.diff(times)


def test_sweep_and_step_have_the_stated_instantaneous_frequency() -> None:
    t = np.arange(0, 20, 1 / FS)
    a, f = sweep(t, 0.4, 3.0, 7.0)
    assert f[0] == 3.0 and f[-1] == pytest.approx(7.0)
    assert np.max(np.abs(a)) == pytest.approx(0.4, rel=1e-4)
    measured = _zero_crossing_frequency(t, a)
    # between the first two upward crossings (about 0.33 and 0.65 s) f is about 3.1 Hz
    assert measured[0] == pytest.approx(3.0 + 0.2 * 0.49, abs=0.01)
    assert measured[-1] == pytest.approx(7.0, abs=0.06)  # the last period ends before 20 s
    a, f = frequency_step(t, 0.4, 5.0, 4.0, step_s=10.0, duration_s=0.5)
    measured = _zero_crossing_frequency(t, a)
    assert measured[5] == pytest.approx(5.0, rel=1e-6)
    assert measured[-5] == pytest.approx(4.0, rel=1e-6)


def test_following_resonance_tracks_the_frame_frequency() -> None:
    t = np.arange(0, 10, 1 / FS)
    stiffness = RampCoefficient(K, 0.8 * K, 0.0, 10.0)
    _, f = following_resonance(t, 0.4, STAND.frame_mass_kg, stiffness)
    assert f[0] == pytest.approx(STAND.frame_frequency_hz, rel=1e-9)
    assert f[-1] == pytest.approx(STAND.frame_frequency_hz * np.sqrt(0.8), rel=1e-4)


def test_band_limited_random_has_its_stated_spectrum_and_is_seeded() -> None:
    t = np.arange(0, 50, 1 / FS)
    a, f = band_limited_random(t, 0.3, 3.0, 7.0, seed=4)
    b, _ = band_limited_random(t, 0.3, 3.0, 7.0, seed=4)
    c, _ = band_limited_random(t, 0.3, 3.0, 7.0, seed=5)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert np.sqrt(np.mean(a**2)) == pytest.approx(0.3, rel=1e-12)
    assert np.all(np.isnan(f))
    power = np.abs(np.fft.rfft(a)) ** 2
    freq = np.fft.rfftfreq(a.size, 1 / FS)
    inside = (freq >= 3.0) & (freq <= 7.0)
    assert power[~inside].sum() < 1e-20 * power[inside].sum()
    # flat: the mean power over each half of the band agrees within the random scatter
    low = power[inside & (freq < 5)].mean()
    high = power[inside & (freq >= 5)].mean()
    assert abs(low / high - 1) < 0.15
