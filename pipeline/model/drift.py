"""A drifting structure: frame stiffness k(t) and damping c(t) as prescribed schedules.

Damage or a loosening support changes the frame while the damper works. k(t) enters the frame
equation as k(t) x (base excitation: k(t) z, z = x - x_g) and c(t) as c(t) x'; neither has a
derivative term in the equations of motion, but the Jacobi energy balance gains the explicit
+1/2 k'(t) x^2 (:func:`pipeline.model.invariants.jacobi_rate`). Every schedule is called with
a time (float or array, s) and returns ``(value, rate)`` (rate per second).

:class:`RampCoefficient` is linear (its rate jumps at the corners, which is harmless: no
derivative of k or c enters the equations); :class:`StepCoefficient` is a quick quintic (C2)
transition, the model of a sudden change (a bolt letting go) that a solver can follow.
"""

from __future__ import annotations

import abc
import dataclasses
import math
from typing import Any

import numpy as np

from pipeline.arrays import FloatArray
from pipeline.errors import ConfigError


class CoefficientSchedule(abc.ABC):
    """Base class: a prescribed frame coefficient (N/m for stiffness, N s/m for damping)."""

    is_constant: bool = False

    @abc.abstractmethod
    def __call__(self, t_s: Any) -> tuple[Any, Any]:
        """(value, rate) at ``t_s``, broadcast over arrays."""

    @property
    def breakpoints(self) -> tuple[float, ...]:
        """Times (s) where the schedule changes character (the ODE solver restarts there)."""
        return ()

    @property
    def varying_interval(self) -> tuple[float, float] | None:
        """(start_s, end_s) outside which the value is constant; None if it varies anywhere."""
        return None

    def describe(self) -> dict[str, Any]:
        """A JSON-friendly description for metadata."""
        return {"schedule": type(self).__name__, **dataclasses.asdict(self)}  # type: ignore[call-overload]


def _check_positive(value: float, name: str, allow_zero: bool) -> float:
    value = float(value)
    ok = math.isfinite(value) and (value >= 0 if allow_zero else value > 0)
    if not ok:
        rule = ">= 0" if allow_zero else "> 0"
        raise ConfigError(f"{name} = {value!r} must be finite and {rule}")
    return value


@dataclasses.dataclass(frozen=True)
class ConstantCoefficient(CoefficientSchedule):
    """A constant value."""

    value: float
    is_constant = True

    def __call__(self, t_s: Any) -> tuple[Any, Any]:
        zeros = np.zeros_like(np.asarray(t_s, dtype=float))
        return zeros + self.value, zeros


@dataclasses.dataclass(frozen=True)
class RampCoefficient(CoefficientSchedule):
    """Linear from ``start`` to ``end`` over [start_s, start_s + duration_s], constant outside."""

    start: float
    end: float
    start_s: float
    duration_s: float

    def __post_init__(self) -> None:
        if not self.duration_s > 0:
            raise ConfigError(f"duration_s = {self.duration_s!r} must be > 0 s")

    def __call__(self, t_s: Any) -> tuple[Any, Any]:
        t = np.asarray(t_s, dtype=float)
        u = np.clip((t - self.start_s) / self.duration_s, 0.0, 1.0)
        inside = (t >= self.start_s) & (t < self.start_s + self.duration_s)
        rate = (self.end - self.start) / self.duration_s
        return self.start + (self.end - self.start) * u, np.where(inside, rate, 0.0)

    @property
    def breakpoints(self) -> tuple[float, ...]:
        return (self.start_s, self.start_s + self.duration_s)

    @property
    def varying_interval(self) -> tuple[float, float] | None:
        return (self.start_s, self.start_s + self.duration_s)


@dataclasses.dataclass(frozen=True)
class StepCoefficient(CoefficientSchedule):
    """A quick C2 (quintic) change from ``start`` to ``end`` beginning at ``start_s``."""

    start: float
    end: float
    start_s: float
    duration_s: float = 0.05

    def __post_init__(self) -> None:
        if not self.duration_s > 0:
            raise ConfigError(f"duration_s = {self.duration_s!r} must be > 0 s")

    def __call__(self, t_s: Any) -> tuple[Any, Any]:
        u = np.clip((np.asarray(t_s, dtype=float) - self.start_s) / self.duration_s, 0.0, 1.0)
        s = u**3 * (10 - 15 * u + 6 * u**2)
        ds = 30 * u**2 * (1 - u) ** 2
        delta = self.end - self.start
        return self.start + delta * s, delta * ds / self.duration_s

    @property
    def breakpoints(self) -> tuple[float, ...]:
        return (self.start_s, self.start_s + self.duration_s)

    @property
    def varying_interval(self) -> tuple[float, float] | None:
        return (self.start_s, self.start_s + self.duration_s)


def as_coefficient(value: float | CoefficientSchedule, name: str) -> CoefficientSchedule:
    """A schedule from a float (constant) or a schedule object.

    Parameters
    ----------
    value : float or CoefficientSchedule
        A constant coefficient (N/m for a stiffness, N s/m for a damping) or a schedule,
        returned as it is.
    name : str
        The coefficient's name in error messages (``"stiffness"``, ``"damping"``).

    Returns
    -------
    CoefficientSchedule
    """
    if isinstance(value, CoefficientSchedule):
        return value
    return ConstantCoefficient(_check_positive(value, name, allow_zero=True))


@dataclasses.dataclass(frozen=True)
class FrameDrift:
    """The frame's stiffness and damping in time, N/m and N s/m.

    ``at(t)`` gives (k, c) (the form the equations take), ``with_rates(t)`` gives
    (k, k', c) (the form the energy balance takes).
    """

    stiffness: CoefficientSchedule
    damping: CoefficientSchedule

    @classmethod
    def of(
        cls,
        params: Any,
        stiffness: float | CoefficientSchedule | None = None,
        damping: float | CoefficientSchedule | None = None,
    ) -> FrameDrift:
        """From optional schedules, the constant values of ``params`` filling the gaps."""
        k = params.frame_stiffness_n_per_m if stiffness is None else stiffness
        c = params.frame_damping_n_s_per_m if damping is None else damping
        return cls(as_coefficient(k, "stiffness"), as_coefficient(c, "damping"))

    @property
    def is_constant(self) -> bool:
        return self.stiffness.is_constant and self.damping.is_constant

    def at(self, t_s: Any) -> tuple[Any, Any]:
        return self.stiffness(t_s)[0], self.damping(t_s)[0]

    def with_rates(self, t_s: Any) -> tuple[Any, Any, Any]:
        k, k_rate = self.stiffness(t_s)
        return k, k_rate, self.damping(t_s)[0]

    @property
    def breakpoints(self) -> tuple[float, ...]:
        return tuple(sorted({*self.stiffness.breakpoints, *self.damping.breakpoints}))

    def check_on(self, t_s: FloatArray) -> None:
        """Raise when k is not > 0 or c is negative somewhere on the grid."""
        k, c = self.at(t_s)
        for name, values, ok in (
            ("stiffness", k, np.asarray(k) > 0),
            ("damping", c, np.asarray(c) >= 0),
        ):
            bad = np.flatnonzero(~ok)
            if bad.size:
                raise ConfigError(
                    f"frame {name} must stay {'> 0' if name == 'stiffness' else '>= 0'}; "
                    f"the schedule gives {np.asarray(values)[bad[0]]!r} at t = {t_s[bad[0]]!r} s"
                )

    def describe(self) -> dict[str, Any]:
        return {"stiffness": self.stiffness.describe(), "damping": self.damping.describe()}
