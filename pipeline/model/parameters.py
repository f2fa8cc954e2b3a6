"""Stand parameters: the frame (trolley) and pendulum of the APTMD model.

Field names follow the campaign file's ``[stand]`` keys, so a campaign's stand converts with
``StandParameters.from_stand(campaign.stand)``.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Callable
from typing import Any

from pipeline.errors import ConfigError

PENDULUM_MODES = ("free", "locked", "absent")


def check_pendulum_mode(pendulum: str) -> str:
    """Return ``pendulum`` if it is one of ``"free"``, ``"locked"``, ``"absent"``, else raise.

    Parameters
    ----------
    pendulum : {"free", "locked", "absent"}

    Returns
    -------
    str
        ``pendulum``, checked.

    Raises
    ------
    ConfigError
        For any other value.
    """
    if pendulum not in PENDULUM_MODES:
        raise ConfigError(
            f"pendulum = {pendulum!r} is not a pendulum mode; expected one of "
            f"{', '.join(repr(m) for m in PENDULUM_MODES)}"
        )
    return pendulum


@dataclasses.dataclass(frozen=True)
class StandParameters:
    """Physical parameters of the frame-plus-pendulum model (docs/model.md).

    Parameters
    ----------
    frame_mass_kg : float
        Trolley (frame) mass m_t, kg, > 0.
    pendulum_mass_kg : float
        Pendulum point mass m_p, kg, >= 0.
    frame_stiffness_n_per_m : float
        Frame spring stiffness k, N/m, >= 0 (0 is a free trolley).
    frame_damping_n_s_per_m : float
        Frame viscous damping c, N s/m, >= 0.
    pendulum_damping_n_m_s : float
        Pendulum viscous damping c_p, N m s (per rad): it multiplies an angular rate in a
        moment equation, >= 0.
    gravity_m_per_s2 : float
        Gravitational acceleration g, m/s^2, > 0.
    """

    frame_mass_kg: float
    pendulum_mass_kg: float
    frame_stiffness_n_per_m: float
    frame_damping_n_s_per_m: float
    pendulum_damping_n_m_s: float
    gravity_m_per_s2: float = 9.81

    def __post_init__(self) -> None:
        rules: dict[str, tuple[Callable[[float], bool], str]] = {
            "frame_mass_kg": (lambda v: v > 0, "> 0"),
            "pendulum_mass_kg": (lambda v: v >= 0, ">= 0"),
            "frame_stiffness_n_per_m": (lambda v: v >= 0, ">= 0"),
            "frame_damping_n_s_per_m": (lambda v: v >= 0, ">= 0"),
            "pendulum_damping_n_m_s": (lambda v: v >= 0, ">= 0"),
            "gravity_m_per_s2": (lambda v: v > 0, "> 0"),
        }
        for name, (ok, rule) in rules.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise ConfigError(
                    f"stand.{name} = {value!r} is not a number; give a finite number {rule}"
                )
            number = float(value)
            if not math.isfinite(number) or not ok(number):
                raise ConfigError(f"stand.{name} = {value!r} breaks the rule {rule}; fix the value")
            object.__setattr__(self, name, number)

    # Convenient symbols -------------------------------------------------------------------
    @property
    def frame_frequency_hz(self) -> float:
        """Natural frequency of the frame alone, sqrt(k / m_t) / 2 pi, Hz."""
        return math.sqrt(self.frame_stiffness_n_per_m / self.frame_mass_kg) / (2 * math.pi)

    @property
    def frame_damping_ratio(self) -> float:
        """Damping ratio of the frame alone, c / (2 sqrt(k m_t)) (inf for k = 0)."""
        denominator = 2 * math.sqrt(self.frame_stiffness_n_per_m * self.frame_mass_kg)
        return self.frame_damping_n_s_per_m / denominator if denominator > 0 else math.inf

    @property
    def mass_ratio(self) -> float:
        """Absorber mass ratio mu = m_p / m_t (exact TMD equivalence at constant length)."""
        return self.pendulum_mass_kg / self.frame_mass_kg

    def pendulum_damping_ratio(self, length_m: float) -> float:
        """Pendulum damping ratio c_p / (2 m_p l^2 sqrt(g / l)) at cable length ``length_m``."""
        if self.pendulum_mass_kg == 0:
            return math.inf
        omega = math.sqrt(self.gravity_m_per_s2 / length_m)
        return self.pendulum_damping_n_m_s / (2 * self.pendulum_mass_kg * length_m**2 * omega)

    def replace(self, **changes: Any) -> StandParameters:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_stand(cls, stand: object) -> StandParameters:
        """The parameters of a campaign's ``[stand]`` (a dataclass with these fields)."""
        if not dataclasses.is_dataclass(stand) or isinstance(stand, type):
            raise ConfigError("the campaign has no [stand]: the model's parameters are needed")
        return cls(**dataclasses.asdict(stand))

    def as_dict(self) -> dict[str, float]:
        """The parameters as a plain dict, keyed like the campaign's ``[stand]`` table."""
        return dataclasses.asdict(self)

    def effective(self, pendulum: str) -> StandParameters:
        """Parameters of the one-degree-of-freedom frame for a locked or absent pendulum.

        ``"locked"``: the pendulum mass rides rigidly with the frame (m_t + m_p, no pendulum);
        ``"absent"``: no pendulum mass (m_t alone); ``"free"`` returns ``self``.
        """
        check_pendulum_mode(pendulum)
        if pendulum == "free":
            return self
        mass = self.frame_mass_kg + (self.pendulum_mass_kg if pendulum == "locked" else 0.0)
        return self.replace(frame_mass_kg=mass, pendulum_mass_kg=0.0)


def check_length(length_m: object, name: str = "length_m") -> float:
    """Validate a cable length in metres (finite, > 0) and return it as a float.

    Parameters
    ----------
    length_m : float
        The value to check (anything: a bool, None or text is refused).
    name : str
        The key named in the error message.

    Returns
    -------
    float

    Raises
    ------
    ConfigError
        When it is not a finite number > 0.
    """
    if isinstance(length_m, bool) or not isinstance(length_m, numbers.Real):
        raise ConfigError(f"{name} = {length_m!r} is not a number; give a cable length in m > 0")
    if not math.isfinite(length_m) or length_m <= 0:
        raise ConfigError(f"{name} = {length_m!r} must be a finite cable length in m > 0")
    return float(length_m)
