"""Closed-form frequency response and modes of the linear model at constant length."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from pipeline.arrays import ComplexArray, FloatArray
from pipeline.errors import ConfigError
from pipeline.model.equations import check_kind, linear_matrices, load_vector
from pipeline.model.parameters import StandParameters, check_length, check_pendulum_mode
from pipeline.model.solve_lti import state_space


@dataclasses.dataclass(frozen=True, eq=False)
class FrequencyResponse:
    """Complex steady-state amplitudes per unit input, arrays over ``frequency_hz``.

    For ``kind="force"`` the unit input is 1 N on the trolley; for ``kind="base"`` it is
    1 m/s^2 of table acceleration (``x`` is then relative to the table).

    Attributes
    ----------
    frequency_hz : frequencies, Hz.
    x : trolley displacement, m per unit input.
    phi : pendulum angle, rad per unit input (0 for a locked or absent pendulum).
    frame_accel : absolute frame acceleration, m/s^2 per unit input.
    pendulum_accel : absolute horizontal bob acceleration, m/s^2 per unit input.
    """

    frequency_hz: FloatArray
    x: ComplexArray
    phi: ComplexArray
    frame_accel: ComplexArray
    pendulum_accel: ComplexArray


def _frequencies(frequency_hz: Any) -> FloatArray:
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
    if not np.all(np.isfinite(f)) or np.any(f < 0):
        raise ConfigError("frequency_hz must hold finite frequencies >= 0 Hz")
    return f


def frequency_response(
    params: StandParameters,
    length_m: float | None,
    frequency_hz: Any,
    *,
    kind: str = "force",
    pendulum: str = "free",
) -> FrequencyResponse:
    """Steady-state response to a harmonic input, in closed form: (K - w^2 M + i w C)^-1 B.

    Parameters
    ----------
    params : StandParameters
    length_m : float or None
        Cable length, m (may be None for a locked or absent pendulum).
    frequency_hz : float or array_like
        Forcing frequencies, Hz.
    kind : {"force", "base"}
    pendulum : {"free", "locked", "absent"}

    Returns
    -------
    FrequencyResponse
        Complex amplitudes per unit input (per N of force, or per m/s^2 of table acceleration)
        at each frequency: trolley displacement, pendulum angle and the absolute frame and bob
        accelerations.

    Examples
    --------
    The frame's absolute acceleration per unit table acceleration around 5 Hz:

    >>> import numpy as np
    >>> from pipeline.model import StandParameters, frequency_response
    >>> stand = StandParameters(0.7, 0.1, 690.8723, 1.759292, 3.543558e-4)
    >>> response = frequency_response(stand, 0.02, [4.0, 5.0, 6.0], kind="base")
    >>> np.round(np.abs(response.frame_accel), 3)
    array([2.182, 4.687, 2.413])
    """
    check_kind(kind)
    check_pendulum_mode(pendulum)
    f = _frequencies(frequency_hz)
    w = 2 * np.pi * f
    if pendulum != "free" or params.pendulum_mass_kg == 0:
        eff = params.effective(pendulum if pendulum != "free" else "absent")
        m = eff.frame_mass_kg
        load = 1.0 if kind == "force" else -m
        drive = eff.frame_stiffness_n_per_m + 1j * w * eff.frame_damping_n_s_per_m
        x_rigid = np.asarray(load / (drive - w**2 * m), dtype=np.complex128)
        frame_rigid = np.asarray(
            -(w**2) * x_rigid if kind == "force" else drive / (drive - w**2 * m),
            dtype=np.complex128,
        )
        bob_rigid = (
            frame_rigid.copy() if pendulum == "locked" else np.full_like(frame_rigid, np.nan)
        )
        return FrequencyResponse(f, x_rigid, np.zeros_like(x_rigid), frame_rigid, bob_rigid)
    length_m = check_length(length_m)
    mass, damping, stiffness = linear_matrices(params, length_m)
    d = stiffness[None] - (w**2)[:, None, None] * mass[None] + 1j * w[:, None, None] * damping
    det = d[:, 0, 0] * d[:, 1, 1] - d[:, 0, 1] * d[:, 1, 0]

    def solve(b: FloatArray) -> tuple[ComplexArray, ComplexArray]:
        return (d[:, 1, 1] * b[0] - d[:, 0, 1] * b[1]) / det, (
            d[:, 0, 0] * b[1] - d[:, 1, 0] * b[0]
        ) / det

    x, phi = solve(load_vector(params, length_m, kind))
    if kind == "force":
        frame = -(w**2) * x
        bob = frame - w**2 * length_m * phi
    else:
        # absolute accelerations from the absolute formulation (table motion acting through
        # k and c), free of the cancellation in 1 - w^2 x at high frequency
        drive = params.frame_stiffness_n_per_m + 1j * w * params.frame_damping_n_s_per_m
        x_abs, phi_abs = solve(load_vector(params, length_m, "force"))
        frame = drive * x_abs
        bob = drive * (x_abs + length_m * phi_abs)
    return FrequencyResponse(f, x, phi, frame, bob)


def transmissibility(
    params: StandParameters, length_m: float | None, frequency_hz: Any, *, pendulum: str = "free"
) -> ComplexArray:
    """Absolute frame acceleration per table acceleration (complex), closed form.

    Parameters
    ----------
    params : StandParameters
    length_m : float or None
        Cable length, m (None allowed for a locked or absent pendulum).
    frequency_hz : float or array_like
        Table frequencies, Hz.
    pendulum : {"free", "locked", "absent"}

    Returns
    -------
    ndarray of complex, shape of ``frequency_hz`` (at least 1-D).

    Examples
    --------
    The frame alone (no pendulum mass) at its 5 Hz resonance, damping ratio 0.04:

    >>> import numpy as np
    >>> from pipeline.model import StandParameters, transmissibility
    >>> stand = StandParameters(0.7, 0.1, 690.8723, 1.759292, 3.543558e-4)
    >>> np.round(np.abs(transmissibility(stand, None, 5.0, pendulum="absent")), 3)
    array([12.54])
    """
    return frequency_response(
        params, length_m, frequency_hz, kind="base", pendulum=pendulum
    ).frame_accel


@dataclasses.dataclass(frozen=True)
class Modes:
    """Modes of the damped system: natural frequency ``|lambda| / 2 pi`` (Hz) and damping ratio
    ``-Re(lambda) / |lambda|``, one entry per conjugate pair or real eigenvalue, sorted by
    frequency.
    ``damped_frequency_hz`` is Im(lambda) / 2 pi."""

    frequency_hz: FloatArray
    damping_ratio: FloatArray
    damped_frequency_hz: FloatArray


def natural_frequencies(
    params: StandParameters, length_m: float | None, pendulum: str = "free"
) -> Modes:
    """Eigenfrequencies (Hz) and damping ratios of the linear model at constant length.

    Parameters
    ----------
    params : StandParameters
    length_m : float or None
        Cable length, m (None allowed for a locked or absent pendulum).
    pendulum : {"free", "locked", "absent"}

    Returns
    -------
    Modes
        Undamped natural frequencies (Hz), damping ratios and damped frequencies (Hz), one per
        mode, sorted by frequency.

    Examples
    --------
    The example stand of ``docs/model.md`` with a 2 cm cable: two coupled modes.

    >>> import numpy as np
    >>> from pipeline.model import StandParameters, natural_frequencies
    >>> stand = StandParameters(0.7, 0.1, 690.8723, 1.759292, 3.543558e-4)
    >>> modes = natural_frequencies(stand, 0.02)
    >>> np.round(modes.frequency_hz, 3), np.round(modes.damping_ratio, 4)
    (array([3.365, 5.238]), array([0.1609, 0.0887]))
    """
    length = float("nan") if length_m is None and pendulum != "free" else check_length(length_m)
    a, _ = state_space(params, length, kind="force", pendulum=pendulum)
    eigenvalues = np.linalg.eigvals(a)
    kept = eigenvalues[eigenvalues.imag >= 0]
    magnitude = np.abs(kept)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(magnitude > 0, -kept.real / np.where(magnitude > 0, magnitude, 1), 1.0)
    order = np.argsort(magnitude, kind="stable")
    return Modes(
        frequency_hz=magnitude[order] / (2 * np.pi),
        damping_ratio=ratio[order],
        damped_frequency_hz=kept.imag[order] / (2 * np.pi),
    )
