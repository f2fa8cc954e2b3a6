"""An adaptive scenario: how the structure drifts and what the table does, in one object.

``excitation``: ``"follow"`` (a sine at the frame's current natural frequency, the worst case),
``"sweep"`` (start_hz to end_hz over the run), ``"step"`` (start_hz, then end_hz from
``change_s``), ``"sine"`` (start_hz throughout) or ``"random"`` (flat PSD on [low_hz, high_hz],
``amplitude_m_s2`` its RMS, seeded). The frame stiffness changes by ``stiffness_change``
(a fraction: -0.2 is 20 % softer) and its damping by ``damping_change``, as a ``"ramp"`` over
[change_s, change_s + change_duration_s] or a quick ``"step"`` at ``change_s``.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.config_stand import run_setting
from pipeline.model import StandParameters
from pipeline.model.drift import ConstantCoefficient, FrameDrift, RampCoefficient, StepCoefficient
from pipeline.model.scenarios import (
    band_limited_random,
    following_resonance,
    frame_frequency_hz,
    frequency_step,
    sweep,
)

if TYPE_CHECKING:
    from pipeline.config import Run


@dataclasses.dataclass(frozen=True)
class Scenario:
    """See the module docstring; frequencies in Hz, times in s, changes as fractions."""

    excitation: str = "follow"
    amplitude_m_s2: float = 0.383
    start_hz: float = 5.0
    end_hz: float = 5.0
    low_hz: float = 2.0
    high_hz: float = 10.0
    seed: int = 1
    drift: str = "ramp"
    stiffness_change: float = 0.0
    damping_change: float = 0.0
    change_s: float = 0.0
    change_duration_s: float = 0.05

    def frame_drift(self, stand: StandParameters) -> FrameDrift:
        """k(t) and c(t) of the drifting frame around the stand's values."""
        k, c = stand.frame_stiffness_n_per_m, stand.frame_damping_n_s_per_m
        kind = RampCoefficient if self.drift == "ramp" else StepCoefficient

        def schedule(value: float, change: float) -> Any:
            if change == 0:
                return ConstantCoefficient(value)
            return kind(value, value * (1 + change), self.change_s, self.change_duration_s)

        return FrameDrift(schedule(k, self.stiffness_change), schedule(c, self.damping_change))

    def table(self, stand: StandParameters, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Table acceleration (m/s^2) and its instantaneous frequency (Hz, NaN if random)."""
        a = self.amplitude_m_s2
        if self.excitation == "follow":
            stiffness = self.frame_drift(stand).stiffness
            return following_resonance(t_s, a, stand.frame_mass_kg, stiffness)
        if self.excitation == "sweep":
            return sweep(t_s, a, self.start_hz, self.end_hz)
        if self.excitation == "step":
            return frequency_step(t_s, a, self.start_hz, self.end_hz, self.change_s)
        if self.excitation == "sine":
            return sweep(t_s, a, self.start_hz, self.start_hz)
        return band_limited_random(t_s, a, self.low_hz, self.high_hz, self.seed)

    def truth(self, stand: StandParameters, t_s: np.ndarray) -> Any:
        """t -> (true k, true excitation frequency) for the oracle, from the sampled truth."""
        drift = self.frame_drift(stand)
        _, f = self.table(stand, t_s)
        fs = (t_s.size - 1) / (t_s[-1] - t_s[0])

        def at(t: float) -> tuple[float, float]:
            i = min(max(round((t - t_s[0]) * fs), 0), t_s.size - 1)
            return float(drift.stiffness(t)[0]), float(f[i])

        return at

    def true_frame_hz(self, stand: StandParameters, t_s: np.ndarray) -> np.ndarray:
        """The frame's natural frequency sqrt(k(t) / m_t) / 2 pi along the run, Hz."""
        return frame_frequency_hz(stand.frame_mass_kg, self.frame_drift(stand).stiffness, t_s)

    @property
    def change_window_s(self) -> tuple[float, float] | None:
        """(start, end) of the change a controller must follow; None if nothing changes."""
        changes = self.stiffness_change != 0 or self.damping_change != 0
        if self.excitation == "step":
            return (self.change_s, self.change_s + 0.5)
        if not changes:
            return None
        duration = self.change_duration_s
        return (self.change_s, self.change_s + duration)

    def describe(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        out["change_window_s"] = self.change_window_s
        return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in out.items()}


def run_drift(stand: StandParameters, run: Run) -> FrameDrift | None:
    """A recorded run's imposed k(t) and c(t) on the virtual stand, from its drift keys
    (defaults as an adaptive study's), around ``stand`` (the campaign's ``[stand]``); None
    when it imposes no change."""
    keys = ("drift", "stiffness_change", "damping_change", "change_s", "change_duration_s")
    scenario = Scenario(**{key: run_setting(run, key) for key in keys})
    if scenario.stiffness_change == 0 and scenario.damping_change == 0:
        return None
    return scenario.frame_drift(stand)
