"""The paper's printed equations, kept as a named variant: right at constant l, wrong otherwise."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import ConfigError
from pipeline.model import Sine, SmoothLength, StandParameters, simulate
from pipeline.model.equations import linear_matrices

STAND = StandParameters(0.7, 0.1, 690.8723, 1.759292, 3.543558e-4)
FREE = StandParameters(0.7, 0.1, 0.0, 0.0, 0.0)
NOTHING = Sine(0.0, 1.0)
RETUNE = SmoothLength(0.05, 0.02, 0.2, 0.5)


def test_paper_matrices_equal_the_correct_ones_at_constant_length() -> None:
    for a, b in zip(linear_matrices(STAND, 0.05), linear_matrices(STAND, 0.05, equations="paper"),
                    strict=True):  # fmt: skip
        np.testing.assert_array_equal(a, b)


def test_paper_matrices_differ_when_the_length_varies() -> None:
    _, c_ok, k_ok = linear_matrices(STAND, 0.05, -0.1, 0.4)
    _, c_paper, k_paper = linear_matrices(STAND, 0.05, -0.1, 0.4, equations="paper")
    assert c_paper[0, 1] == pytest.approx(0.1 * -0.1) and c_ok[0, 1] == pytest.approx(
        2 * 0.1 * -0.1
    )
    assert c_paper[1, 0] == pytest.approx(0.1 * -0.1) and c_ok[1, 0] == 0.0
    assert k_paper[0, 1] == 0.0 and k_ok[0, 1] == pytest.approx(0.1 * 0.4)


def test_paper_simulation_equals_correct_at_constant_length() -> None:
    t = np.linspace(0, 2, 4001)
    options = {"excitation": Sine(0.383, 5.0), "length": 0.05, "solver": "ode", "rtol": 1e-10}
    correct = simulate(STAND, t, **options)
    paper = simulate(STAND, t, **options, equations="paper")
    np.testing.assert_allclose(paper.frame_accel_m_s2, correct.frame_accel_m_s2, atol=1e-9)


def _linear_momentum(run, schedule, t):
    l, ld, _ = schedule(t)  # noqa: E741 (the cable length)
    return 0.8 * run.xd_m_s + 0.1 * (ld * run.phi_rad + l * run.phid_rad_s)


def test_paper_equations_break_momentum_conservation_when_the_length_varies() -> None:
    t = np.linspace(0, 1.5, 3001)
    options = {"excitation": NOTHING, "length": RETUNE, "kind": "force", "rtol": 1e-11}
    options.update(atol=1e-13, initial_state=[0, 0.3, 0.01, 2.0])
    correct = _linear_momentum(simulate(FREE, t, **options), RETUNE, t)
    paper = _linear_momentum(simulate(FREE, t, **options, equations="paper"), RETUNE, t)
    scale = 0.1 * 0.05 * 2.0
    assert np.ptp(correct) < 1e-9 * scale
    assert np.ptp(paper) > 1e-2 * scale  # not a round-off effect: millions of times larger


def test_paper_equations_break_galilean_invariance() -> None:
    t = np.linspace(0, 1.5, 1501)
    options = {"excitation": NOTHING, "length": RETUNE, "kind": "force", "rtol": 1e-11}
    options["atol"] = 1e-13

    def phi(equations: str, velocity: float) -> np.ndarray:
        state = [0, 0.2, velocity, 0]
        return simulate(FREE, t, **options, equations=equations, initial_state=state).phi_rad

    assert np.abs(phi("correct", 0.5) - phi("correct", 0.0)).max() < 1e-9
    assert np.abs(phi("paper", 0.5) - phi("paper", 0.0)).max() > 1e-3


def test_paper_nonlinear_equations_are_refused() -> None:
    with pytest.raises(ConfigError, match="dimensionally inconsistent"):
        simulate(STAND, np.linspace(0, 1, 11), excitation=NOTHING, length=0.05,
                 equations="paper", nonlinear=True)  # fmt: skip


def test_metadata_names_the_paper_equations() -> None:
    t = np.linspace(0, 1, 101)
    run = simulate(STAND, t, excitation=Sine(0.383, 5.0), length=RETUNE, equations="paper")
    assert run.metadata["equations"] == "paper"
