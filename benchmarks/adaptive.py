"""Benchmark: a 100 s adaptive run at 12.8 kHz with a controller stepping every 0.1 s.

Run with ``uv run python benchmarks/adaptive.py`` (``--seconds 20`` for a quicker look).
Target: each controller's run under 10 s of compute. The baseline measured in the same run is
the fixed-length exact LTI solve of the same table signal (``simulate_base``), so the printed
ratios say what the chunk loop, the actuator, the Magnus stretches while the cable moves and
the policy itself cost on top of the fastest solve there is.
"""

from __future__ import annotations

import argparse
import time

import common  # noqa: F401  # isort: skip (first: BLAS on one thread, as in aptmd)
import numpy as np

from pipeline.adaptive.actuator import Actuator
from pipeline.adaptive.policies import FixedLength, Oracle, PeakPicking, ZeroCrossing
from pipeline.adaptive.runner import run_policy
from pipeline.adaptive.scenario import Scenario
from pipeline.model import StandParameters, simulate_base

STAND = StandParameters(0.7, 0.1, 690.8723, 1.759292, 3.543558e-4)
SAMPLE_RATE_HZ = 12800.0
TARGET_S = 10.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=100.0)
    args = parser.parse_args()
    seconds = args.seconds
    scenario = Scenario(
        excitation="follow", stiffness_change=-0.2, change_s=0.0, change_duration_s=seconds
    )
    t = np.arange(round(seconds * SAMPLE_RATE_HZ) + 1) / SAMPLE_RATE_HZ
    table, _ = scenario.table(STAND, t)
    simulate_base(STAND, 0.0136, table[:1000], SAMPLE_RATE_HZ)  # warm the imports
    start = time.perf_counter()
    simulate_base(STAND, 0.0136, table, SAMPLE_RATE_HZ)
    baseline = time.perf_counter() - start
    print(f"{seconds:g} s at {SAMPLE_RATE_HZ:g} Hz, stiffness -20 % over the run, excitation at")
    print("the frame's resonance, chunks of 0.1 s, sensor noise 0.02 m/s^2 RMS")
    print(f"baseline: fixed-length exact LTI solve (simulate_base)      {baseline:6.2f} s")
    policies = [
        FixedLength(0.0136, name="fixed 1.36 cm"),
        Oracle(scenario.truth(STAND, t)),
        PeakPicking(update_s=1.0, window_s=4.0),
        ZeroCrossing(update_s=0.5, window_s=2.0),
    ]
    worst = 0.0
    for policy in policies:
        start = time.perf_counter()
        run = run_policy(STAND, scenario, policy, Actuator(), seconds, SAMPLE_RATE_HZ,
                         noise_rms_m_s2=0.02)  # fmt: skip
        elapsed = time.perf_counter() - start
        worst = max(worst, elapsed) if policy.name != "fixed 1.36 cm" else worst
        moving = run.stats["magnus_samples"] / (t.size - 1)
        print(
            f"{policy.name:>16}: {elapsed:6.2f} s ({elapsed / baseline:5.1f}x the baseline; "
            f"policy {run.stats['policy_s']:.2f} s; cable moving {100 * moving:4.1f} % of samples)"
        )
    limit = TARGET_S * seconds / 100
    verdict = "met" if worst < limit else "NOT met"
    print(f"target: each controller under {limit:g} s: {verdict} ({worst:.2f} s)")


if __name__ == "__main__":
    main()
