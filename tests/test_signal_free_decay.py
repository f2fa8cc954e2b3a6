"""Free-decay estimators against closed forms: damped sines at known f_n and zeta, at 8 and at
1000 samples per cycle, with Gaussian noise (the accuracy stated in pipeline/signal/free_decay.py
and docs/cleaning-and-metrics.md)."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.signal import InsufficientSignalError
from pipeline.signal.free_decay import free_decay

F_N = 3.0
SEEDS = range(10)
# samples per cycle: (f_n rel. error, zeta_logdec rel. error, zeta_envelope rel. error)
ACCURACY = {8: (1e-3, 0.05, 0.02), 1000: (1e-4, 0.01, 0.01)}


def damped(spc: float, zeta: float, seed: int, *, noise: float = 0.01, jitter: float = 0.0):
    """A damped sine of natural frequency F_N and unit initial amplitude, down to 0.5 %."""
    fs = spc * F_N
    wn = 2 * np.pi * F_N
    wd = wn * np.sqrt(1 - zeta**2)
    n = int(np.log(200) / (zeta * wn) * fs)
    rng = np.random.default_rng(seed)
    t = (np.arange(n) + jitter * rng.uniform(-1, 1, n)) / fs
    x = np.exp(-zeta * wn * t) * np.cos(wd * t) + noise * rng.standard_normal(n)
    return t, x


@pytest.mark.parametrize("spc", sorted(ACCURACY))
@pytest.mark.parametrize("zeta", [0.02, 0.05])
def test_estimators_meet_the_stated_accuracy(spc: int, zeta: float) -> None:
    tol_f, tol_ld, tol_env = ACCURACY[spc]
    for seed in SEEDS:
        r = free_decay(*damped(spc, zeta, seed), 0.05)
        assert r.problems == ()
        assert r.natural_frequency_hz == pytest.approx(F_N, rel=tol_f)
        assert r.damping_ratio_logdec == pytest.approx(zeta, rel=tol_ld)
        assert r.damping_ratio_envelope == pytest.approx(zeta, rel=tol_env)
        assert r.samples_per_cycle == pytest.approx(spc, rel=0.01)
        # the stated standard deviations are of the size of the errors
        assert abs(r.natural_frequency_hz - F_N) < 4 * r.natural_frequency_hz_std
        assert abs(r.damping_ratio_envelope - zeta) < 4 * r.damping_ratio_envelope_std
        assert abs(r.damping_ratio_logdec - zeta) < 4 * r.damping_ratio_logdec_std
        assert 0 < r.damping_ratio_envelope_std < 0.02 * zeta


@pytest.mark.parametrize("seed", range(5))
def test_a_long_quiet_tail_after_the_decay_does_not_move_the_estimates(seed: int) -> None:
    """A record that goes on long after the decay has died (released, then left recording):
    the tail's rare noise excursions beyond 3 sigma are no oscillation cycles."""
    fs, zeta = 40 * F_N, 0.05
    t = np.arange(int(60 * fs)) / fs
    wn = 2 * np.pi * F_N
    rng = np.random.default_rng(seed)
    x = np.exp(-zeta * wn * t) * np.cos(wn * np.sqrt(1 - zeta**2) * t)
    r = free_decay(t, x + 0.002 * rng.standard_normal(t.size), 0.05)
    assert r.problems == ()
    assert r.natural_frequency_hz == pytest.approx(F_N, rel=1e-3)
    assert r.damping_ratio_envelope == pytest.approx(zeta, rel=0.02)
    assert r.damping_ratio_logdec == pytest.approx(zeta, rel=0.05)


@pytest.mark.parametrize("spc", sorted(ACCURACY))
def test_settling_time_within_its_resolution(spc: int) -> None:
    zeta = 0.03
    t, x = damped(spc, zeta, 1, noise=1e-4)
    r = free_decay(t, x, 0.05)
    exact = np.log(1 / 0.05) / (zeta * 2 * np.pi * F_N)  # envelope down to 5 % of the peak
    assert r.settling_time_resolution_s == pytest.approx(0.5 / (F_N * np.sqrt(1 - zeta**2)), 1e-3)
    # the last crest above the band is seen; the envelope crosses within half a period
    assert exact - r.settling_time_resolution_s - 1 / (spc * F_N) <= r.settling_time_s <= exact


def test_irregular_sparse_samples_like_a_phone_record() -> None:
    # 6 samples per cycle, time stamps jittered by up to 30 % of a step (the IITGN records)
    r = free_decay(*damped(6, 0.04, 3, jitter=0.3), 0.05)
    assert r.natural_frequency_hz == pytest.approx(F_N, rel=3e-3)
    assert r.damping_ratio_envelope == pytest.approx(0.04, rel=0.08)
    assert r.damping_ratio_logdec == pytest.approx(0.04, rel=0.15)
    assert np.isfinite(r.settling_time_s) and r.settling_time_resolution_s > 0.5 / F_N


def test_the_decay_starts_at_the_largest_excursion_after_the_release() -> None:
    t, x = damped(50, 0.03, 2)
    quiet = np.arange(1, 301) / (50 * F_N)
    t2 = np.concatenate([quiet - quiet[-1] - 1 / (50 * F_N), t]) + 2.0
    x2 = np.concatenate([0.01 * np.random.default_rng(0).standard_normal(300), x])
    r = free_decay(t2 - t2[0], x2, 0.05, start_s=1.0)
    assert r.decay_start_s == pytest.approx(t2[300] - t2[0], abs=0.05)
    assert r.damping_ratio_envelope == pytest.approx(0.03, rel=0.02)


def test_settling_is_measured_from_the_onset_of_a_decay_after_a_quiet_stretch() -> None:
    """An impact 3 s into a record (a pre-trigger stretch of noise before it): the settling
    time is the decay's own, within its resolution of the closed form, not 3 s longer, and a
    note says where it was measured from. From the onset of a decay released at the start,
    nothing changes and nothing is said."""
    zeta, spc = 0.03, 200
    t, x = damped(spc, zeta, 1, noise=1e-4)
    exact = np.log(1 / 0.05) / (zeta * 2 * np.pi * F_N)
    quiet = np.arange(3 * spc * F_N) / (spc * F_N)
    noise = 1e-4 * np.random.default_rng(5).standard_normal(quiet.size)
    r = free_decay(np.concatenate([quiet, t + 3.0]), np.concatenate([noise, x]), 0.05)
    assert r.settling_from_s == pytest.approx(3.0, abs=1e-9)
    assert exact - r.settling_time_resolution_s - 1 / (spc * F_N) <= r.settling_time_s <= exact
    assert "settling time: measured from the decay's onset at 3 s" in " ".join(r.problems)
    r = free_decay(t, x, 0.05)
    assert r.settling_from_s == 0.0 and not any("onset" in p for p in r.problems)


def test_a_later_smaller_impact_extends_the_settling_time_and_is_said() -> None:
    """Two impacts 6 s apart, the second at half the first: the settling time runs from the
    first's onset to the second's last exit; a note names the second event."""
    zeta, spc = 0.03, 200
    t, x = damped(spc, zeta, 1, noise=1e-4)  # 9.4 s, inside the band from 5.2 s
    gap = np.arange(0.5 * spc * F_N) / (spc * F_N)  # then 0.5 s of noise: 4.7 s of quiet
    t2 = np.concatenate([t, t[-1] + 1 / (spc * F_N) + gap, t + t[-1] + 0.5 + 2 / (spc * F_N)])
    x2 = np.concatenate([x, 1e-4 * np.random.default_rng(2).standard_normal(gap.size), 0.5 * x])
    r = free_decay(t2, x2, 0.05)
    exact = np.log(1 / 0.05) / (zeta * 2 * np.pi * F_N)
    second = t[-1] + 0.5 + 2 / (spc * F_N)
    assert r.settling_from_s == 0.0
    # the second decay leaves the 5 % band (of the first's peak) until its envelope is at 10 %
    expected = second + np.log(0.5 / 0.05) / (zeta * 2 * np.pi * F_N)
    assert r.settling_time_s == pytest.approx(expected, abs=r.settling_time_resolution_s + 1 / spc)
    assert any(p.startswith("settling time: the response settled at") for p in r.problems)
    assert exact < second


def test_noise_alone_and_too_sparse_samples_are_said() -> None:
    rng = np.random.default_rng(0)
    t = np.arange(500) / 100.0
    r = free_decay(t, rng.standard_normal(500), 0.05)
    assert np.isnan(r.damping_ratio_envelope) or r.problems
    t, x = damped(8, 0.03, 0)
    with pytest.raises(InsufficientSignalError, match="at least 8 needed"):
        free_decay(t[:5], x[:5], 0.05)
