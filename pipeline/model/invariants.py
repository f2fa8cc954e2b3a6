"""Invariants of the model's motion, which the tests check the solvers against
(docs/model.md): the horizontal momentum of the undamped, unforced free system, its
energy and the Jacobi function h, and the rate of h that the equations imply (energy flows in
through the force, the moving cable and a changing frame stiffness, and out through damping).

Coordinates and parameters as in :mod:`pipeline.model.equations`; every function broadcasts
over numpy arrays, so it evaluates a whole time history at once.
"""

from __future__ import annotations

import numpy as np

from pipeline.model.equations import Array
from pipeline.model.parameters import StandParameters


def horizontal_momentum(
    params: StandParameters,
    state: tuple[Array, Array, Array, Array],
    length: tuple[Array, Array, Array],
) -> Array:
    """Horizontal momentum (m_t+m_p) x' + m_p (l' sin(phi) + l cos(phi) phi'), kg m/s.

    Parameters
    ----------
    params : StandParameters
    state : tuple of 4 floats or arrays
        (x m, phi rad, x' m/s, phi' rad/s).
    length : tuple of 3 floats or arrays
        (l m, l' m/s, l'' m/s^2).

    Returns
    -------
    float or ndarray
        The momentum in kg m/s, of the shape of the inputs.
    """
    _, phi, xd, phid = state
    l, ld, _ = length  # noqa: E741 (l is the cable length, as in the equations)
    mp = params.pendulum_mass_kg
    return (params.frame_mass_kg + mp) * xd + mp * (ld * np.sin(phi) + l * np.cos(phi) * phid)


def energy_terms(
    params: StandParameters,
    state: tuple[Array, Array, Array, Array],
    length: tuple[Array, Array, Array],
    stiffness_n_per_m: Array | None = None,
) -> dict[str, Array]:
    """Kinetic energy split by velocity order and potential energy, J (force coordinates).

    ``stiffness_n_per_m``: k(t) at these times for a drifting frame (V = k(t) x^2 / 2).
    Returns a dict with ``T2`` (quadratic in the velocities), ``T1`` (m_p l' sin(phi) x'),
    ``T0`` (m_p l'^2 / 2), ``V`` (spring + gravity), ``energy`` = T + V and the Jacobi function
    ``jacobi`` = T2 - T0 + V.

    Parameters
    ----------
    params : StandParameters
    state : tuple of 4 floats or arrays
        (x m, phi rad, x' m/s, phi' rad/s).
    length : tuple of 3 floats or arrays
        (l m, l' m/s, l'' m/s^2).
    stiffness_n_per_m : float or ndarray, optional
        The frame's stiffness k(t), N/m (default: that of ``params``).

    Returns
    -------
    dict of str to float or ndarray
        ``T2``, ``T1``, ``T0``, ``V``, ``energy`` and ``jacobi``, J.
    """
    x, phi, xd, phid = state
    l, ld, _ = length  # noqa: E741 (l is the cable length, as in the equations)
    mt, mp = params.frame_mass_kg, params.pendulum_mass_kg
    t2 = 0.5 * (mt + mp) * xd**2 + 0.5 * mp * l**2 * phid**2 + mp * l * np.cos(phi) * xd * phid
    t1 = mp * ld * np.sin(phi) * xd
    t0 = 0.5 * mp * ld**2
    k = params.frame_stiffness_n_per_m if stiffness_n_per_m is None else stiffness_n_per_m
    v = 0.5 * k * x**2
    v = v - mp * params.gravity_m_per_s2 * l * np.cos(phi)
    return {"T2": t2, "T1": t1, "T0": t0, "V": v, "energy": t2 + t1 + t0 + v, "jacobi": t2 - t0 + v}


def jacobi_rate(
    params: StandParameters,
    state: tuple[Array, Array, Array, Array],
    length: tuple[Array, Array, Array],
    force_n: Array = 0.0,
    frame: tuple[Array, Array, Array] | None = None,
) -> Array:
    """Exact rate of the Jacobi function: -dL/dt|explicit + F x' - c x'^2 - c_p phi'^2, W.

    ``frame``: (k, k', c) at these times for a drifting frame; V = k(t) x^2 / 2 then adds
    -dL/dt|explicit = +k'(t) x^2 / 2 (the varying-length equations of docs/model.md).

    Parameters
    ----------
    params : StandParameters
    state : tuple of 4 floats or arrays
        (x m, phi rad, x' m/s, phi' rad/s).
    length : tuple of 3 floats or arrays
        (l m, l' m/s, l'' m/s^2).
    force_n : float or ndarray
        Force on the trolley, N.
    frame : tuple of 3 floats or arrays, optional
        (k N/m, k' N/(m s), c N s/m) of a drifting frame.

    Returns
    -------
    float or ndarray
        dJ/dt in W, of the shape of the inputs.
    """
    x, phi, xd, phid = state
    l, ld, ldd = length  # noqa: E741 (l is the cable length, as in the equations)
    mp, g = params.pendulum_mass_kg, params.gravity_m_per_s2
    cos, sin = np.cos(phi), np.sin(phi)
    dl_dl = mp * l * phid**2 + mp * cos * xd * phid + mp * g * cos
    dl_dld = mp * ld + mp * sin * xd
    explicit = dl_dl * ld + dl_dld * ldd
    c, stiffening = params.frame_damping_n_s_per_m, 0.0
    if frame is not None:
        _, k_rate, c = frame
        stiffening = 0.5 * k_rate * x**2
    dissipation = c * xd**2 + params.pendulum_damping_n_m_s * phid**2
    return -explicit + stiffening + force_n * xd - dissipation
