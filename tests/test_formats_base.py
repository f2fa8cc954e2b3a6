"""What every reader shares: the regularity of a time column."""

from __future__ import annotations

import numpy as np


def median_rule(time_s: np.ndarray) -> float | None:
    """The definition, whole-array: every step within tolerance of the median step."""
    from pipeline.formats.base import REGULAR_ABS_TOL_S, REGULAR_REL_TOL

    steps = np.diff(time_s)
    median = float(np.median(steps))
    if median <= 0:
        return None
    if np.max(np.abs(steps - median)) > max(REGULAR_REL_TOL * median, REGULAR_ABS_TOL_S):
        return None
    return (time_s.size - 1) / float(time_s[-1] - time_s[0])


def test_regularity_from_the_steps_spread_is_the_median_rule() -> None:
    """regular_rate_hz decides from the least and greatest step (found block by block) and
    takes the median only when their spread lies between one and two tolerances: the same
    answer as the median rule, jitter below, at and above the tolerance, printed times,
    repeated time stamps, and columns longer than a block."""
    from pipeline.formats.base import _STEP_BLOCK, regular_rate_hz

    rng = np.random.default_rng(0)
    answers = set()
    for k in range(600):
        n = int(rng.integers(3, 3000)) if k % 50 else _STEP_BLOCK + 777
        step = 10 ** rng.uniform(-6, 0)
        jitter = rng.choice([0, 1e-4, 5e-4, 9e-4, 1e-3, 1.5e-3, 2e-3, 5e-3]) * step
        t = np.cumsum(np.full(n, step) + rng.uniform(-jitter, jitter, n))
        if k % 7 == 0:
            t = np.round(t, 6)
        if k % 23 == 0:
            t[int(rng.integers(1, n))] = t[0]
        expected = median_rule(t)
        assert regular_rate_hz(t) == expected, (n, step, jitter)
        answers.add(expected is None)
    assert answers == {True, False}  # both regular and irregular columns were met
