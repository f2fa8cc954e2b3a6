"""Tuning design: Den Hartog's optimum of the equivalent absorber, and mistuning."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from pipeline.errors import ConfigError
from pipeline.model import (
    StandParameters,
    den_hartog_fixed_frequencies_hz,
    den_hartog_length_m,
    frequency_response,
    mistuning_table,
    natural_frequencies,
    optimal_damping_ratio,
    optimal_pendulum_damping_n_m_s,
    pure_absorber_length_m,
    transmissibility,
    tuned_length_m,
)

STAND = StandParameters(0.7, 0.1, 690.8723, 1.759292, 3.543558e-4)


def test_tuned_length_formula() -> None:
    mu = 0.1 / 0.7
    assert tuned_length_m(STAND) == pytest.approx(9.81 * (1 + mu) ** 2 * 0.7 / 690.8723)
    assert tuned_length_m(STAND) == pytest.approx(0.012982, abs=1e-6)
    f0 = STAND.frame_frequency_hz
    assert den_hartog_length_m(f0, mu) == pytest.approx(tuned_length_m(STAND), rel=1e-12)
    # the pendulum then runs at w_n / (1 + mu)
    length = den_hartog_length_m(5.0, mu)
    assert math.sqrt(9.81 / length) / (2 * math.pi) == pytest.approx(5.0 / (1 + mu))


def test_pure_absorber_length_puts_the_antiresonance_at_the_frame_frequency() -> None:
    length = pure_absorber_length_m(STAND.frame_frequency_hz)
    undamped_pendulum = STAND.replace(pendulum_damping_n_m_s=0.0)
    t = transmissibility(undamped_pendulum, length, STAND.frame_frequency_hz)
    x = frequency_response(undamped_pendulum, length, STAND.frame_frequency_hz).x
    assert abs(x[0]) < 1e-12
    assert abs(t[0]) < 1.0  # the frame barely moves: only the spring's table load remains


@given(st.floats(0.02, 0.2))
def test_optimal_damping_gives_nearly_equal_peaks(mass_ratio: float) -> None:
    """Den Hartog's damping makes the two peaks of |X k / F| close to sqrt(1 + 2 / mu)."""
    stand = StandParameters(1.0, mass_ratio, 1000.0, 0.0, 0.0)
    length = tuned_length_m(stand)
    stand = stand.replace(pendulum_damping_n_m_s=optimal_pendulum_damping_n_m_s(stand))
    f0 = stand.frame_frequency_hz
    f = np.linspace(0.5 * f0, 1.5 * f0, 40001)
    ratio = np.abs(frequency_response(stand, length, f).x) * 1000.0
    split = np.searchsorted(f, math.sqrt(np.prod(den_hartog_fixed_frequencies_hz(stand))))
    peaks = np.array([ratio[:split].max(), ratio[split:].max()])
    target = math.sqrt(1 + 2 / mass_ratio)
    # every curve passes through the fixed points, so no peak is below them; the optimum's
    # peaks sit just above (Den Hartog's damping is the mean of the two flat-peak values)
    assert np.all(peaks >= target * (1 - 1e-9))
    assert np.all(peaks < target * 1.08)


def test_optimal_damping_ratio_and_its_pendulum_damping() -> None:
    mu = 0.1 / 0.7
    zeta = optimal_damping_ratio(mu)
    assert zeta == pytest.approx(math.sqrt(3 * mu / (8 * (1 + mu) ** 3)))
    length = 0.02
    c_p = optimal_pendulum_damping_n_m_s(STAND, length)
    assert STAND.replace(pendulum_damping_n_m_s=c_p).pendulum_damping_ratio(length) == (
        pytest.approx(zeta)
    )


def test_shipped_damping_is_a_ratio_of_0_2_at_2_cm() -> None:
    assert STAND.pendulum_damping_ratio(0.02) == pytest.approx(0.20, rel=1e-4)


def test_mistuning_table_is_best_near_the_optimum() -> None:
    stand = STAND.replace(pendulum_damping_n_m_s=optimal_pendulum_damping_n_m_s(STAND))
    optimum = tuned_length_m(stand)
    lengths = [optimum * (1 + d) for d in (-0.3, -0.15, 0.0, 0.15, 0.3)]
    table = mistuning_table(stand, lengths)
    assert list(table.columns[:3]) == ["length_m", "pendulum_frequency_hz", "detuning_pct"]
    assert table.loc[2, "detuning_pct"] == pytest.approx(0.0, abs=1e-9)
    peaks = table["peak_compliance_ratio"].to_numpy()
    assert np.argmin(peaks) == 2
    assert table["peak_transmissibility"].iloc[[0, -1]].min() > table["peak_transmissibility"][2]
    reference = abs(transmissibility(stand, None, stand.frame_frequency_hz, pendulum="absent")[0])
    at = table["transmissibility_at_excitation"].to_numpy()
    np.testing.assert_allclose(table["reduction_at_excitation_pct"], 100 * (1 - at / reference))


def test_peak_search_finds_the_mode() -> None:
    table = mistuning_table(STAND, [0.05])
    modes = natural_frequencies(STAND, 0.05)
    assert min(abs(modes.damped_frequency_hz - table["peak_frequency_hz"][0])) < 0.05


@pytest.mark.parametrize(
    "stand",
    [STAND.replace(frame_stiffness_n_per_m=0.0), STAND.replace(pendulum_mass_kg=0.0)],
)
def test_design_needs_a_spring_and_a_pendulum(stand: StandParameters) -> None:
    with pytest.raises(ConfigError):
        tuned_length_m(stand)
