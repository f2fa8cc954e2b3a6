"""Retuning policies behind one small interface, stepped chunk by chunk as on the stand.

A policy sees what a real controller sees: the frame accelerometer's samples, one chunk at a
time as the acquisition delivers them (:meth:`Policy.step`), and answers with a length command
(held until its next answer) and the frequency it identified (NaN if it identifies none). The
same object runs in simulation, on the virtual stand and on hardware; it keeps its own state
and draws no randomness, so the same samples always give the same commands.

- :class:`FixedLength`: one length throughout (the nominal Den Hartog design, any given
  length, or the best fixed length for a scenario found by search, see
  :mod:`pipeline.adaptive.study`);
- :class:`Oracle`: told the true current structure and excitation (it ignores the samples),
  retuned instantly to the length that minimises the steady response: the reference;
- :class:`PeakPicking`: every ``update_s``, the peak of the Hann-windowed, zero-padded
  spectrum of the last ``window_s`` of frame acceleration within [low_hz, high_hz], refined by
  a parabola through the log magnitudes (the Waterloo device's identification);
- :class:`ZeroCrossing`: every ``update_s``, the instantaneous frequency from the upward
  crossings of the last ``window_s`` (mean removed) through a Schmitt trigger at
  +-``hysteresis`` standard deviations, linearly interpolated: the number of whole periods
  over the time they span.

Both first average blocks of samples down to about 40 per period at ``high_hz``.

Both identification controllers take the identified frequency as the frame's current resonance
and apply :class:`~pipeline.adaptive.tuning.TuningMap` (the campaign's stand with k = m_t w^2).
"""

from __future__ import annotations

import abc
import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from pipeline.adaptive.tuning import TuningMap, best_length_m
from pipeline.errors import ConfigError
from pipeline.model import StandParameters


@dataclasses.dataclass(frozen=True)
class Command:
    """A policy's answer: the length to hold (m) and the frequency it identified (Hz)."""

    length_m: float
    identified_hz: float = math.nan


@dataclasses.dataclass(frozen=True)
class Context:
    """What a policy knows before the run: the rate, the controller's model of the stand (the
    campaign's, not the drifted truth) and the actuator's length range."""

    sample_rate_hz: float
    stand: StandParameters
    min_length_m: float
    max_length_m: float


class Policy(abc.ABC):
    """Base class. ``start`` once, then ``step`` with each chunk of samples as it arrives."""

    name: str = "policy"

    @abc.abstractmethod
    def start(self, context: Context) -> Command:
        """Prepare for a run; the command to hold from its first sample."""

    @abc.abstractmethod
    def step(self, t_s: np.ndarray, frame_m_s2: np.ndarray) -> Command:
        """The command after the chunk (times ``t_s``, frame acceleration in m/s^2)."""

    def describe(self) -> dict[str, Any]:
        fields: dict[str, Any] = dataclasses.asdict(self) if dataclasses.is_dataclass(self) else {}
        return {"policy": type(self).__name__, "name": self.name, **fields}


@dataclasses.dataclass
class FixedLength(Policy):
    """One length throughout, m."""

    length_m: float
    name: str = "fixed"

    def start(self, context: Context) -> Command:
        return Command(self.length_m)

    def step(self, t_s: np.ndarray, frame_m_s2: np.ndarray) -> Command:
        return Command(self.length_m)


Truth = Callable[[float], tuple[float, float]]
"""t (s) -> (true frame stiffness in N/m, true excitation frequency in Hz, NaN if broadband)."""


@dataclasses.dataclass
class Oracle(Policy):
    """Retuned at every chunk to the true current structure and excitation (``truth``, and
    ``stand`` for the true stand's other parameters).

    For a sine: the length minimising |T(f; k, l)|; for broadband excitation (NaN frequency):
    Den Hartog's optimum for the true k.
    """

    truth: Truth
    stand: StandParameters | None = None  # the true stand (default: the context's)
    name: str = "oracle"

    def start(self, context: Context) -> Command:
        self._context = context
        return self._at(0.0)

    def _at(self, t_s: float) -> Command:
        ctx = self._context
        stand = self.stand or ctx.stand
        k, f = self.truth(t_s)
        if math.isnan(f):
            mu = stand.pendulum_mass_kg / stand.frame_mass_kg
            length = stand.gravity_m_per_s2 * (1 + mu) ** 2 * stand.frame_mass_kg / k
            length = min(max(length, ctx.min_length_m), ctx.max_length_m)
        else:
            length = best_length_m(stand, k, f, ctx.min_length_m, ctx.max_length_m)
        return Command(length, f)

    def step(self, t_s: np.ndarray, frame_m_s2: np.ndarray) -> Command:
        return self._at(float(t_s[-1]))

    def describe(self) -> dict[str, Any]:
        return {"policy": "Oracle", "name": self.name}


@dataclasses.dataclass
class _Identifying(Policy):
    """Shared machinery: a window of recent samples, an update clock, the tuning map."""

    update_s: float = 1.0
    window_s: float = 4.0
    low_hz: float = 2.0
    high_hz: float = 10.0
    name: str = "identifying"

    def __post_init__(self) -> None:
        for key in ("update_s", "window_s", "low_hz", "high_hz"):
            value = getattr(self, key)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"policy {self.name!r}: {key} = {value!r} must be > 0")
        if not self.high_hz > self.low_hz:
            raise ConfigError(f"policy {self.name!r}: high_hz must exceed low_hz")

    def start(self, context: Context) -> Command:
        self._fs = context.sample_rate_hz
        self._size = max(round(self.window_s * self._fs), 8)
        self._buffer = np.zeros(self._size)
        self._filled = 0
        self._next_update_s = self.window_s
        self._map = TuningMap(
            context.stand, context.min_length_m, context.max_length_m, self.low_hz, self.high_hz
        )
        self._command = Command(self._map(context.stand.frame_frequency_hz))
        return self._command

    def step(self, t_s: np.ndarray, frame_m_s2: np.ndarray) -> Command:
        values = np.asarray(frame_m_s2, dtype=float)[-self._size :]
        self._buffer = np.roll(self._buffer, -values.size)
        self._buffer[-values.size :] = values
        self._filled = min(self._filled + values.size, self._size)
        now = float(t_s[-1])
        if self._filled < self._size or now + 0.5 / self._fs < self._next_update_s:
            return self._command
        while self._next_update_s <= now + 0.5 / self._fs:
            self._next_update_s += self.update_s
        frequency = self.identify(self._buffer)
        if math.isfinite(frequency):
            self._command = Command(self._map(frequency), frequency)
        return self._command

    @abc.abstractmethod
    def identify(self, window: np.ndarray) -> float:
        """The dominant frequency of the window (Hz), NaN when none is found."""


@dataclasses.dataclass
class PeakPicking(_Identifying):
    """Windowed spectral peak picking (see the module docstring)."""

    name: str = "peak-picking"
    pad_factor: int = 4

    def identify(self, window: np.ndarray) -> float:
        y, rate = _decimated(window, self._fs, self.high_hz)
        data = (y - y.mean()) * np.hanning(y.size)
        n = int(2 ** math.ceil(math.log2(y.size * self.pad_factor)))
        spectrum = np.abs(np.fft.rfft(data, n))
        f = np.fft.rfftfreq(n, 1 / rate)
        band = np.flatnonzero((f >= self.low_hz) & (f <= self.high_hz))
        if band.size < 3 or not np.any(spectrum[band] > 0):
            return math.nan
        i = int(band[np.argmax(spectrum[band])])
        if 0 < i < spectrum.size - 1 and np.all(spectrum[i - 1 : i + 2] > 0):
            y0, y1, y2 = np.log(spectrum[i - 1 : i + 2])
            denominator = y0 - 2 * y1 + y2
            shift = 0.5 * (y0 - y2) / denominator if denominator < 0 else 0.0
            return float(f[i] + shift * (f[1] - f[0]))
        return float(f[i])


@dataclasses.dataclass
class ZeroCrossing(_Identifying):
    """Instantaneous frequency from zero crossings (see the module docstring)."""

    name: str = "zero-crossing"

    hysteresis: float = 0.3

    def identify(self, window: np.ndarray) -> float:
        y, rate = _decimated(window, self._fs, self.high_hz)
        y = y - y.mean()
        level = self.hysteresis * float(np.std(y))
        if not level > 0:
            return math.nan
        # a Schmitt trigger: an upward crossing of +level counts after a visit below -level
        state = np.where(y > level, 1.0, np.where(y < -level, -1.0, np.nan))
        held = _forward_fill(state)
        i = np.flatnonzero((held[:-1] == -1.0) & (held[1:] == 1.0))
        if i.size < 3:
            return math.nan
        times = (i + (level - y[i]) / (y[i + 1] - y[i])) / rate
        frequency = (i.size - 1) / (times[-1] - times[0])
        return float(frequency) if self.low_hz <= frequency <= self.high_hz else math.nan


def _decimated(window: np.ndarray, fs: float, high_hz: float) -> tuple[np.ndarray, float]:
    """Block means down to about 40 samples per period at ``high_hz`` (the sensor noise averaged
    away, the band kept: the block mean's droop at high_hz is below 0.2 %), and their rate."""
    factor = max(1, int(fs // (40 * high_hz)))
    usable = window.size // factor * factor
    return window[window.size - usable :].reshape(-1, factor).mean(axis=1), fs / factor


def _forward_fill(values: np.ndarray) -> np.ndarray:
    """NaNs replaced by the last value before them (leading NaNs stay)."""
    index = np.where(np.isnan(values), 0, np.arange(values.size))
    np.maximum.accumulate(index, out=index)
    out = values[index]
    out[np.isnan(values) & (index == 0) & np.isnan(values[0])] = np.nan
    return out
