"""Prescribed cable-length schedules l(t) with their first and second derivatives.

Every schedule is called with a time (float or array, s) and returns ``(l_m, ld_m_s, ldd_m_s2)``.
``kinks`` lists the times where l' jumps (the corners of a linear ramp); there l'' is a Dirac
impulse, which the solvers apply as an exact jump of the velocities (the jump conditions of
:mod:`pipeline.model.solve_ode`). ``breakpoints`` are the times where the schedule changes
character, at which the ODE solver restarts.

An ideal step in length is ill-posed: pulling the bob radially in zero time with the pendulum
off the vertical costs unbounded winch work. :class:`StepLength` is therefore a fast smooth
(quintic, C2) transition of a given duration.
"""

from __future__ import annotations

import abc
import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from pipeline.arrays import FloatArray
from pipeline.errors import ConfigError
from pipeline.model.parameters import check_length

Triple = tuple[Any, Any, Any]


class LengthSchedule(abc.ABC):
    """Base class: a prescribed cable length. Subclasses implement :meth:`__call__`."""

    is_constant: bool = False

    @abc.abstractmethod
    def __call__(self, t_s: Any) -> Triple:
        """(l, l', l'') at ``t_s`` (m, m/s, m/s^2), broadcast over arrays."""

    def scalar(self, t_s: float) -> tuple[float, float, float]:
        """(l, l', l'') at one time as floats (the ODE right-hand side calls this)."""
        l, ld, ldd = self(t_s)  # noqa: E741 (l is the cable length, as in the equations)
        return float(l), float(ld), float(ldd)

    @property
    def varying_interval(self) -> tuple[float, float] | None:
        """(start_s, end_s) outside which the length is constant; None if it varies anywhere."""
        return None

    @property
    def kinks(self) -> tuple[tuple[float, float], ...]:
        """(time_s, jump of l' in m/s) where l' is discontinuous."""
        return ()

    @property
    def breakpoints(self) -> tuple[float, ...]:
        """Times (s) where the solver should restart integration."""
        return tuple(t for t, _ in self.kinks)

    def describe(self) -> dict[str, Any]:
        """A JSON-friendly description for metadata."""
        fields: dict[str, Any] = dataclasses.asdict(self) if dataclasses.is_dataclass(self) else {}
        fields = {k: v for k, v in fields.items() if not callable(v)}
        return {"schedule": type(self).__name__, **fields}


@dataclasses.dataclass(frozen=True)
class ConstantLength(LengthSchedule):
    """A constant cable length, m."""

    length_m: float
    is_constant = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "length_m", check_length(self.length_m))

    def __call__(self, t_s: Any) -> Triple:
        zeros = np.zeros_like(np.asarray(t_s, dtype=float))
        return zeros + self.length_m, zeros, zeros

    def scalar(self, t_s: float) -> tuple[float, float, float]:
        return self.length_m, 0.0, 0.0


def _smoothstep(u: Any) -> Triple:
    """Quintic smoothstep s(u) = 10u^3 - 15u^4 + 6u^5 on [0, 1] and its derivatives in u."""
    u = np.clip(u, 0.0, 1.0)
    s = u**3 * (10 - 15 * u + 6 * u**2)
    ds = 30 * u**2 * (1 - u) ** 2
    dds = 60 * u * (1 - u) * (1 - 2 * u)
    return s, ds, dds


@dataclasses.dataclass(frozen=True)
class SmoothLength(LengthSchedule):
    """From ``start_m`` to ``end_m`` over [start_s, start_s + duration_s], quintic (C2)."""

    start_m: float
    end_m: float
    start_s: float
    duration_s: float

    def __post_init__(self) -> None:
        check_length(self.start_m, "start_m")
        check_length(self.end_m, "end_m")
        if not self.duration_s > 0:
            raise ConfigError(f"duration_s = {self.duration_s!r} must be > 0 s")

    def __call__(self, t_s: Any) -> Triple:
        u = (np.asarray(t_s, dtype=float) - self.start_s) / self.duration_s
        s, ds, dds = _smoothstep(u)
        delta = self.end_m - self.start_m
        inside = (u > 0) & (u < 1)
        return (
            self.start_m + delta * s,
            np.where(inside, delta * ds / self.duration_s, 0.0),
            np.where(inside, delta * dds / self.duration_s**2, 0.0),
        )

    def scalar(self, t_s: float) -> tuple[float, float, float]:
        u = (t_s - self.start_s) / self.duration_s
        if u <= 0.0 or u >= 1.0:
            return (self.start_m if u <= 0.0 else self.end_m), 0.0, 0.0
        delta = self.end_m - self.start_m
        s = u**3 * (10 - 15 * u + 6 * u**2)
        ds = 30 * u**2 * (1 - u) ** 2
        dds = 60 * u * (1 - u) * (1 - 2 * u)
        return (
            self.start_m + delta * s,
            delta * ds / self.duration_s,
            delta * dds / self.duration_s**2,
        )

    @property
    def varying_interval(self) -> tuple[float, float] | None:
        return (self.start_s, self.start_s + self.duration_s)

    @property
    def breakpoints(self) -> tuple[float, ...]:
        return (self.start_s, self.start_s + self.duration_s)


@dataclasses.dataclass(frozen=True)
class StepLength(SmoothLength):
    """A step from ``start_m`` to ``end_m`` at ``start_s``, as a fast C2 transition.

    ``duration_s`` defaults to 10 ms (see the module docstring for why a step is never ideal).
    """

    duration_s: float = 0.01


@dataclasses.dataclass(frozen=True)
class RampLength(LengthSchedule):
    """A linear ramp from ``start_m`` to ``end_m`` over [start_s, start_s + duration_s].

    l' jumps at both corners (see ``kinks``); the solvers apply the corresponding velocity jumps.
    """

    start_m: float
    end_m: float
    start_s: float
    duration_s: float

    def __post_init__(self) -> None:
        check_length(self.start_m, "start_m")
        check_length(self.end_m, "end_m")
        if not self.duration_s > 0:
            raise ConfigError(f"duration_s = {self.duration_s!r} must be > 0 s")

    @property
    def rate_m_s(self) -> float:
        return (self.end_m - self.start_m) / self.duration_s

    def __call__(self, t_s: Any) -> Triple:
        t = np.asarray(t_s, dtype=float)
        u = np.clip((t - self.start_s) / self.duration_s, 0.0, 1.0)
        inside = (t >= self.start_s) & (t < self.start_s + self.duration_s)
        zeros = np.zeros_like(t)
        return (
            self.start_m + (self.end_m - self.start_m) * u,
            np.where(inside, self.rate_m_s, 0.0),
            zeros,
        )

    def scalar(self, t_s: float) -> tuple[float, float, float]:
        end_s = self.start_s + self.duration_s
        if t_s < self.start_s:
            return self.start_m, 0.0, 0.0
        if t_s >= end_s:
            return self.end_m, 0.0, 0.0
        return self.start_m + self.rate_m_s * (t_s - self.start_s), self.rate_m_s, 0.0

    @property
    def varying_interval(self) -> tuple[float, float] | None:
        return (self.start_s, self.start_s + self.duration_s)

    @property
    def kinks(self) -> tuple[tuple[float, float], ...]:
        return ((self.start_s, self.rate_m_s), (self.start_s + self.duration_s, -self.rate_m_s))


@dataclasses.dataclass(frozen=True)
class FunctionLength(LengthSchedule):
    """A user schedule: ``length(t)`` in m, with ``rate(t)`` and ``accel(t)`` if known.

    Missing derivatives are taken by central differences with step ``step_s`` (give the
    analytic ones whenever you can). The functions must accept numpy arrays.
    """

    length: Callable[[Any], Any]
    rate: Callable[[Any], Any] | None = None
    accel: Callable[[Any], Any] | None = None
    step_s: float = 1e-4
    breaks_s: tuple[float, ...] = ()

    def __call__(self, t_s: Any) -> Triple:
        t = np.asarray(t_s, dtype=float)
        h = self.step_s
        l = np.asarray(self.length(t), dtype=float) + np.zeros_like(t)  # noqa: E741 (l is the cable length, as in the equations)
        if self.rate is not None:
            ld = np.asarray(self.rate(t), dtype=float) + np.zeros_like(t)
        else:
            ld = (np.asarray(self.length(t + h)) - np.asarray(self.length(t - h))) / (2 * h)
        if self.accel is not None:
            ldd = np.asarray(self.accel(t), dtype=float) + np.zeros_like(t)
        else:
            ldd = (np.asarray(self.length(t + h)) - 2 * l + np.asarray(self.length(t - h))) / h**2
        return l, ld, ldd

    @property
    def breakpoints(self) -> tuple[float, ...]:
        return tuple(self.breaks_s)

    def describe(self) -> dict[str, Any]:
        return {"schedule": "FunctionLength", "length": getattr(self.length, "__name__", "?")}


def as_schedule(length: float | LengthSchedule | None) -> LengthSchedule:
    """A schedule from a float (constant length, m) or a schedule object.

    Parameters
    ----------
    length : float or LengthSchedule
        A constant cable length in m (checked: finite, > 0), or a schedule, returned as it is.

    Returns
    -------
    LengthSchedule
    """
    if isinstance(length, LengthSchedule):
        return length
    return ConstantLength(check_length(length))


def check_positive_on(schedule: LengthSchedule, t_s: FloatArray) -> None:
    """Raise when the length is not strictly positive somewhere on the time grid.

    Parameters
    ----------
    schedule : LengthSchedule
    t_s : ndarray
        The time grid, s.

    Raises
    ------
    ConfigError
        Naming the first time where l <= 0 and the length there.
    """
    l, _, _ = schedule(t_s)  # noqa: E741 (l is the cable length, as in the equations)
    bad = np.flatnonzero(~(np.asarray(l) > 0))
    if bad.size:
        raise ConfigError(
            f"cable length must stay > 0 m; {schedule.describe()} gives l = {l[bad[0]]!r} "
            f"at t = {t_s[bad[0]]!r} s"
        )
