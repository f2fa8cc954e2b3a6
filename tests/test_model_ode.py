"""Invariants of the nonlinear and varying-length model (physics.md), on the ODE path."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import cumulative_simpson
from scipy.special import ellipk

from pipeline.model import (
    FunctionLength,
    RampLength,
    Sine,
    SmoothLength,
    StandParameters,
    simulate,
)
from pipeline.model.equations import accelerations, jacobian
from pipeline.model.invariants import energy_terms, horizontal_momentum, jacobi_rate

STAND = StandParameters(0.7, 0.1, 690.8723, 1.759292, 3.543558e-4)
FREE = StandParameters(0.7, 0.1, 0.0, 0.0, 0.0)  # k = c = c_p = 0
CLAMPED = StandParameters(1e12, 0.1, 0.0, 0.0, 0.0)  # the trolley cannot move
NOTHING = Sine(0.0, 1.0)


def crossings(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Times of upward zero crossings, linearly interpolated."""
    i = np.flatnonzero((y[:-1] < 0) & (y[1:] >= 0))
    return t[i] - y[i] * (t[i + 1] - t[i]) / (y[i + 1] - y[i])


def test_energy_is_conserved_at_large_amplitude() -> None:
    stand = STAND.replace(frame_damping_n_s_per_m=0.0, pendulum_damping_n_m_s=0.0)
    t = np.linspace(0, 5, 2001)
    run = simulate(
        stand, t, excitation=NOTHING, length=0.05, nonlinear=True, kind="force",
        initial_state=[2e-3, 1.4, 0.0, 3.0], rtol=1e-11, atol=1e-13,
    )  # fmt: skip
    energy = energy_terms(stand, run.state, (0.05, 0.0, 0.0))["energy"]
    assert np.max(np.abs(run.phi_rad)) > 1.3
    assert np.ptp(energy) < 1e-8 * np.max(np.abs(energy))


@pytest.mark.parametrize("amplitude_rad", [0.3, 1.0, 2.5])
def test_large_amplitude_period_is_the_elliptic_integral(amplitude_rad: float) -> None:
    length = 0.1
    t = np.linspace(0, 4, 40001)
    run = simulate(
        CLAMPED, t, excitation=NOTHING, length=length, nonlinear=True, kind="force",
        initial_state=[0, amplitude_rad, 0, 0], rtol=1e-12, atol=1e-14,
    )  # fmt: skip
    periods = np.diff(crossings(t, run.phid_rad_s))
    expected = 4 * math.sqrt(length / 9.81) * ellipk(math.sin(amplitude_rad / 2) ** 2)
    np.testing.assert_allclose(periods, expected, rtol=1e-7)


def test_slow_length_change_keeps_the_adiabatic_invariant() -> None:
    l0, l1, duration = 0.02, 0.05, 60.0
    t = np.linspace(0, duration + 4, 64001)
    schedule = SmoothLength(l0, l1, 2.0, duration)
    run = simulate(
        CLAMPED, t, excitation=NOTHING, length=schedule, kind="force",
        initial_state=[0, 0.01, 0, 0], rtol=1e-10, atol=1e-14,
    )  # fmt: skip
    before, after = t < 2.0, t > duration + 2.0
    ratio = np.abs(run.phi_rad[after]).max() / np.abs(run.phi_rad[before]).max()
    assert ratio == pytest.approx((l0 / l1) ** 0.75, rel=2e-3)
    cable, _, _ = schedule(t)
    energy = 0.5 * 0.1 * cable**2 * run.phid_rad_s**2 + 0.5 * 0.1 * 9.81 * cable * run.phi_rad**2
    invariant = energy / np.sqrt(9.81 / cable)
    assert invariant[after].mean() == pytest.approx(invariant[before].mean(), rel=2e-3)


def wobble() -> FunctionLength:
    """A length that varies everywhere: 5 cm +- 2 cm at 0.7 Hz, analytic derivatives."""
    w = 2 * np.pi * 0.7
    return FunctionLength(
        lambda t: 0.05 + 0.02 * np.sin(w * t),
        lambda t: 0.02 * w * np.cos(w * t),
        lambda t: -0.02 * w**2 * np.sin(w * t),
    )


SCHEDULES = {
    "smooth": SmoothLength(0.05, 0.02, 0.2, 0.5),
    "ramp": RampLength(0.05, 0.02, 0.2, 0.5),
    "function": wobble(),
}


@pytest.mark.parametrize("nonlinear", [False, True])
@pytest.mark.parametrize("name", list(SCHEDULES))
def test_horizontal_momentum_is_conserved_with_varying_length(name: str, nonlinear: bool) -> None:
    schedule = SCHEDULES[name]
    t = np.linspace(0, 1.5, 3001)
    run = simulate(
        FREE, t, excitation=NOTHING, length=schedule, kind="force", nonlinear=nonlinear,
        initial_state=[0, 0.3, 0.01, 2.0], rtol=1e-11, atol=1e-13,
    )  # fmt: skip
    length = schedule(t)
    if nonlinear:
        momentum = horizontal_momentum(FREE, run.state, length)
    else:
        momentum = 0.8 * run.xd_m_s + 0.1 * (length[1] * run.phi_rad + length[0] * run.phid_rad_s)
    assert np.ptp(momentum) < 1e-9 * 0.1 * 0.05 * 2.0


@pytest.mark.parametrize("nonlinear", [False, True])
def test_galilean_invariance(nonlinear: bool) -> None:
    t = np.linspace(0, 1.5, 1501)
    options = {"excitation": NOTHING, "length": SCHEDULES["smooth"], "kind": "force"}
    options.update(nonlinear=nonlinear, rtol=1e-11, atol=1e-13)
    runs = [simulate(FREE, t, initial_state=[0, 0.2, v, 0], **options) for v in (0.0, 0.5)]
    np.testing.assert_allclose(runs[1].phi_rad, runs[0].phi_rad, rtol=0, atol=1e-9)
    drift = runs[1].x_m - runs[0].x_m
    np.testing.assert_allclose(drift, 0.5 * t, rtol=0, atol=1e-9)


def test_exact_energy_balance_with_varying_length_damping_and_force() -> None:
    schedule = wobble()
    force = Sine(0.3, 3.0)
    t = np.linspace(0, 2.0, 20001)
    run = simulate(
        STAND, t, excitation=force, length=schedule, kind="force", nonlinear=True,
        initial_state=[1e-3, 0.5, 0.0, 1.0], rtol=1e-11, atol=1e-14,
    )  # fmt: skip
    length = schedule(t)
    h = energy_terms(STAND, run.state, length)["jacobi"]
    rate = jacobi_rate(STAND, run.state, length, force(t))
    balance = h - h[0] - cumulative_simpson(rate, x=t, initial=0.0)
    scale = np.max(np.abs(h - h[0]))
    assert scale > 1e-3
    assert np.max(np.abs(balance)) < 1e-7 * scale


@pytest.mark.parametrize("nonlinear", [False, True])
def test_analytic_jacobian_matches_finite_differences(nonlinear: bool) -> None:
    state = np.array([1e-3, 0.7, 0.05, -1.3])
    length = (0.04, 0.03, -0.5)
    inputs = {"force_n": 0.4, "table_accel_m_s2": 1.1}

    def f(s: np.ndarray) -> np.ndarray:
        xdd, phidd = accelerations(STAND, tuple(s), length, **inputs, nonlinear=nonlinear)
        return np.array([s[2], s[3], xdd, phidd])

    numeric = np.empty((4, 4))
    for j in range(4):
        step = np.zeros(4)
        step[j] = 1e-6 * max(abs(state[j]), 1e-3)
        numeric[:, j] = (f(state + step) - f(state - step)) / (2 * step[j])
    analytic = jacobian(STAND, tuple(state), length, **inputs, nonlinear=nonlinear)
    np.testing.assert_allclose(analytic, numeric, rtol=1e-6, atol=1e-6)


def test_ode_agrees_with_exact_at_constant_length() -> None:
    t = np.arange(4 * 12800) / 12800
    sine = Sine(0.383, 5.0)
    exact = simulate(STAND, t, excitation=sine, length=0.02)
    ode = simulate(STAND, t, excitation=sine, length=0.02, solver="ode", rtol=1e-10)
    scale = np.abs(exact.frame_accel_m_s2).max()
    assert np.abs(ode.frame_accel_m_s2 - exact.frame_accel_m_s2).max() < 1e-6 * scale
    assert "LSODA" in ode.metadata["solver"]


@pytest.mark.parametrize("method", ["Radau", "BDF"])
def test_stiff_methods_agree_with_lsoda(method: str) -> None:
    t = np.linspace(0, 1.0, 2001)
    options = {"excitation": Sine(0.383, 5.0), "length": SCHEDULES["smooth"], "rtol": 1e-9}
    lsoda = simulate(STAND, t, **options)
    other = simulate(STAND, t, **options, method=method, solver="ode")
    scale = np.abs(lsoda.frame_accel_m_s2).max()
    assert np.abs(other.frame_accel_m_s2 - lsoda.frame_accel_m_s2).max() < 1e-5 * scale


def test_piecewise_equals_ode_across_a_retune() -> None:
    t = np.arange(3 * 12800) / 12800
    options = {"excitation": Sine(0.383, 5.0), "length": SmoothLength(0.05, 0.02, 1.0, 0.5)}
    piecewise = simulate(STAND, t, **options)
    ode = simulate(STAND, t, **options, solver="ode", rtol=1e-10)
    assert piecewise.metadata["solver"].startswith("piecewise")
    scale = np.abs(ode.frame_accel_m_s2).max()
    assert np.abs(piecewise.frame_accel_m_s2 - ode.frame_accel_m_s2).max() < 1e-6 * scale
    np.testing.assert_allclose(piecewise.length_m, options["length"](t)[0])


def test_nonlinear_tends_to_linear_at_small_amplitude() -> None:
    t = np.linspace(0, 3, 3001)
    options = {"excitation": Sine(0.01, 5.0), "length": 0.02}
    linear = simulate(STAND, t, **options)
    nonlinear = simulate(STAND, t, **options, nonlinear=True, rtol=1e-10)
    scale = np.abs(linear.phi_rad).max()
    assert scale < 0.05
    assert np.abs(nonlinear.phi_rad - linear.phi_rad).max() < 1e-3 * scale


def test_base_and_force_excitation_agree_in_absolute_coordinates() -> None:
    """Table motion X sin(wt) acts as the force k x_g + c x_g' (nonlinear, varying length)."""
    x_g, f_hz = 1e-3, 4.0
    w = 2 * np.pi * f_hz
    k, c = STAND.frame_stiffness_n_per_m, STAND.frame_damping_n_s_per_m
    force = Sine(x_g * math.hypot(k, c * w), f_hz, math.atan2(c * w, k))
    table = Sine(x_g * w**2, f_hz, math.pi)
    t = np.linspace(0, 2.0, 4001)
    common = {"length": SCHEDULES["smooth"], "nonlinear": True, "rtol": 1e-11, "atol": 1e-14}
    base = simulate(STAND, t, excitation=table, kind="base", **common)
    absolute = simulate(
        STAND, t, excitation=force, kind="force", initial_state=[0, 0, x_g * w, 0], **common
    )
    table_x = x_g * np.sin(w * t)
    np.testing.assert_allclose(absolute.x_m, base.x_m + table_x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(absolute.phi_rad, base.phi_rad, rtol=0, atol=1e-8)
    scale = np.abs(absolute.frame_accel_m_s2).max()
    assert np.abs(absolute.frame_accel_m_s2 - base.frame_accel_m_s2).max() < 1e-6 * scale
