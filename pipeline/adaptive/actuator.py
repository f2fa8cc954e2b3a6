"""The cable actuator between a controller's length command and the cable.

A winch does not jump to a commanded length. This model, advanced sample by sample at the
stand's rate, turns the held command into the length the cable actually takes:

- the command is clipped to the length range [min_length_m, max_length_m];
- a dead band: a new command closer than ``dead_band_m`` to the current target is ignored
  (a stepper does not hunt for a tenth of a millimetre);
- a first-order lag of time constant ``lag_s`` towards the target, limited in rate
  (``max_rate_m_s``) and acceleration (``max_accel_m_s2``), braking in time to stop at the
  target: the wanted rate is sign(e) min(|e| / lag_s, max_rate, sqrt(2 max_accel |e|)) for the
  error e, and the acceleration over each sample interval is the one that reaches it, clipped
  to +-max_accel.

Over each sample interval the acceleration is constant, so the produced length is piecewise
quadratic with a continuous rate: l, l' and l'' are exactly consistent (what the
variable-length equations need), l'' bounded by max_accel. When the cable is within
``SETTLE_M`` of its target at a rate below ``SETTLE_M / lag_s`` it stops there (a jump of at
most 0.1 um, far below any sensor's resolution): the length is then constant and the exact
constant-length solution applies until the next move.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from pipeline.errors import ConfigError

SETTLE_M = 1e-7


@dataclasses.dataclass(frozen=True)
class Actuator:
    """Limits and dynamics of the cable actuator (SI units, see the module docstring)."""

    min_length_m: float = 0.005
    max_length_m: float = 0.08
    max_rate_m_s: float = 0.01
    max_accel_m_s2: float = 0.1
    dead_band_m: float = 1e-4
    lag_s: float = 0.05

    def __post_init__(self) -> None:
        for name in ("min_length_m", "max_rate_m_s", "max_accel_m_s2", "lag_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"actuator {name} = {value!r} must be > 0")
        if not (math.isfinite(self.dead_band_m) and self.dead_band_m >= 0):
            raise ConfigError(f"actuator dead_band_m = {self.dead_band_m!r} must be >= 0")
        if not self.max_length_m > self.min_length_m:
            raise ConfigError(
                f"actuator max_length_m = {self.max_length_m!r} must exceed min_length_m = "
                f"{self.min_length_m!r}"
            )

    def clip(self, length_m: float) -> float:
        return float(min(max(length_m, self.min_length_m), self.max_length_m))

    def describe(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclasses.dataclass
class Motion:
    """The cable over n sample intervals of width ``step_s``: the length, rate and (constant)
    acceleration at the start of each interval; ``length_m`` has n + 1 entries (both ends)."""

    step_s: float
    length_m: np.ndarray
    rate_m_s: np.ndarray
    accel_m_s2: np.ndarray

    @property
    def moving(self) -> np.ndarray:
        """True for the intervals over which the length changes."""
        return np.asarray((self.rate_m_s != 0) | (self.accel_m_s2 != 0))

    def at_samples(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(l, l', l'') at the n + 1 samples; l'' right-continuous (at the end: the last
        interval's)."""
        end_rate = self.rate_m_s[-1:] + self.accel_m_s2[-1:] * self.step_s
        rate = np.concatenate([self.rate_m_s, end_rate])
        accel = np.concatenate([self.accel_m_s2, self.accel_m_s2[-1:]])
        return self.length_m, rate, accel


class CableState:
    """The actuator's state (length, rate, target), advanced one chunk of samples at a time."""

    def __init__(self, actuator: Actuator, length_m: float) -> None:
        self.actuator = actuator
        self.length_m = actuator.clip(length_m)
        self.rate_m_s = 0.0
        self.target_m = self.length_m

    def command(self, length_m: float) -> None:
        """A new command (held until the next one), through the range and the dead band."""
        if not math.isfinite(length_m):
            return
        wanted = self.actuator.clip(length_m)
        if abs(wanted - self.target_m) > self.actuator.dead_band_m:
            self.target_m = wanted

    def advance(self, intervals: int, step_s: float) -> Motion:
        """The cable's motion over the next ``intervals`` sample intervals."""
        act = self.actuator
        lengths = np.empty(intervals + 1)
        rates = np.zeros(intervals)
        accels = np.zeros(intervals)
        l, v, target = self.length_m, self.rate_m_s, self.target_m  # noqa: E741 (the length)
        lengths[0] = l
        a_max, v_max, lag = act.max_accel_m_s2, act.max_rate_m_s, act.lag_s
        for j in range(intervals):
            error = target - l
            if abs(error) <= SETTLE_M and abs(v) <= SETTLE_M / lag:
                l, v = target, 0.0  # noqa: E741
                lengths[j:] = l
                break
            speed = min(abs(error) / lag, v_max, math.sqrt(2 * a_max * abs(error)))
            wanted = math.copysign(speed, error)
            a = min(max((wanted - v) / step_s, -a_max), a_max)
            rates[j], accels[j] = v, a
            l = l + v * step_s + 0.5 * a * step_s**2  # noqa: E741
            v = v + a * step_s
            lengths[j + 1] = l
        self.length_m, self.rate_m_s = float(l), float(v)
        return Motion(step_s, lengths, rates, accels)
