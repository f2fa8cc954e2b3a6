"""Which cable length suits a structure and an excitation frequency (closed form).

For a sine of frequency f on the table and a frame of stiffness k (the other parameters those
of a stand), the steady frame response is |T(f; k, l)| (absolute frame acceleration per table
acceleration, :func:`pipeline.model.transmissibility`). :func:`best_length_m` minimises it over
the actuator's length range: the oracle's rule with the true k and f, and the identification
controllers' rule with the identified frequency taken as the frame's resonance
(k = m_t (2 pi f)^2: for a lightly damped frame the response is dominated by it).
:class:`TuningMap` tabulates that rule once so that a controller applies it in microseconds.
"""

from __future__ import annotations

import numpy as np

from pipeline.model import StandParameters

GRID = 600  # lengths on a log grid over the range before the parabolic refinement


def transmissibility_grid(
    params: StandParameters, stiffness_n_per_m: float, frequency_hz: float, lengths_m: np.ndarray
) -> np.ndarray:
    """|T| of the linear model at one frequency for many lengths (vectorised closed form)."""
    mt, mp, g = params.frame_mass_kg, params.pendulum_mass_kg, params.gravity_m_per_s2
    c, cp, k = params.frame_damping_n_s_per_m, params.pendulum_damping_n_m_s, stiffness_n_per_m
    w = 2 * np.pi * frequency_hz
    l = np.asarray(lengths_m, dtype=float)  # noqa: E741 (l is the cable length)
    # (-w^2 M + i w C + K) q = -[m_t + m_p, m_p l] per unit table acceleration
    a11 = -(w**2) * (mt + mp) + 1j * w * c + k
    a12 = -(w**2) * mp * l
    a22 = -(w**2) * mp * l**2 + 1j * w * cp + mp * g * l
    b1, b2 = -(mt + mp), -mp * l
    det = a11 * a22 - a12 * a12
    x = (b1 * a22 - a12 * b2) / det
    return np.asarray(np.abs(1 - w**2 * x))


def best_length_m(
    params: StandParameters,
    stiffness_n_per_m: float,
    frequency_hz: float,
    min_length_m: float,
    max_length_m: float,
) -> float:
    """The length in [min, max] that minimises |T(f; k, l)| (grid, then a parabola)."""
    grid = np.geomspace(min_length_m, max_length_m, GRID)
    values = transmissibility_grid(params, stiffness_n_per_m, frequency_hz, grid)
    i = int(np.argmin(values))
    if 0 < i < GRID - 1:
        x = np.log(grid[i - 1 : i + 2])
        y = values[i - 1 : i + 2]
        denominator = y[0] - 2 * y[1] + y[2]
        if denominator > 0:
            shift = 0.5 * (y[0] - y[2]) / denominator * (x[1] - x[0])
            return float(np.exp(x[1] + shift))
    return float(grid[i])


class TuningMap:
    """Identified frequency -> length, the frequency taken as the frame's resonance.

    Tabulated on ``points`` frequencies over [low_hz, high_hz] and interpolated linearly;
    frequencies outside are clipped to the table.
    """

    def __init__(
        self,
        params: StandParameters,
        min_length_m: float,
        max_length_m: float,
        low_hz: float,
        high_hz: float,
        points: int = 161,
    ) -> None:
        self.frequency_hz = np.linspace(low_hz, high_hz, points)
        mt = params.frame_mass_kg
        self.length_m = np.array(
            [
                best_length_m(params, mt * (2 * np.pi * f) ** 2, f, min_length_m, max_length_m)
                for f in self.frequency_hz
            ]
        )

    def __call__(self, frequency_hz: float) -> float:
        return float(np.interp(frequency_hz, self.frequency_hz, self.length_m))
