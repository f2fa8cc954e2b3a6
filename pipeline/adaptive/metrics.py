"""The numbers an adaptive study reports for each policy's run.

- ``peak_m_s2``: the largest |frame acceleration| over the run;
- ``rms_m_s2``: its RMS over the run;
- ``steady_m_s2``: the steady amplitude sqrt(2) x RMS over the final ``steady_window_s`` (for a
  sine, its amplitude; after the drift, what the structure settles to);
- per interval (``intervals`` equal parts of the run): the amplitude sqrt(2) x RMS;
- ``retune_s``: after the scenario's change begins, the time until the cable stays within
  ``tolerance_m`` of the oracle's length (the length the true structure and excitation call
  for) for the rest of the run; NaN when it never does, or nothing changes;
- ``cable_travel_m``: the total distance the cable moved; ``peak_cable_speed_m_s``: its
  largest |l'| (what the policy costs the actuator).
"""

from __future__ import annotations

import math

import numpy as np

from pipeline.adaptive.runner import AdaptiveRun


def amplitude(values: np.ndarray) -> float:
    """sqrt(2) x RMS: the amplitude of a sine, m/s^2."""
    return float(math.sqrt(2.0) * np.sqrt(np.mean(np.square(values)))) if values.size else math.nan


def run_metrics(
    run: AdaptiveRun,
    steady_window_s: float,
    oracle_length_m: np.ndarray | None,
    change_s: float | None,
    tolerance_m: float,
) -> dict[str, float]:
    """The per-run numbers of the module docstring (``oracle_length_m`` on the run's grid)."""
    t, frame = run.time_s, run.frame_m_s2
    steady = frame[t >= t[-1] - steady_window_s]
    out = {
        "peak_m_s2": float(np.max(np.abs(frame))),
        "rms_m_s2": float(np.sqrt(np.mean(frame**2))),
        "steady_m_s2": amplitude(steady),
        "retune_s": math.nan,
        "cable_travel_m": 0.0,
        "peak_cable_speed_m_s": 0.0,
        "final_length_m": float(run.length_m[-1]),
    }
    if np.all(np.isnan(run.length_m)):
        out["final_length_m"] = math.nan
        return out
    out["cable_travel_m"] = float(np.sum(np.abs(np.diff(run.length_m))))
    out["peak_cable_speed_m_s"] = float(np.max(np.abs(run.rate_m_s)))
    if oracle_length_m is not None and change_s is not None and out["cable_travel_m"] > 0:
        off = np.abs(run.length_m - oracle_length_m) > tolerance_m
        after = t >= change_s
        late = np.flatnonzero(off & after)
        if late.size == 0:
            out["retune_s"] = 0.0
        elif late[-1] < t.size - 1:
            out["retune_s"] = float(t[late[-1] + 1] - change_s)
    return out


def interval_amplitudes(run: AdaptiveRun, intervals: int) -> list[tuple[float, float, float]]:
    """(start_s, end_s, amplitude) over ``intervals`` equal parts of the run."""
    t = run.time_s
    edges = np.linspace(t[0], t[-1], intervals + 1)
    rows = []
    for i in range(intervals):
        last = i == intervals - 1
        inside = (t >= edges[i]) & ((t <= edges[i + 1]) if last else (t < edges[i + 1]))
        rows.append((float(edges[i]), float(edges[i + 1]), amplitude(run.frame_m_s2[inside])))
    return rows


def reduction_pct(value: float, reference: float) -> float:
    """100 (1 - value / reference): how much lower ``value`` is than ``reference``, %."""
    if not (math.isfinite(value) and math.isfinite(reference)) or reference <= 0:
        return math.nan
    return 100.0 * (1.0 - value / reference)
