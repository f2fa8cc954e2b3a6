"""The sample-by-sample Magnus integrator for a varying length, against the ODE path."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from pipeline.model import (
    FunctionLength,
    Sampled,
    Sine,
    SmoothLength,
    StandParameters,
    StepLength,
    simulate,
)
from pipeline.model.solve_magnus import _BLOCK, _expm_batched, _scan

STAND = StandParameters(0.7, 0.1, 690.8723, 1.759292, 3.543558e-4)
FS = 12800.0
T = np.arange(int(1.5 * FS)) / FS
TABLE = 0.383 * np.sin(2 * np.pi * 5.02 * T) + 0.05 * np.sin(2 * np.pi * 300 * T)
SCHEDULES = {
    "smooth": SmoothLength(0.05, 0.02, 0.3, 0.8),
    "step": StepLength(0.02, 0.07, 0.7),
    "function": FunctionLength(
        lambda t: 0.05 + 0.02 * np.sin(3 * t),
        lambda t: 0.06 * np.cos(3 * t),
        lambda t: -0.18 * np.sin(3 * t),
    ),
}


def test_batched_exponential_matches_scipy() -> None:
    rng = np.random.default_rng(7)
    x = rng.standard_normal((50, 6, 6)) * np.logspace(-3, 1.3, 50)[:, None, None]
    expected = np.stack([scipy.linalg.expm(m) for m in x])
    np.testing.assert_allclose(_expm_batched(x), expected, rtol=1e-9, atol=1e-11)


def test_blocked_scan_equals_the_plain_recursion() -> None:
    rng = np.random.default_rng(8)
    n = 3 * _BLOCK + 17
    phi = np.eye(4) + 0.01 * rng.standard_normal((n, 4, 4))
    w = rng.standard_normal((n, 4))
    s = [rng.standard_normal(4)]
    for k in range(n):
        s.append(phi[k] @ s[-1] + w[k])
    np.testing.assert_allclose(_scan(phi, w, s[0]), np.array(s), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("excitation", ["sine", "sampled"])
@pytest.mark.parametrize("name", list(SCHEDULES))
def test_magnus_agrees_with_a_tight_ode(name: str, excitation: str) -> None:
    drive = Sine(0.383, 5.0) if excitation == "sine" else Sampled(TABLE, FS)
    t = T
    if excitation == "sampled":  # the ODE is slow on a sampled input: a shorter stretch
        offset = {"smooth": 0.3, "step": 0.65, "function": 0.0}[name]
        t = T[: int(0.12 * FS)] + offset
    options = {"excitation": drive, "length": SCHEDULES[name]}
    magnus = simulate(STAND, t, **options, solver="magnus")
    ode = simulate(STAND, t, **options, solver="ode", rtol=1e-11, atol=1e-14)
    scale = np.abs(ode.frame_accel_m_s2).max()
    assert np.abs(magnus.frame_accel_m_s2 - ode.frame_accel_m_s2).max() < 1e-7 * scale
    assert magnus.metadata["solver"].startswith("Magnus")


def test_magnus_is_exact_at_constant_length() -> None:
    sine = Sine(0.383, 5.0)
    magnus = simulate(STAND, T, excitation=sine, length=0.02, solver="magnus")
    exact = simulate(STAND, T, excitation=sine, length=0.02)
    scale = np.abs(exact.frame_accel_m_s2).max()
    assert np.abs(magnus.frame_accel_m_s2 - exact.frame_accel_m_s2).max() < 1e-10 * scale
    sampled = simulate(STAND, T, excitation=Sampled(TABLE, FS), length=0.02, solver="magnus")
    exact = simulate(STAND, T, excitation=Sampled(TABLE, FS), length=0.02)
    scale = np.abs(exact.frame_accel_m_s2).max()
    assert np.abs(sampled.frame_accel_m_s2 - exact.frame_accel_m_s2).max() < 1e-10 * scale


def test_auto_picks_magnus_inside_piecewise_and_ode_for_ramps_and_nonlinear() -> None:
    from pipeline.model import RampLength

    sine = Sine(0.383, 5.0)
    t = T[::8]
    piecewise = simulate(STAND, t, excitation=sine, length=SCHEDULES["smooth"])
    assert "Magnus" in piecewise.metadata["solver"]
    whole = simulate(STAND, t, excitation=sine, length=SCHEDULES["function"])
    assert whole.metadata["solver"].startswith("Magnus")
    ramp = simulate(STAND, t, excitation=sine, length=RampLength(0.05, 0.02, 0.3, 0.5))
    assert "solve_ivp" in ramp.metadata["solver"]
    nonlinear = simulate(STAND, t, excitation=sine, length=SCHEDULES["smooth"], nonlinear=True)
    assert nonlinear.metadata["solver"].startswith("solve_ivp")


@pytest.mark.parametrize(("equations", "kind"), [("paper", "base"), ("correct", "force")])
def test_magnus_for_the_paper_equations_and_force_excitation(equations: str, kind: str) -> None:
    options = {"excitation": Sine(0.383, 5.0), "length": SCHEDULES["smooth"], "kind": kind}
    options.update(equations=equations, initial_state=[1e-3, 0.1, 0.0, 0.0])
    magnus = simulate(STAND, T, **options, solver="magnus")
    ode = simulate(STAND, T, **options, solver="ode", rtol=1e-11, atol=1e-14)
    scale = np.abs(ode.frame_accel_m_s2).max()
    assert np.abs(magnus.frame_accel_m_s2 - ode.frame_accel_m_s2).max() < 1e-8 * scale
    np.testing.assert_allclose(magnus.phi_rad, ode.phi_rad, atol=1e-8 * np.abs(ode.phi_rad).max())
