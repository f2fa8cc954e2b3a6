"""Benchmark: a 100 s matching case at 12.8 kHz against scipy.signal.lsim, and a varying length.

Run with ``uv run python benchmarks/simulate.py`` (add ``--seconds 20`` for a quicker look).
Targets: at least 10x faster than lsim, agreement within 1e-6 relative, at least 200x faster
than real time. Varying-length runs (Magnus sample by sample, and the ODE path) are timed and
reported.
"""

from __future__ import annotations

import argparse
import time

import common  # noqa: F401  # isort: skip (first: BLAS on one thread, as in aptmd)
import numpy as np

from pipeline.model import Sampled, Sine, SmoothLength, StandParameters, simulate, simulate_base
from pipeline.model.solve_lti import derivatives, state_space

STAND = StandParameters(0.7, 0.1, 690.8723, 1.759292, 3.543558e-4)
SAMPLE_RATE_HZ = 12800.0
LENGTH_M = 0.02


def table_signal(seconds: float) -> np.ndarray:
    """A crank-like table acceleration: 5 Hz sine, a harmonic, and seeded noise (m/s^2)."""
    t = np.arange(int(seconds * SAMPLE_RATE_HZ)) / SAMPLE_RATE_HZ
    rng = np.random.default_rng(1)
    signal = 0.383 * np.sin(2 * np.pi * 5.02 * t) + 0.03 * np.sin(2 * np.pi * 10.04 * t + 0.3)
    return signal + 0.02 * rng.standard_normal(t.size)


def best_of(repeats: int, function, *args, **kwargs):
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = function(*args, **kwargs)
        times.append(time.perf_counter() - start)
    return min(times), result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=100.0)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    from scipy.signal import lsim

    u = table_signal(args.seconds)
    t = np.arange(u.size) / SAMPLE_RATE_HZ
    simulate_base(STAND, LENGTH_M, u[:1000], SAMPLE_RATE_HZ)  # warm the imports
    fast_s, fast = best_of(args.repeats, simulate_base, STAND, LENGTH_M, u, SAMPLE_RATE_HZ)
    a, b = state_space(STAND, LENGTH_M, kind="base")
    system = (a, b[:, None], np.eye(4), np.zeros((4, 1)))
    lsim_s, (_, _, states) = best_of(1, lsim, system, u, t, interp=True)
    reference = derivatives(a, b, states.T, u)[2] + u
    error = np.max(np.abs(fast.frame_accel_m_s2 - reference)) / np.max(np.abs(reference))
    x_error = np.max(np.abs(fast.x_m - states[:, 0])) / np.max(np.abs(states[:, 0]))
    print(f"matching case: {args.seconds:g} s at {SAMPLE_RATE_HZ:g} Hz ({u.size} samples)")
    print(f"  simulate_base          {fast_s:8.3f} s")
    print(f"  scipy.signal.lsim      {lsim_s:8.3f} s")
    print(f"  speed-up vs lsim       {lsim_s / fast_s:8.1f} x   (target >= 10)")
    print(f"  faster than real time  {args.seconds / fast_s:8.0f} x   (target >= 200)")
    print(f"  max relative error     {error:8.1e}     (target <= 1e-6; x: {x_error:.1e})")

    excitation = Sampled(u, SAMPLE_RATE_HZ)
    retune = SmoothLength(0.05, 0.02, 0.5 * args.seconds, 2.0)
    sweep = SmoothLength(0.05, 0.02, 0.0, args.seconds)
    cases = [
        ("retuned 5 -> 2 cm over 2 s mid-run, table signal", retune, excitation, "auto"),
        ("5 -> 2 cm over the whole run, table signal", sweep, excitation, "auto"),
        ("5 -> 2 cm over the whole run, nominal sine, ODE path", sweep, Sine(0.383, 5.0), "ode"),
    ]
    print("varying length:")
    for title, schedule, drive, solver in cases:
        seconds, result = best_of(1, simulate, STAND, t, excitation=drive, length=schedule,
                                  solver=solver)  # fmt: skip
        print(f"  {title}")
        print(f"    {seconds:8.3f} s  ({args.seconds / seconds:6.0f} x real time)  "
              f"{result.metadata['solver']}")  # fmt: skip


if __name__ == "__main__":
    main()
