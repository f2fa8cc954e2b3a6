"""The margins of adaptive retuning on this stand: each controller against the best fixed
length, in the scenarios that decide whether retuning pays.

Run with ``uv run python benchmarks/adaptive_margins.py`` (``--seconds``, ``--rate`` to
change the runs, ``--samples`` for the robustness sample of the first scenario). Prints, per
scenario, the steady amplitude at the end (sqrt(2) RMS over the last 10 s) of every policy
and how much lower it is than the best fixed length's (found by search on the RMS over the
whole run). Not a speed benchmark: the numbers are the study's findings (docs/adaptive.md).
"""

from __future__ import annotations

import argparse
import time

import common  # noqa: F401  # isort: skip (first: BLAS on one thread, as in aptmd)
import numpy as np

from pipeline.adaptive.study import run_study
from pipeline.config_adaptive import ActuatorSettings, AdaptiveStudy
from pipeline.model import StandParameters

STAND = StandParameters(0.7, 0.1, 690.8723, 1.759292, 3.543558e-4)


def scenarios(seconds: float) -> dict[str, dict]:
    ramp = {"drift": "ramp", "change_s": 0.0, "change_duration_s": seconds}
    return {
        "-20 % ramp, follow": {"stiffness_change": -0.2, **ramp},
        "-5 % ramp, follow": {"stiffness_change": -0.05, **ramp},
        "-20 % ramp, follow, cable 0.005 mm/s": {
            "stiffness_change": -0.2, **ramp,
            "actuator": ActuatorSettings(max_rate_m_per_s=5e-6),
        },
        "+20 % ramp, follow": {"stiffness_change": 0.2, **ramp},
        "-20 % step at 30 %, follow": {
            "stiffness_change": -0.2, "drift": "step", "change_s": 0.3 * seconds,
            "change_duration_s": 0.05,
        },
        "sweep 3-7 Hz, no drift": {"excitation": "sweep", "start_hz": 3.0, "end_hz": 7.0},
        "random 2-10 Hz, -20 % ramp": {
            "excitation": "random", "amplitude_m_per_s2": 0.3, "stiffness_change": -0.2, **ramp,
        },
    }  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--rate", type=float, default=500.0)
    parser.add_argument("--samples", type=int, default=6)
    parser.add_argument("--only", type=int, default=None, help="run only scenario N (from 0)")
    args = parser.parse_args()
    names = ("nominal", "best-fixed", "oracle", "peak-picking", "zero-crossing")
    print(f"{args.seconds:g} s at {args.rate:g} Hz; steady amplitude (m/s^2) over the last 10 s,")
    print("and in brackets how much lower than the best fixed length's (%)")
    for i, (label, settings) in enumerate(scenarios(args.seconds).items()):
        if args.only is not None and i != args.only:
            continue
        samples = args.samples if i == 0 else 0
        study = AdaptiveStudy(kind="adaptive", duration_s=args.seconds, sample_rate_hz=args.rate,
                              robustness_samples=samples, **settings)  # fmt: skip
        start = time.perf_counter()
        result = run_study(STAND, study, args.rate, 0.383)
        rows = {row["policy"]: row for row in result.metrics}
        cells = [f"{n} {rows[n]['steady_m_s2']:.3f} ({rows[n]['vs_best_fixed_pct']:+.1f})"
                 for n in names]  # fmt: skip
        print(f"{label}: best fixed {100 * result.best_fixed_m:.2f} cm; none "
              f"{rows['none']['steady_m_s2']:.3f}; " + "; ".join(cells)
              + f"  [{time.perf_counter() - start:.0f} s]")  # fmt: skip
        if samples:
            for name in names:
                values = np.array([r["vs_best_fixed_pct"] for r in result.robustness
                                   if r["policy"] == name])  # fmt: skip
                print(
                    f"    robustness ({samples} stands, k +-10 %, c_p +-50 %), {name}: lower "
                    f"than best fixed by median {np.median(values):+.1f} % "
                    f"(min {values.min():+.1f}, max {values.max():+.1f})"
                )


if __name__ == "__main__":
    main()
