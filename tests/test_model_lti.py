"""The exact constant-length solvers: discretisation, modal recursions, closed-form sine."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad_vec

from pipeline.errors import ConfigError
from pipeline.model import (
    Sampled,
    Sine,
    StandParameters,
    simulate,
    simulate_base,
    solve_lti,
    transmissibility,
)
from pipeline.model.solve_lti import (
    discretise,
    discretise_modal,
    modal_decomposition,
    propagate_sampled,
    state_space,
)

STAND = StandParameters(0.7, 0.1, 690.8723, 1.759292, 3.543558e-4)
TABLE_ONE = StandParameters(0.7, 0.1, 80.0, 10.0, 10.0)  # stiff: pendulum time constant ~us
FS = 12800.0


def steady_amplitude(t: np.ndarray, y: np.ndarray, f_hz: float) -> complex:
    """Complex amplitude A with y ~ Im(A e^{i w t}), least squares."""
    w = 2 * np.pi * f_hz
    basis = np.column_stack([np.sin(w * t), np.cos(w * t)])
    (re, im), *_ = np.linalg.lstsq(basis, y, rcond=None)
    return complex(re, im)


def test_first_order_hold_gains_against_quadrature() -> None:
    a, b = state_space(STAND, 0.02, kind="base")
    h = 1e-3
    phi, g0, g1 = discretise(a, b, h, "foh")
    expm = lambda s: __import__("scipy.linalg").linalg.expm(a * s)  # noqa: E731
    p1, _ = quad_vec(lambda t: expm(h - t) @ b * t / h, 0, h, epsabs=1e-16, epsrel=1e-13)
    p0, _ = quad_vec(lambda t: expm(h - t) @ b, 0, h, epsabs=1e-16, epsrel=1e-13)
    np.testing.assert_allclose(g1, p1, rtol=1e-10, atol=1e-16)
    np.testing.assert_allclose(g0, p0 - p1, rtol=1e-10, atol=1e-16)
    np.testing.assert_allclose(phi, expm(h), rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("rate_hz", [50.0, 500.0, 12800.0, 1e6])
@pytest.mark.parametrize("hold", ["foh", "zoh"])
@pytest.mark.parametrize("pendulum", ["free", "absent"])
def test_modal_discretisation_matches_the_matrix_exponential(
    rate_hz: float, hold: str, pendulum: str
) -> None:
    """The closed form per mode (small |lambda h| by its series) gives the augmented-matrix
    exponential's Phi, G0 and G1, from slow sampling to a MHz rate."""
    a, b = state_space(STAND, 0.02, kind="base", pendulum=pendulum)
    modes = modal_decomposition(a)
    assert modes is not None
    exact = discretise(a, b, 1.0 / rate_hz, hold)
    closed = discretise_modal(modes, b, 1.0 / rate_hz, hold)
    for got, want in zip(closed, exact, strict=True):
        scale = max(float(np.max(np.abs(want))), 1e-300)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-11 * scale)


@pytest.mark.parametrize("pendulum", ["free", "locked", "absent"])
def test_sampled_sine_matches_closed_form(pendulum: str) -> None:
    t = np.arange(int(20 * FS)) / FS
    sine = Sine(0.383, 5.0)
    sampled = simulate_base(STAND, 0.02, sine(t), FS, pendulum=pendulum)
    exact = simulate(STAND, t, excitation=sine, length=0.02, pendulum=pendulum)
    scale = np.max(np.abs(exact.frame_accel_m_s2))
    error = np.max(np.abs(sampled.frame_accel_m_s2 - exact.frame_accel_m_s2)) / scale
    omega_dt = 2 * np.pi * 5.0 / FS
    assert error < 1e-6
    assert error < 0.5 * omega_dt**2  # the first-order hold's O((w dt)^2 / 12) error


def test_zero_order_hold_lags_half_a_sample() -> None:
    t = np.arange(int(20 * FS)) / FS
    sine = Sine(0.383, 5.0)
    zoh = simulate_base(STAND, 0.02, sine(t), FS, hold="zoh")
    exact = simulate(STAND, t, excitation=sine, length=0.02)
    steady = t > 10
    a_zoh = steady_amplitude(t[steady], zoh.x_m[steady], 5.0)
    a_exact = steady_amplitude(t[steady], exact.x_m[steady], 5.0)
    lag = np.angle(a_exact / a_zoh)
    assert lag == pytest.approx(np.pi * 5.0 / FS, rel=1e-3)  # Omega dt / 2


def test_closed_form_steady_state_matches_transmissibility() -> None:
    f_hz = 5.0
    t = np.arange(int(60 * FS)) / FS
    run = simulate(STAND, t, excitation=Sine(1.0, f_hz), length=0.05)
    steady = t > 40  # transients decay with time constants < 2 s
    measured = steady_amplitude(t[steady], run.frame_accel_m_s2[steady], f_hz)
    expected = transmissibility(STAND, 0.05, f_hz)[0]
    assert abs(measured - expected) / abs(expected) < 1e-6


def test_modal_and_direct_recursions_agree(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(3)
    u = rng.standard_normal(5000)
    a, b = state_space(STAND, 0.05)
    modal, how = propagate_sampled(a, b, u, 1 / FS, initial_state=[1e-3, 0.1, 0.0, -0.2])
    assert how == "modal"
    monkeypatch.setattr(solve_lti, "MAX_MODAL_CONDITION", 0.0)
    direct, how = propagate_sampled(a, b, u, 1 / FS, initial_state=[1e-3, 0.1, 0.0, -0.2])
    assert how == "direct"
    np.testing.assert_allclose(modal, direct, rtol=1e-9, atol=1e-12 * np.abs(direct).max())


def test_against_lsim_on_a_random_signal() -> None:
    from scipy.signal import lsim

    rng = np.random.default_rng(4)
    u = rng.standard_normal(4000)
    t = np.arange(u.size) / FS
    a, b = state_space(STAND, 0.07)
    _, _, states = lsim((a, b[:, None], np.eye(4), np.zeros((4, 1))), u, t, interp=True)
    run = simulate_base(STAND, 0.07, u, FS)
    for ours, theirs in zip(
        (run.x_m, run.phi_rad, run.xd_m_s, run.phid_rad_s), states.T, strict=True
    ):
        np.testing.assert_allclose(ours, theirs, rtol=1e-8, atol=1e-9 * np.abs(theirs).max())


def test_stiff_table_one_parameters_are_exact() -> None:
    t = np.arange(int(5 * FS)) / FS
    sine = Sine(0.383, 5.0)
    sampled = simulate_base(TABLE_ONE, 0.02, sine(t), FS)
    exact = simulate(TABLE_ONE, t, excitation=sine, length=0.02)
    scale = np.max(np.abs(exact.frame_accel_m_s2))
    assert np.max(np.abs(sampled.frame_accel_m_s2 - exact.frame_accel_m_s2)) < 1e-6 * scale


def test_initial_state_free_decay_of_the_frame() -> None:
    stand = STAND.replace(pendulum_mass_kg=0.0)
    t = np.arange(2000) / FS
    run = simulate(stand, t, excitation=Sine(0.0, 5.0), initial_state=[1e-3, 0, 0, 0])
    m, c, k = 0.7, stand.frame_damping_n_s_per_m, stand.frame_stiffness_n_per_m
    zeta = c / (2 * np.sqrt(k * m))
    wn = np.sqrt(k / m)
    wd = wn * np.sqrt(1 - zeta**2)
    expected = 1e-3 * np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))
    np.testing.assert_allclose(run.x_m, expected, rtol=1e-9, atol=1e-15)


def test_sampled_excitation_on_its_own_grid_is_simulate_base() -> None:
    rng = np.random.default_rng(5)
    u = rng.standard_normal(3000)
    t = np.arange(u.size) / FS
    one = simulate(STAND, t, excitation=Sampled(u, FS), length=0.02)
    two = simulate_base(STAND, 0.02, u, FS)
    scale = np.abs(two.frame_accel_m_s2).max()
    np.testing.assert_allclose(one.frame_accel_m_s2, two.frame_accel_m_s2, atol=1e-12 * scale)
    assert one.metadata["solver"].startswith("exact discretisation (foh)")


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"table_accel_m_s2": [0.0, np.nan, 1.0]}, "nan"),
        ({"table_accel_m_s2": [1.0]}, "at least 2"),
        ({"sample_rate_hz": 0.0}, "sample_rate_hz"),
        ({"length_m": -0.02}, "length_m"),
        ({"hold": "cubic"}, "hold"),
        ({"pendulum": "loose"}, "pendulum"),
    ],
)
def test_simulate_base_rejects_bad_input(kwargs: dict, match: str) -> None:
    arguments = {"length_m": 0.02, "table_accel_m_s2": np.zeros(10), "sample_rate_hz": FS}
    arguments.update(kwargs)
    options = {k: arguments.pop(k) for k in ("hold", "pendulum") if k in arguments}
    with pytest.raises(ConfigError, match=match):
        simulate_base(STAND, **arguments, **options)


def test_metadata_records_parameters_and_solver() -> None:
    run = simulate_base(STAND, 0.02, np.zeros(100), FS)
    assert run.metadata["parameters"]["frame_stiffness_n_per_m"] == 690.8723
    assert run.metadata["equations"] == "correct"
    assert "exact discretisation" in run.metadata["solver"]
    assert "tolerance" in run.metadata


@pytest.mark.parametrize("pendulum", ["free", "locked"])
def test_late_stretch_of_an_hour_long_run_is_still_a_uniform_grid(pendulum: str) -> None:
    """The time stamps of an hour-long 12.8 kHz run carry round-off of their own magnitude
    (4.5e-13 s at 3000 s, 6e-9 of a step): its late stretches are still a uniform grid, solved
    exactly (the test of 1e-9 of a step alone sent them to the ODE solver, or refused a locked
    pendulum), and the step is the grid's mean one."""
    from pipeline.model.excitation import uniform_step

    fs = 12800.0
    t = np.arange(38_400_000, 38_400_000 + 5000) / fs  # 3000 s on
    assert np.abs(np.diff(t) - 1 / fs).max() > 1e-9 / fs  # what the strict test saw
    assert uniform_step(t) == pytest.approx(1 / fs, rel=1e-12)
    u = 0.383 * np.sin(2 * np.pi * 5.0 * t)
    length = 0.02 if pendulum == "free" else None
    late = simulate(STAND, t, excitation=Sampled(u, fs, start_s=t[0]), length=length,
                    pendulum=pendulum)  # fmt: skip
    assert late.metadata["solver"].startswith("exact discretisation")
    clean = np.arange(t.size) / fs
    early = simulate(STAND, clean, excitation=Sampled(u, fs), length=length, pendulum=pendulum)
    np.testing.assert_allclose(late.frame_accel_m_s2, early.frame_accel_m_s2, rtol=0, atol=1e-9)
    jittered = t.copy()
    jittered[100] += 1e-7 / fs
    assert uniform_step(jittered) is None
