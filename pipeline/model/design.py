"""Tuning design: the cable length and pendulum damping for a frame, and mistuning sensitivity.

At constant length the pendulum is exactly a classical tuned mass damper (docs/model.md): absorber
mass m_p, stiffness m_p g / l, damping c_p / l^2, mass ratio mu = m_p / m_t. Den Hartog's
optimum for force excitation of an undamped primary then gives

    l_opt = g (1 + mu)^2 m_t / k,   zeta_opt = sqrt(3 mu / (8 (1 + mu)^3)),
    c_p,opt = l_opt^2 * 2 zeta_opt m_p sqrt(g / l_opt).

References: J. P. Den Hartog, *Mechanical Vibrations*, 4th ed. (1956), sec. 3.3.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np

from pipeline.arrays import FloatArray
from pipeline.errors import ConfigError
from pipeline.model.frequency import frequency_response, transmissibility
from pipeline.model.parameters import StandParameters, check_length


def _require_frame(params: StandParameters) -> None:
    if params.frame_stiffness_n_per_m <= 0:
        raise ConfigError("tuning needs a frame stiffness frame_stiffness_n_per_m > 0")
    if params.pendulum_mass_kg <= 0:
        raise ConfigError("tuning needs a pendulum mass pendulum_mass_kg > 0")


def pure_absorber_length_m(frame_frequency_hz: float, gravity_m_per_s2: float = 9.81) -> float:
    """Length whose pendulum frequency sqrt(g / l) equals the frame frequency, m.

    Forcing at that frequency is the antiresonance of the undamped pendulum: the frame stands
    still (the classical undamped vibration absorber).

    Parameters
    ----------
    frame_frequency_hz : float
        Natural frequency of the frame alone, Hz (> 0).
    gravity_m_per_s2 : float
        Gravity g, m/s^2.

    Returns
    -------
    float
        g / (2 pi f)^2, m.

    Raises
    ------
    pipeline.errors.ConfigError
        When the frequency is not a finite number > 0.

    Examples
    --------
    >>> from pipeline.model import pure_absorber_length_m
    >>> round(pure_absorber_length_m(5.0) * 100, 3)  # cm
    0.994
    """
    if not (math.isfinite(frame_frequency_hz) and frame_frequency_hz > 0):
        raise ConfigError(f"frame_frequency_hz = {frame_frequency_hz!r} must be > 0 Hz")
    return gravity_m_per_s2 / (2 * math.pi * frame_frequency_hz) ** 2


def optimal_damping_ratio(mass_ratio: float) -> float:
    """Den Hartog's optimal absorber damping ratio sqrt(3 mu / (8 (1 + mu)^3)).

    Parameters
    ----------
    mass_ratio : float
        mu = m_p / m_t (> 0).

    Returns
    -------
    float
        The damping ratio of the equivalent absorber, dimensionless.

    Examples
    --------
    >>> from pipeline.model import optimal_damping_ratio
    >>> round(optimal_damping_ratio(0.1 / 0.7), 4)
    0.1894
    """
    if not mass_ratio > 0:
        raise ConfigError(f"mass ratio = {mass_ratio!r} must be > 0")
    return math.sqrt(3 * mass_ratio / (8 * (1 + mass_ratio) ** 3))


def den_hartog_length_m(
    frame_frequency_hz: float, mass_ratio: float, gravity_m_per_s2: float = 9.81
) -> float:
    """Den Hartog's optimum length g (1 + mu)^2 / w_n^2 for a frame frequency and mass ratio, m.

    The pendulum frequency sqrt(g / l) is then w_n / (1 + mu).

    Parameters
    ----------
    frame_frequency_hz : float
        Natural frequency w_n / 2 pi of the frame alone, Hz.
    mass_ratio : float
        mu = m_p / m_t (> 0).
    gravity_m_per_s2 : float
        Gravity g, m/s^2.

    Returns
    -------
    float
        The tuned cable length, m.

    Examples
    --------
    >>> from pipeline.model import den_hartog_length_m
    >>> round(den_hartog_length_m(5.0, 0.1 / 0.7) * 100, 3)  # cm
    1.298
    """
    optimal_damping_ratio(mass_ratio)  # validates the mass ratio
    return pure_absorber_length_m(frame_frequency_hz, gravity_m_per_s2) * (1 + mass_ratio) ** 2


def tuned_length_m(params: StandParameters) -> float:
    """Den Hartog's optimum cable length g (1 + mu)^2 m_t / k, m.

    Parameters
    ----------
    params : StandParameters
        The stand; needs a frame stiffness and a pendulum mass > 0.

    Returns
    -------
    float
        The tuned cable length, m (``aptmd tune`` prints it).

    Examples
    --------
    >>> from pipeline.model import StandParameters, tuned_length_m
    >>> stand = StandParameters(0.7, 0.1, 690.8723, 1.759292, 3.543558e-4)
    >>> round(tuned_length_m(stand) * 100, 3)  # cm
    1.298
    """
    _require_frame(params)
    return den_hartog_length_m(
        params.frame_frequency_hz, params.mass_ratio, params.gravity_m_per_s2
    )


def optimal_pendulum_damping_n_m_s(params: StandParameters, length_m: float | None = None) -> float:
    """Pendulum damping c_p = l^2 * 2 zeta_opt m_p sqrt(g / l) giving Den Hartog's ratio, N m s.

    Parameters
    ----------
    params : StandParameters
        The stand; needs a frame stiffness and a pendulum mass > 0.
    length_m : float, optional
        Cable length, m (default: :func:`tuned_length_m`).

    Returns
    -------
    float
        The rotational damping c_p, N m s.

    Examples
    --------
    >>> from pipeline.model import StandParameters, optimal_pendulum_damping_n_m_s
    >>> stand = StandParameters(0.7, 0.1, 690.8723, 1.759292, 3.543558e-4)
    >>> f"{optimal_pendulum_damping_n_m_s(stand):.4g}"
    '0.0001755'
    """
    _require_frame(params)
    length = tuned_length_m(params) if length_m is None else check_length(length_m)
    omega = math.sqrt(params.gravity_m_per_s2 / length)
    zeta = optimal_damping_ratio(params.mass_ratio)
    return length**2 * 2 * zeta * params.pendulum_mass_kg * omega


def den_hartog_fixed_frequencies_hz(params: StandParameters) -> tuple[float, float]:
    """The two fixed-point frequencies (Hz) of ``|X k / F|`` at the optimum length (any c_p).

    Roots of g^4 - 2 g^2 (1 + f^2 + mu f^2) / (2 + mu) + 2 f^2 / (2 + mu) = 0 in g = w / w_n,
    with f = 1 / (1 + mu); there ``|X k / F|`` = sqrt(1 + 2 / mu) when c = 0.

    Parameters
    ----------
    params : StandParameters
        The stand; needs a frame stiffness and a pendulum mass > 0.

    Returns
    -------
    tuple of float
        The lower and upper fixed-point frequencies, Hz.

    Examples
    --------
    >>> from pipeline.model import StandParameters, den_hartog_fixed_frequencies_hz
    >>> stand = StandParameters(0.7, 0.1, 690.8723, 1.759292, 3.543558e-4)
    >>> [round(f, 3) for f in den_hartog_fixed_frequencies_hz(stand)]
    [4.028, 5.246]
    """
    _require_frame(params)
    mu = params.mass_ratio
    f2 = 1 / (1 + mu) ** 2
    half_sum = (1 + f2 + mu * f2) / (2 + mu)
    root = math.sqrt(half_sum**2 - 2 * f2 / (2 + mu))
    omega_n = math.sqrt(params.frame_stiffness_n_per_m / params.frame_mass_kg)
    low, high = math.sqrt(half_sum - root), math.sqrt(half_sum + root)
    return low * omega_n / (2 * math.pi), high * omega_n / (2 * math.pi)


def _peak(frequency_hz: FloatArray, magnitude: FloatArray) -> tuple[float, float]:
    """Largest value on the grid, refined by a parabola through its neighbours."""
    i = int(np.argmax(magnitude))
    if 0 < i < magnitude.size - 1:
        y0, y1, y2 = magnitude[i - 1 : i + 2]
        denominator = y0 - 2 * y1 + y2
        if denominator < 0:
            shift = 0.5 * (y0 - y2) / denominator
            step = frequency_hz[1] - frequency_hz[0]
            return float(y1 - 0.25 * (y0 - y2) * shift), float(frequency_hz[i] + shift * step)
    return float(magnitude[i]), float(frequency_hz[i])


def mistuning_table(
    params: StandParameters,
    lengths_m: Iterable[float],
    *,
    excitation_hz: float | None = None,
    points: int = 20001,
) -> Any:
    """Sensitivity to mistuning: the response against cable length.

    Parameters
    ----------
    params : StandParameters
    lengths_m : iterable of float
        Cable lengths to tabulate, m.
    excitation_hz : float, optional
        Frequency at which the transmissibility is also tabulated (default: the frame frequency).
    points : int
        Frequency grid size for the peak search (0.2 to 3 times the frame frequency).

    Returns
    -------
    pandas.DataFrame
        One row per length: ``length_m``, ``pendulum_frequency_hz`` (sqrt(g / l) / 2 pi),
        ``detuning_pct`` (length against the Den Hartog optimum), ``peak_transmissibility``
        and ``peak_frequency_hz`` (base excitation), ``transmissibility_at_excitation``,
        ``peak_compliance_ratio`` (max ``|X k / F|``, force excitation) and
        ``reduction_at_excitation_pct`` against the frame without pendulum mass.
    """
    import pandas as pd

    _require_frame(params)
    lengths = [check_length(float(v)) for v in lengths_m]
    f0 = params.frame_frequency_hz
    at_hz = f0 if excitation_hz is None else float(excitation_hz)
    grid = np.linspace(0.2 * f0, 3.0 * f0, points)
    with np.errstate(divide="ignore", invalid="ignore"):  # an undamped frame at resonance
        reference = abs(transmissibility(params, None, at_hz, pendulum="absent")[0])
    if not math.isfinite(reference):
        reference = math.inf  # its response grows without bound: any damper removes 100 %
    optimum = tuned_length_m(params)
    rows = []
    for length in lengths:
        peak, peak_hz = _peak(grid, np.abs(transmissibility(params, length, grid)))
        compliance = np.abs(frequency_response(params, length, grid).x)
        at = abs(transmissibility(params, length, at_hz)[0])
        rows.append(
            {
                "length_m": length,
                "pendulum_frequency_hz": math.sqrt(params.gravity_m_per_s2 / length)
                / (2 * math.pi),
                "detuning_pct": 100 * (length / optimum - 1),
                "peak_transmissibility": peak,
                "peak_frequency_hz": peak_hz,
                "transmissibility_at_excitation": at,
                "reduction_at_excitation_pct": 100 * (1 - at / reference),
                "peak_compliance_ratio": _peak(grid, compliance)[0]
                * params.frame_stiffness_n_per_m,
            }
        )
    return pd.DataFrame(rows)
