"""The adaptive study: every policy through the campaign's scenario, and the robustness sample.

The policies (``policies`` of the study):

- ``none``: no pendulum mass (the reference every reduction is taken against);
- ``nominal``: the Den Hartog length of the campaign's ``[stand]``, fixed;
- ``best-fixed``: the fixed length that does best in this scenario (on the study's
  ``objective``: the RMS over the whole run by default, or the steady amplitude at its end,
  which picks the length for the final structure with hindsight), found by a
  golden-section search over log(length) between 0.7x the smallest and 1.4x the largest
  quasi-static optimum along the scenario: the fairest fixed rival;
- ``oracle``: retuned to the true current structure and excitation;
- ``peak-picking``, ``zero-crossing``: the identification controllers
  (:mod:`pipeline.adaptive.policies`), with the study's ``update_s`` and ``window_s``;
- plus one fixed policy per ``fixed_lengths_m`` entry (named ``fixed-<cm>cm``).

The controllers' model is always the campaign's ``[stand]``: in the robustness sample the true
stand differs (k and c_p drawn uniformly within the spreads, seeded), the fixed lengths stay
those chosen for ``[stand]``, and the oracle knows the truth.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.adaptive.actuator import Actuator
from pipeline.adaptive.metrics import interval_amplitudes, reduction_pct, run_metrics
from pipeline.adaptive.policies import (
    Context,
    FixedLength,
    Oracle,
    PeakPicking,
    Policy,
    ZeroCrossing,
)
from pipeline.adaptive.runner import AdaptiveRun, run_policy
from pipeline.adaptive.scenario import Scenario
from pipeline.adaptive.tuning import best_length_m
from pipeline.model import StandParameters, tuned_length_m

if TYPE_CHECKING:
    from pipeline.config_adaptive import AdaptiveStudy

GOLDEN = (math.sqrt(5) - 1) / 2
SEARCH_STEPS = 8
IDENTIFYING = ("peak-picking", "zero-crossing")

Progress = Callable[[str], None]


@dataclasses.dataclass
class StudyResult:
    """What :func:`run_study` computed (tables as lists of row dicts)."""

    runs: dict[str, AdaptiveRun]
    metrics: list[dict[str, Any]]
    intervals: list[dict[str, Any]]
    search: list[dict[str, Any]]
    robustness: list[dict[str, Any]]
    best_fixed_m: float
    scenario: Scenario
    actuator: Actuator


def scenario_of(study: AdaptiveStudy, default_amplitude_m_s2: float) -> Scenario:
    amplitude = study.amplitude_m_per_s2 or default_amplitude_m_s2
    return Scenario(
        excitation=study.excitation, amplitude_m_s2=amplitude, start_hz=study.start_hz,
        end_hz=study.end_hz, low_hz=study.low_hz, high_hz=study.high_hz, seed=study.seed,
        drift=study.drift, stiffness_change=study.stiffness_change,
        damping_change=study.damping_change, change_s=study.change_s,
        change_duration_s=study.change_duration_s,
    )  # fmt: skip


def actuator_of(study: AdaptiveStudy) -> Actuator:
    a = study.actuator
    return Actuator(
        min_length_m=a.min_length_m, max_length_m=a.max_length_m,
        max_rate_m_s=a.max_rate_m_per_s, max_accel_m_s2=a.max_accel_m_per_s2,
        dead_band_m=a.dead_band_m, lag_s=a.lag_s,
    )  # fmt: skip


class _Runner:
    """Runs policies for one true stand with the study's settings."""

    def __init__(self, stand: StandParameters, nominal: StandParameters, study: AdaptiveStudy,
                 scenario: Scenario, actuator: Actuator, fs: float) -> None:  # fmt: skip
        self.stand, self.nominal, self.study = stand, nominal, study
        self.scenario, self.actuator, self.fs = scenario, actuator, fs
        self.t = np.arange(round(study.duration_s * fs) + 1) / fs
        self.truth = scenario.truth(stand, self.t)

    def run(self, policy: Policy | None) -> AdaptiveRun:
        s = self.study
        return run_policy(
            self.stand, self.scenario, policy, self.actuator, s.duration_s, self.fs,
            chunk_s=s.chunk_s, controller_stand=self.nominal,
            noise_rms_m_s2=s.noise_rms_m_per_s2, noise_seed=s.seed,
        )  # fmt: skip

    def objective(self, run: AdaptiveRun) -> float:
        m = run_metrics(run, self.study.steady_window_s, None, None, 1.0)
        return m["steady_m_s2"] if self.study.objective == "steady" else m["rms_m_s2"]

    def oracle_lengths(self) -> np.ndarray:
        """The oracle's length command held over each chunk, on the run's grid."""
        oracle = Oracle(self.truth, stand=self.stand)
        a = self.actuator
        oracle.start(Context(self.fs, self.stand, a.min_length_m, a.max_length_m))
        chunk = max(1, round(self.study.chunk_s * self.fs))
        out = np.empty(self.t.size)
        for lo in range(0, self.t.size, chunk):
            out[lo : lo + chunk] = oracle._at(float(self.t[lo])).length_m
        return out

    def quasi_static_range(self) -> tuple[float, float]:
        a = self.actuator
        values = []
        for t in np.linspace(self.t[0], self.t[-1], 9):
            k, f = self.truth(float(t))
            if math.isnan(f):
                f = math.sqrt(k / self.stand.frame_mass_kg) / (2 * math.pi)
            values.append(best_length_m(self.stand, k, f, a.min_length_m, a.max_length_m))
        low = max(a.min_length_m, 0.7 * min(values))
        return low, min(a.max_length_m, max(1.4 * max(values), 1.01 * low))


def best_fixed_length(
    runner: _Runner, progress: Progress | None = None
) -> tuple[float, list[dict[str, Any]]]:
    """Golden-section search over log(length) for the best fixed length (see the module doc)."""
    low, high = (math.log(v) for v in runner.quasi_static_range())
    cache: dict[float, float] = {}
    evaluated: list[dict[str, float]] = []

    def cost(x: float) -> float:
        if x not in cache:
            length = math.exp(x)
            if progress is not None:
                progress(f"best fixed length: trying {100 * length:.3f} cm")
            cache[x] = runner.objective(runner.run(FixedLength(length)))
            evaluated.append({"length_m": length, "objective_m_s2": cache[x]})
        return cache[x]

    a, b = low, high
    c, d = b - GOLDEN * (b - a), a + GOLDEN * (b - a)
    for _ in range(SEARCH_STEPS):
        if cost(c) <= cost(d):
            b, d = d, c
            c = b - GOLDEN * (b - a)
        else:
            a, c = c, d
            d = a + GOLDEN * (b - a)
    best = min(cache, key=cache.get)  # type: ignore[arg-type]
    return math.exp(best), sorted(evaluated, key=lambda row: row["length_m"])


def make_policy(
    name: str, study: AdaptiveStudy, runner: _Runner, best_fixed_m: float
) -> Policy | None:
    """The policy of that name (None for "none")."""
    common: dict[str, Any] = {"update_s": study.update_s, "window_s": study.window_s,
              "low_hz": study.identify_low_hz, "high_hz": study.identify_high_hz}  # fmt: skip
    if name == "none":
        return None
    if name == "nominal":
        return FixedLength(tuned_length_m(runner.nominal), name="nominal")
    if name == "best-fixed":
        return FixedLength(best_fixed_m, name="best-fixed")
    if name == "oracle":
        return Oracle(runner.truth, stand=runner.stand)
    if name == "peak-picking":
        return PeakPicking(**common)
    if name == "zero-crossing":
        return ZeroCrossing(**common)
    length = float(name.removeprefix("fixed-").removesuffix("cm")) / 100
    return FixedLength(length, name=name)


def policy_names(study: AdaptiveStudy) -> list[str]:
    names = list(study.policies)
    if "none" not in names:
        names.insert(0, "none")  # every reduction is taken against it
    names += [f"fixed-{100 * v:g}cm" for v in study.fixed_lengths_m]
    return names


def _compare(rows: list[dict[str, Any]]) -> None:
    """Add the reductions against no damper, the best fixed length and the oracle."""
    steady = {row["policy"]: row["steady_m_s2"] for row in rows}
    for row in rows:
        row["vs_none_pct"] = reduction_pct(row["steady_m_s2"], steady.get("none", math.nan))
        row["vs_best_fixed_pct"] = reduction_pct(
            row["steady_m_s2"], steady.get("best-fixed", math.nan)
        )
        row["vs_oracle_pct"] = reduction_pct(row["steady_m_s2"], steady.get("oracle", math.nan))


def run_study(
    stand: StandParameters,
    study: AdaptiveStudy,
    sample_rate_hz: float,
    default_amplitude_m_s2: float,
    progress: Progress | None = None,
) -> StudyResult:
    """Every policy through the scenario, the metrics, the search and the robustness sample."""
    fs = float(study.sample_rate_hz or sample_rate_hz)
    scenario = scenario_of(study, default_amplitude_m_s2)
    actuator = actuator_of(study)
    runner = _Runner(stand, stand, study, scenario, actuator, fs)
    names = policy_names(study)
    best, search = math.nan, list[dict[str, Any]]()
    needs_best = "best-fixed" in names or study.robustness_samples > 0
    if needs_best:
        best, search = best_fixed_length(runner, progress)
    window = scenario.change_window_s
    change = window[0] if window is not None else None
    oracle_lengths = runner.oracle_lengths()
    runs, rows, intervals = {}, [], []
    for name in names:
        if progress is not None:
            progress(f"policy {name}")
        run = runner.run(make_policy(name, study, runner, best))
        run.policy = name
        runs[name] = run
        metrics = run_metrics(run, study.steady_window_s, oracle_lengths, change,
                              study.retune_tolerance_m)  # fmt: skip
        rows.append({"policy": name, **metrics})  # no wall time: the table is reproducible
        for i, (lo, hi, value) in enumerate(interval_amplitudes(run, study.intervals)):
            intervals.append({"policy": name, "interval": i, "start_s": lo, "end_s": hi,
                              "amplitude_m_s2": value})  # fmt: skip
    _compare(rows)
    robustness = _robustness(stand, study, scenario, actuator, fs, names, best, progress)
    return StudyResult(runs, rows, intervals, search, robustness, best, scenario, actuator)


def _robustness(
    stand: StandParameters,
    study: AdaptiveStudy,
    scenario: Scenario,
    actuator: Actuator,
    fs: float,
    names: list[str],
    best_fixed_m: float,
    progress: Progress | None,
) -> list[dict[str, Any]]:
    """The same comparison on stands drawn around ``stand`` (uniform, seeded)."""
    rng = np.random.default_rng(study.robustness_seed)
    rows: list[dict[str, Any]] = []
    for sample in range(study.robustness_samples):
        k_factor = 1 + rng.uniform(-study.stiffness_spread, study.stiffness_spread)
        cp_factor = 1 + rng.uniform(-study.pendulum_damping_spread, study.pendulum_damping_spread)
        true = stand.replace(
            frame_stiffness_n_per_m=stand.frame_stiffness_n_per_m * k_factor,
            pendulum_damping_n_m_s=stand.pendulum_damping_n_m_s * cp_factor,
        )
        runner = _Runner(true, stand, study, scenario, actuator, fs)
        group = []
        for name in names:
            if progress is not None:
                progress(f"robustness sample {sample + 1}/{study.robustness_samples}: {name}")
            run = runner.run(make_policy(name, study, runner, best_fixed_m))
            metrics = run_metrics(run, study.steady_window_s, None, None, 1.0)
            group.append({
                "sample": sample, "policy": name, "stiffness_factor": k_factor,
                "pendulum_damping_factor": cp_factor, "steady_m_s2": metrics["steady_m_s2"],
                "rms_m_s2": metrics["rms_m_s2"], "peak_m_s2": metrics["peak_m_s2"],
            })  # fmt: skip
        _compare(group)
        rows.extend(group)
    return rows
