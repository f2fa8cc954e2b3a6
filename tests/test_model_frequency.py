"""Closed-form frequency response against the invariants of physics.md."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.model import (
    StandParameters,
    den_hartog_fixed_frequencies_hz,
    frequency_response,
    natural_frequencies,
    transmissibility,
    tuned_length_m,
)
from pipeline.model.equations import linear_matrices

STAND = StandParameters(0.7, 0.1, 690.8723, 1.759292, 3.543558e-4)

stands = st.builds(
    StandParameters,
    frame_mass_kg=st.floats(0.1, 10),
    pendulum_mass_kg=st.floats(0.01, 2),
    frame_stiffness_n_per_m=st.floats(10, 1e4),
    frame_damping_n_s_per_m=st.floats(0, 20),
    pendulum_damping_n_m_s=st.floats(0, 1e-2),
)
lengths = st.floats(0.005, 1.0)


@given(stands, lengths)
def test_static_limit_is_one_over_k(stand: StandParameters, length_m: float) -> None:
    k = stand.frame_stiffness_n_per_m
    assert frequency_response(stand, length_m, 0.0).x[0] == pytest.approx(1 / k, rel=1e-12)
    # and X/F tends to it continuously: the error shrinks with the frequency
    errors = [abs(frequency_response(stand, length_m, f).x[0] * k - 1) for f in (1e-3, 1e-4)]
    assert errors[1] < 0.2 * errors[0] or errors[1] < 1e-10


@given(stands, lengths)
def test_antiresonance_without_pendulum_damping(stand: StandParameters, length_m: float) -> None:
    stand = stand.replace(pendulum_damping_n_m_s=0.0)
    f_hz = math.sqrt(stand.gravity_m_per_s2 / length_m) / (2 * math.pi)
    response = frequency_response(stand, length_m, f_hz)
    scale = 1 / stand.frame_stiffness_n_per_m
    assert abs(response.x[0]) < 1e-9 * scale
    expected = -1 / (stand.pendulum_mass_kg * stand.gravity_m_per_s2)
    assert response.phi[0] == pytest.approx(expected, rel=1e-7)


@settings(max_examples=50)
@given(st.floats(0.01, 0.5), st.floats(1e-6, 1.0))
def test_den_hartog_fixed_points(mass_ratio: float, damping_scale: float) -> None:
    stand = StandParameters(0.7, 0.7 * mass_ratio, 690.8723, 0.0, 0.0)
    length = tuned_length_m(stand)
    # c_p over several decades: the fixed points do not move
    stand = stand.replace(pendulum_damping_n_m_s=damping_scale * 1e-2)
    low, high = den_hartog_fixed_frequencies_hz(stand)
    ratio = np.abs(frequency_response(stand, length, [low, high]).x)
    ratio *= stand.frame_stiffness_n_per_m
    np.testing.assert_allclose(ratio, math.sqrt(1 + 2 / mass_ratio), rtol=1e-9)


@given(st.floats(0.1, 5), st.floats(0.01, 2), lengths)
def test_free_trolley_pendulum_frequency(mt: float, mp: float, length_m: float) -> None:
    stand = StandParameters(mt, mp, 0.0, 0.0, 0.0)
    modes = natural_frequencies(stand, length_m)
    expected = math.sqrt(9.81 * (mt + mp) / (mt * length_m)) / (2 * math.pi)
    assert modes.frequency_hz.max() == pytest.approx(expected, rel=1e-9)
    assert modes.frequency_hz.min() == pytest.approx(0.0, abs=1e-6)


@given(stands, lengths, st.floats(0.05, 50))
def test_base_equals_force_through_spring_and_damper(
    stand: StandParameters, length_m: float, f_hz: float
) -> None:
    """Base motion x_g acts on the absolute system as the force k x_g + c x_g'."""
    w = 2 * np.pi * f_hz
    force = frequency_response(stand, length_m, f_hz, kind="force")
    base = frequency_response(stand, length_m, f_hz, kind="base")
    drive = stand.frame_stiffness_n_per_m + 1j * w * stand.frame_damping_n_s_per_m
    np.testing.assert_allclose(base.frame_accel, drive * force.x, rtol=1e-8)
    # and the relative formulation's absolute acceleration 1 - w^2 x (input scale 1)
    np.testing.assert_allclose(base.frame_accel, 1 - w**2 * base.x, rtol=1e-8, atol=1e-12)
    # table displacement per table acceleration is -1 / w^2
    np.testing.assert_allclose(base.phi, drive * force.phi / -(w**2), rtol=1e-8)
    np.testing.assert_allclose(
        base.pendulum_accel, drive * force.pendulum_accel / -(w**2), rtol=1e-8
    )


def test_transmissibility_against_direct_solve() -> None:
    f_hz = np.linspace(0.5, 12.0, 7)
    mass, damping, stiffness = linear_matrices(STAND, 0.02)
    load = -np.array([0.8, 0.1 * 0.02])
    expected = []
    for f in f_hz:
        w = 2 * np.pi * f
        q = np.linalg.solve(stiffness - w**2 * mass + 1j * w * damping, load)
        expected.append(1 - w**2 * q[0])
    np.testing.assert_allclose(transmissibility(STAND, 0.02, f_hz), expected, rtol=1e-12)


def test_loading_only_the_trolley_overstates_transmissibility_at_5_hz() -> None:
    """The table load enters both equations; dropping it from the pendulum's costs ~23 %."""
    w = 2 * np.pi * 5.0
    mass, damping, stiffness = linear_matrices(STAND, 0.02)
    wrong = np.linalg.solve(stiffness - w**2 * mass + 1j * w * damping, [-0.8, 0.0])
    right = abs(transmissibility(STAND, 0.02, 5.0)[0])
    assert abs(1 - w**2 * wrong[0]) / right == pytest.approx(1.23, abs=0.01)


def test_locked_and_absent_are_single_degree_of_freedom() -> None:
    f_hz = np.array([1.0, 4.68, 5.0, 9.0])
    w = 2 * np.pi * f_hz
    k, c = STAND.frame_stiffness_n_per_m, STAND.frame_damping_n_s_per_m
    for mode, mass in (("absent", 0.7), ("locked", 0.8)):
        expected = (k + 1j * w * c) / (k - w**2 * mass + 1j * w * c)
        got = transmissibility(STAND, None, f_hz, pendulum=mode)
        np.testing.assert_allclose(got, expected, rtol=1e-12)
    locked = frequency_response(STAND, None, f_hz, kind="base", pendulum="locked")
    np.testing.assert_allclose(locked.pendulum_accel, locked.frame_accel)


def test_modes_of_the_shipped_stand() -> None:
    frame = natural_frequencies(STAND, None, pendulum="absent")
    assert frame.frequency_hz[0] == pytest.approx(5.0, rel=1e-6)
    assert frame.damping_ratio[0] == pytest.approx(0.04, rel=1e-5)
    split = natural_frequencies(STAND, 0.02)
    assert split.frequency_hz.size == 2
    assert split.frequency_hz[0] < 5.0 < split.frequency_hz[1]


def test_paper_table_one_gives_the_same_reduction_for_every_length() -> None:
    """physics.md: with Table I all three lengths give the same 11.5 % reduction at 5 Hz."""
    table_one = StandParameters(0.7, 0.1, 80.0, 10.0, 10.0)
    assert table_one.frame_frequency_hz == pytest.approx(1.70, abs=0.005)
    assert table_one.frame_damping_ratio == pytest.approx(0.67, abs=0.005)
    reference = abs(transmissibility(table_one, None, 5.0, pendulum="absent")[0])
    for length in (0.02, 0.05, 0.075):
        reduction = 1 - abs(transmissibility(table_one, length, 5.0)[0]) / reference
        assert reduction == pytest.approx(0.115, abs=0.001)


def test_shipped_campaign_against_the_paper_series() -> None:
    """campaigns/paper-5hz.toml: the no-pendulum run at 4.8 m/s^2 and 2 cm at ~0.37 of it, as
    physics.md says; the measured 5 cm / 7 cm ordering (5 cm worse) is not reproduced by a
    linear point-mass model, and this test records that rather than hiding it."""
    import dataclasses
    from pathlib import Path

    from pipeline.config import load_campaign

    path = Path(__file__).resolve().parents[1] / "campaigns" / "paper-5hz.toml"
    campaign = load_campaign(path)
    stand = StandParameters(**dataclasses.asdict(campaign.stand))
    amplitude = campaign.acquisition.virtual.table_accel_amplitude_m_per_s2
    reference = abs(transmissibility(stand, None, 5.0, pendulum="absent")[0]) * amplitude
    assert reference == pytest.approx(4.8, abs=0.01)  # measured: 4.8 m/s^2
    peaks = {run.id: abs(transmissibility(stand, run.length_m, 5.0)[0]) * amplitude
             for run in campaign.runs if run.length_m is not None}  # fmt: skip
    assert peaks["l020"] / reference == pytest.approx(0.37, abs=0.01)  # measured: 0.40
    assert peaks["l050"] < peaks["l070"]  # measured: 3.7 (5 cm) > 3.2 (7 cm)
