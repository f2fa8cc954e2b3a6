"""Excitation signals: a sine, or a sampled signal (e.g. a measured table acceleration).

The amplitude is in m/s^2 for base excitation (table acceleration) and in N for force
excitation. A sampled signal is held between samples by a first-order hold (linear
interpolation, error about (Omega dt)^2 / 12 on a sine) unless ``hold="zoh"`` (the previous
sample, which lags half a sample: error about Omega dt / 2).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from pipeline.arrays import FloatArray
from pipeline.errors import ConfigError

HOLDS = ("foh", "zoh")


def check_hold(hold: str) -> str:
    """Parameters
    ----------
    hold : {"foh", "zoh"}
        How a sampled input is held between samples: linearly (first-order hold) or constant
        (zero-order hold).

    Returns
    -------
    str
        ``hold``, checked.

    Raises
    ------
    ConfigError
        For any other value.
    """
    if hold not in HOLDS:
        raise ConfigError(f"hold = {hold!r}; expected 'foh' (first-order) or 'zoh' (zero-order)")
    return hold


def uniform_step(t_s: ArrayLike) -> float | None:
    """The step of a uniform time grid (its mean step), or None when the steps differ by more
    than 1e-9 of a step plus the round-off of the time stamps themselves: float64 times carry
    half an ulp of their magnitude each, which at 1000 s is already 1e-9 of a 12.8 kHz step.

    Parameters
    ----------
    t_s : array_like, shape (N,)
        Sample times, s.

    Returns
    -------
    float or None
        The step in s, or None for an irregular grid (or fewer than two samples).
    """
    t_s = np.asarray(t_s, dtype=float)
    if t_s.size < 2:
        return None
    steps = np.diff(t_s)
    step = float(t_s[-1] - t_s[0]) / steps.size
    slack = 4 * np.finfo(float).eps * max(abs(float(t_s[0])), abs(float(t_s[-1])))
    return step if step > 0 and np.all(np.abs(steps - step) <= 1e-9 * step + slack) else None


@dataclasses.dataclass(frozen=True)
class Sine:
    """u(t) = amplitude * sin(2 pi frequency_hz t + phase_rad)."""

    amplitude: float
    frequency_hz: float
    phase_rad: float = 0.0

    def __post_init__(self) -> None:
        for name in ("amplitude", "frequency_hz", "phase_rad"):
            if not math.isfinite(getattr(self, name)):
                raise ConfigError(f"Sine.{name} = {getattr(self, name)!r} must be finite")
        if self.frequency_hz < 0:
            raise ConfigError(f"Sine.frequency_hz = {self.frequency_hz!r} must be >= 0")

    @property
    def omega_rad_s(self) -> float:
        return 2 * math.pi * self.frequency_hz

    def __call__(self, t_s: Any) -> Any:
        return self.amplitude * np.sin(self.omega_rad_s * np.asarray(t_s) + self.phase_rad)

    def scalar(self, t_s: float) -> float:
        return self.amplitude * math.sin(self.omega_rad_s * t_s + self.phase_rad)

    def describe(self) -> dict[str, Any]:
        return {"excitation": "sine", **dataclasses.asdict(self)}


@dataclasses.dataclass(frozen=True, eq=False)
class Sampled:
    """A uniformly sampled signal: ``values[i]`` at ``start_s + i / sample_rate_hz``."""

    values: FloatArray
    sample_rate_hz: float
    start_s: float = 0.0
    hold: str = "foh"

    def __post_init__(self) -> None:
        values = np.ascontiguousarray(self.values, dtype=float)
        if values.ndim != 1 or values.size < 2:
            raise ConfigError(
                f"a sampled excitation needs a 1-D array of at least 2 samples, got shape "
                f"{values.shape}"
            )
        if not np.all(np.isfinite(values)):
            first = int(np.flatnonzero(~np.isfinite(values))[0])
            raise ConfigError(f"sampled excitation holds {values[first]!r} at sample {first}")
        if not (math.isfinite(self.sample_rate_hz) and self.sample_rate_hz > 0):
            raise ConfigError(f"sample_rate_hz = {self.sample_rate_hz!r} must be > 0")
        check_hold(self.hold)
        object.__setattr__(self, "values", values)

    @property
    def time_s(self) -> FloatArray:
        return self.start_s + np.arange(self.values.size) / self.sample_rate_hz

    def __call__(self, t_s: Any) -> Any:
        """The held signal at arbitrary times (0 outside the record)."""
        t = np.asarray(t_s, dtype=float)
        position = (t - self.start_s) * self.sample_rate_hz
        index = np.clip(np.floor(position).astype(np.int64), 0, self.values.size - 2)
        if self.hold == "zoh":
            value = self.values[np.clip(index + (position >= self.values.size - 1), 0, None)]
        else:
            fraction = position - index
            value = self.values[index] * (1 - fraction) + self.values[index + 1] * fraction
        slack = 1e-9  # of a sample: t = start + n / rate rounds either side of the last sample
        inside = (position >= -slack) & (position <= self.values.size - 1 + slack)
        return np.where(inside, value, 0.0)

    def scalar(self, t_s: float) -> float:
        """The held signal at one time, as a float (fast path for the ODE right-hand side)."""
        position = (t_s - self.start_s) * self.sample_rate_hz
        last = self.values.size - 1
        if position < -1e-9 or position > last + 1e-9:
            return 0.0
        index = min(max(int(position), 0), last - 1)
        if self.hold == "zoh":
            return float(self.values[last if position >= last else index])
        fraction = position - index
        return float(self.values[index] * (1 - fraction) + self.values[index + 1] * fraction)

    def describe(self) -> dict[str, Any]:
        return {
            "excitation": "sampled",
            "samples": int(self.values.size),
            "sample_rate_hz": float(self.sample_rate_hz),
            "start_s": float(self.start_s),
            "hold": self.hold,
        }


Excitation = Sine | Sampled
