"""Adaptive retuning: actuator, policies, the chunked solver against the exact model, and
repeatability of a policy run."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.adaptive.actuator import Actuator, CableState
from pipeline.adaptive.policies import (
    Command,
    Context,
    FixedLength,
    Oracle,
    PeakPicking,
    Policy,
    ZeroCrossing,
)
from pipeline.adaptive.runner import run_policy
from pipeline.adaptive.scenario import Scenario
from pipeline.adaptive.solver import QuadraticMotion
from pipeline.adaptive.tuning import best_length_m, transmissibility_grid
from pipeline.errors import ConfigError
from pipeline.model import (
    FunctionLength,
    Sampled,
    StandParameters,
    simulate,
    transmissibility,
)

STAND = StandParameters(0.7, 0.1, 690.8723, 1.759292, 3.543558e-4)
K = STAND.frame_stiffness_n_per_m
FS = 2000.0


def test_transmissibility_grid_matches_the_model_and_physics_md() -> None:
    lengths = np.array([0.0099, 0.0136, 0.02])
    ours = transmissibility_grid(STAND, K, 5.0, lengths)
    model = [abs(transmissibility(STAND, float(l), 5.0)[0]) for l in lengths]  # noqa: E741
    np.testing.assert_allclose(ours, model, rtol=1e-10)
    # physics.md: at the nominal resonance the best length is 1.36 cm (|T| 3.56), 2 cm 4.69
    best = best_length_m(STAND, K, 5.0, 0.005, 0.08)
    assert best == pytest.approx(0.0136, abs=2e-4)
    assert ours[2] == pytest.approx(4.69, abs=0.01)
    soft = best_length_m(STAND, 0.8 * K, 5.0 * math.sqrt(0.8), 0.005, 0.08)
    assert soft == pytest.approx(0.0157, abs=2e-4)


def test_actuator_respects_its_limits_and_its_derivatives_are_consistent() -> None:
    act = Actuator(min_length_m=0.01, max_length_m=0.03, max_rate_m_s=0.005,
                   max_accel_m_s2=0.05, dead_band_m=5e-4, lag_s=0.1)  # fmt: skip
    cable = CableState(act, 0.015)
    cable.command(0.05)  # beyond the range: clipped to 3 cm
    motion = cable.advance(20000, 1 / FS)
    l, ld, ldd = motion.at_samples()  # noqa: E741
    assert l[-1] == pytest.approx(0.03, abs=1e-7)
    assert np.max(np.abs(ld)) <= 0.005 + 1e-12
    assert np.max(np.abs(ldd)) <= 0.05 + 1e-12
    # the length is the integral of its rate, which is the integral of its acceleration
    schedule = QuadraticMotion(motion)
    t = np.linspace(0, 9.99, 7001)
    h = 1e-6
    lt, ldt, lddt = schedule(t)
    np.testing.assert_allclose((schedule(t + h)[0] - schedule(t - h)[0]) / (2 * h), ldt, atol=1e-9)
    np.testing.assert_allclose(np.interp(t, np.arange(l.size) / FS, l), lt, atol=1e-6)
    assert np.all(np.abs(lddt) <= 0.05 + 1e-12)
    # the dead band ignores a small command; a larger one moves the cable
    cable.command(0.0298)
    assert not np.any(cable.advance(100, 1 / FS).moving)
    cable.command(0.025)
    assert np.any(cable.advance(100, 1 / FS).moving)
    with pytest.raises(ConfigError, match="max_length_m"):
        Actuator(min_length_m=0.05, max_length_m=0.01)


class Hold(Policy):
    """A constant command through the chunk loop (FixedLength is solved in one piece)."""

    name = "hold"

    def start(self, context: Context) -> Command:
        return Command(0.014)

    def step(self, t_s: np.ndarray, frame_m_s2: np.ndarray) -> Command:
        return Command(0.014)


def test_chunked_solver_matches_the_exact_model_with_drift_and_motion() -> None:
    """A constant command through a -20 % stiffness ramp and a moving-cable run, against the
    Magnus solution with k(t) at the Gauss points and the actuator's exact length."""
    scenario = Scenario(excitation="follow", stiffness_change=-0.2, change_s=1.0,
                        change_duration_s=8.0)  # fmt: skip
    act = Actuator(dead_band_m=0.0, lag_s=0.2)
    run = run_policy(STAND, scenario, Hold(), act, 10.0, FS)
    t = run.time_s
    drift = scenario.frame_drift(STAND)
    exact = simulate(STAND, t, excitation=Sampled(run.table_m_s2, FS), length=0.014,
                     stiffness=drift.stiffness, solver="magnus")  # fmt: skip
    scale = np.max(np.abs(exact.frame_accel_m_s2))
    assert np.max(np.abs(run.frame_m_s2 - exact.frame_accel_m_s2)) < 2e-3 * scale
    assert run.stats["exact_samples"] == t.size - 1

    truth = scenario.truth(STAND, t)
    moving = run_policy(STAND, scenario, Oracle(truth), act, 10.0, FS)
    assert moving.stats["magnus_samples"] > 0
    times = moving.time_s
    length = FunctionLength(
        lambda x: np.interp(x, times, moving.length_m),
        rate=lambda x: np.interp(x, times, moving.rate_m_s),
        accel=lambda x: 0 * x,
    )
    # the reference: the same length history through the exact-k(t) Magnus path, on a grid
    # ten times finer (the length interpolated; the motion's l'' is small)
    check = simulate(STAND, times, excitation=Sampled(moving.table_m_s2, FS), length=length,
                     stiffness=drift.stiffness, solver="magnus")  # fmt: skip
    error = np.max(np.abs(moving.frame_m_s2 - check.frame_accel_m_s2))
    assert error < 5e-3 * np.max(np.abs(check.frame_accel_m_s2))


@pytest.mark.parametrize("make", [
    lambda truth: PeakPicking(update_s=0.5, window_s=2.0),
    lambda truth: ZeroCrossing(update_s=0.5, window_s=1.0),
    lambda truth: Oracle(truth),
])  # fmt: skip
def test_a_policy_run_twice_gives_identical_results(make) -> None:
    scenario = Scenario(excitation="step", start_hz=5.0, end_hz=4.4, change_s=3.0)
    t = np.arange(int(8 * FS) + 1) / FS
    runs = [
        run_policy(STAND, scenario, make(scenario.truth(STAND, t)), Actuator(), 8.0, FS,
                   noise_rms_m_s2=0.02, noise_seed=3)
        for _ in range(2)
    ]  # fmt: skip
    for name in ("frame_m_s2", "length_m", "commanded_length_m", "identified_hz"):
        np.testing.assert_array_equal(getattr(runs[0], name), getattr(runs[1], name))
    assert np.nanstd(runs[0].length_m) > 1e-4  # it did retune


@pytest.mark.parametrize("policy", [PeakPicking(update_s=0.5, window_s=4.0),
                                    ZeroCrossing(update_s=0.5, window_s=2.0)])  # fmt: skip
def test_identification_finds_a_noisy_sine(policy) -> None:
    context = Context(FS, STAND, 0.005, 0.08)
    policy.start(context)
    rng = np.random.default_rng(0)
    t = np.arange(int(6 * FS)) / FS
    y = 1.2 * np.sin(2 * np.pi * 4.47 * t + 0.3) + rng.normal(0, 0.05, t.size)
    command = None
    for lo in range(0, t.size, 200):
        command = policy.step(t[lo : lo + 200], y[lo : lo + 200])
    assert command is not None
    assert command.identified_hz == pytest.approx(4.47, abs=0.02)
    # taken as the frame's resonance: k = m_t w^2 = 0.8 k, for which the best length is 1.57 cm
    assert command.length_m == pytest.approx(0.0157, abs=3e-4)


def test_a_fixed_length_is_solved_in_one_piece_and_agrees_with_the_loop() -> None:
    scenario = Scenario(excitation="step", start_hz=5.0, end_hz=4.5, change_s=3.0)
    fixed = run_policy(STAND, scenario, FixedLength(0.014), Actuator(), 10.0, FS)
    looped = run_policy(STAND, scenario, Hold(), Actuator(), 10.0, FS)
    assert fixed.stats["solver"].startswith("exact")
    scale = np.max(np.abs(fixed.frame_m_s2))
    assert np.max(np.abs(fixed.frame_m_s2 - looped.frame_m_s2)) < 1e-9 * scale


@pytest.mark.parametrize("length_m", [0.014, 0.03])
def test_a_fixed_length_on_a_drifting_frame_is_batched_and_agrees_with_the_loop(
    length_m: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The batched pieces (solve_pieces) against the chunk loop with a constant command (the
    same pieces, one ``propagate_sampled`` each) and against the exact-k(t) Magnus solution."""

    class Constant(Hold):
        def start(self, context: Context) -> Command:
            return Command(length_m)

        def step(self, t_s: np.ndarray, frame_m_s2: np.ndarray) -> Command:
            return Command(length_m)

    scenario = Scenario(excitation="follow", stiffness_change=-0.2, change_s=1.0,
                        change_duration_s=8.0)  # fmt: skip
    import pipeline.adaptive.solver as solver

    with monkeypatch.context() as patch:  # the chunk loop's solver is not called
        patch.setattr(solver, "propagate_sampled", None)
        fixed = run_policy(STAND, scenario, FixedLength(length_m), Actuator(), 10.0, FS)
    looped = run_policy(STAND, scenario, Constant(), Actuator(), 10.0, FS)
    assert "solver" not in fixed.stats  # not the one-piece LTI solution: the frame drifts
    scale = np.max(np.abs(looped.frame_m_s2))
    assert np.max(np.abs(fixed.frame_m_s2 - looped.frame_m_s2)) < 1e-12 * scale
    for key in ("exact_samples", "magnus_samples", "pieces"):
        assert fixed.stats[key] == looped.stats[key]
    assert fixed.stats["pieces"] > 100  # the drift is held over many pieces
    for name in ("length_m", "commanded_length_m", "rate_m_s", "frame_hz"):
        np.testing.assert_array_equal(getattr(fixed, name), getattr(looped, name))
    drift = scenario.frame_drift(STAND)
    exact = simulate(STAND, fixed.time_s, excitation=Sampled(fixed.table_m_s2, FS),
                     length=length_m, stiffness=drift.stiffness, solver="magnus")  # fmt: skip
    error = np.max(np.abs(fixed.frame_m_s2 - exact.frame_accel_m_s2))
    assert error < 2e-3 * np.max(np.abs(exact.frame_accel_m_s2))


def test_pieces_with_a_real_mode_are_left_to_the_loop() -> None:
    """An overdamped pendulum (a real mode): the batch declines, the loop solves it."""
    from pipeline.model.solve_lti import propagate_sampled, state_space
    from pipeline.model.solve_pieces import propagate_pieces

    stiff = STAND.replace(pendulum_damping_n_m_s=50 * STAND.pendulum_damping_n_m_s)
    a, b = state_space(stiff, 0.005, kind="base")
    u = np.sin(np.arange(101) / 10)
    assert propagate_pieces(a[None], b[None], u, [(0, 100)], 1 / FS, np.zeros(4)) is None
    a, b = state_space(STAND, 0.02, kind="base")
    one, _ = propagate_sampled(a, b, u, 1 / FS, initial_state=np.full(4, 1e-3))
    two = propagate_pieces(np.stack([a, a]), np.stack([b, b]), u, [(0, 40), (40, 100)],
                           1 / FS, np.full(4, 1e-3))  # fmt: skip
    assert two is not None
    np.testing.assert_allclose(two, one, rtol=0, atol=1e-12 * np.max(np.abs(one)))
