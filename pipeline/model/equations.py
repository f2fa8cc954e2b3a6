"""Equations of motion of the frame-plus-pendulum model (docs/model.md).

Coordinates: ``x`` is the trolley (frame) displacement, absolute for force excitation and
relative to the table (``z = x - x_g``) for base excitation; ``phi`` is the pendulum angle from
the downward vertical. The cable length ``l(t)`` and its rates are prescribed.

Correct equations (Lagrangian with the ``m_p l' sin(phi) x'`` term the paper misses)::

    (m_t+m_p) x'' + m_p l cos(phi) phi'' - m_p l sin(phi) phi'^2 + 2 m_p l' cos(phi) phi'
        + m_p l'' sin(phi) + c x' + k x = F - (m_t+m_p) a_g
    m_p l^2 phi'' + m_p l cos(phi) x'' + 2 m_p l l' phi' + c_p phi' + m_p g l sin(phi)
        = -m_p l cos(phi) a_g

``equations="paper"`` is the paper's printed linearised form, its equations (5)-(6) and
matrices (8)-(10): C12 = C21 = m_p l', K12 = 0. It agrees with the correct linear model at
constant length and is wrong whenever the length varies. The paper's nonlinear equations
(3)-(4) are dimensionally inconsistent as printed (a term ``m_p cos(phi) x'`` in a moment
equation) and are not offered.

All functions broadcast over numpy arrays, so they serve both the ODE right-hand side (scalars)
and the evaluation of accelerations and energies over a whole time history (arrays).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pipeline.arrays import FloatArray
from pipeline.errors import ConfigError
from pipeline.model.parameters import StandParameters

EQUATIONS = ("correct", "paper")
KINDS = ("base", "force")

Array = Any  # float or numpy array, broadcast together


def check_equations(equations: str, nonlinear: bool) -> str:
    """Validate the equation variant; the paper's variant exists only in linearised form.

    Parameters
    ----------
    equations : {"correct", "paper"}
        ``"correct"``: the equations of ``docs/model.md``; ``"paper"``: the paper's printed
        linearised ones.
    nonlinear : bool
        Whether the nonlinear model is asked for (``"paper"`` has none).

    Returns
    -------
    str
        ``equations``, checked.

    Raises
    ------
    ConfigError
        For an unknown variant, or ``"paper"`` with ``nonlinear=True``.
    """
    if equations not in EQUATIONS:
        raise ConfigError(f"equations = {equations!r}; expected 'correct' or 'paper'")
    if equations == "paper" and nonlinear:
        raise ConfigError(
            "equations = 'paper' is the paper's printed linearised form (5)-(6), (8)-(10); its "
            "nonlinear equations (3)-(4) are dimensionally inconsistent as printed. Use "
            "nonlinear=False with the paper's equations, or equations='correct'"
        )
    return equations


def check_kind(kind: str) -> str:
    """Validate the excitation kind: ``"base"`` (table acceleration) or ``"force"``.

    Parameters
    ----------
    kind : {"base", "force"}

    Returns
    -------
    str
        ``kind``, checked.

    Raises
    ------
    ConfigError
        For any other value.
    """
    if kind not in KINDS:
        raise ConfigError(f"kind = {kind!r}; expected 'base' (shake table) or 'force'")
    return kind


def linear_matrices(
    params: StandParameters,
    length_m: float,
    rate_m_s: float = 0.0,
    accel_m_s2: float = 0.0,
    equations: str = "correct",
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Mass, damping and stiffness matrices of the linearised model, q = [x, phi].

    Parameters
    ----------
    params : StandParameters
        Stand parameters.
    length_m, rate_m_s, accel_m_s2 : float
        Cable length l (m) and its first and second time derivatives (m/s, m/s^2).
    equations : {"correct", "paper"}
        ``"correct"``: C = [[c, 2 m_p l'], [0, c_p + 2 m_p l l']], K = [[k, m_p l''], [0, m_p g l]]
        (not symmetric: the winch does work). ``"paper"``: the printed (9)-(10).

    Returns
    -------
    M, C, K : ndarray, shape (2, 2)
        In SI units (kg, kg m, kg m^2; N s/m ...; N/m ...).
    """
    check_equations(equations, nonlinear=False)
    mt, mp = params.frame_mass_kg, params.pendulum_mass_kg
    c, cp, k, g = (
        params.frame_damping_n_s_per_m,
        params.pendulum_damping_n_m_s,
        params.frame_stiffness_n_per_m,
        params.gravity_m_per_s2,
    )
    l, ld, ldd = length_m, rate_m_s, accel_m_s2  # noqa: E741 (l is the cable length, as in the equations)
    mass = np.array([[mt + mp, mp * l], [mp * l, mp * l**2]])
    if equations == "correct":
        damping = np.array([[c, 2 * mp * ld], [0.0, cp + 2 * mp * l * ld]])
        stiffness = np.array([[k, mp * ldd], [0.0, mp * g * l]])
    else:
        damping = np.array([[c, mp * ld], [mp * ld, cp + 2 * mp * l * ld]])
        stiffness = np.array([[k, 0.0], [0.0, g * mp * l]])
    return mass, damping, stiffness


def load_vector(params: StandParameters, length_m: float, kind: str) -> FloatArray:
    """Generalised load per unit input, shape (2,), for q = [x, phi].

    ``kind="force"``: [1, 0] per newton on the trolley. ``kind="base"``: the table load per
    unit table acceleration, which enters **both** equations: -[m_t + m_p, m_p l].

    Parameters
    ----------
    params : StandParameters
    length_m : float
        Cable length l, m.
    kind : {"force", "base"}

    Returns
    -------
    ndarray, shape (2,)
        The load on (x, phi) per unit input: per N of force (``"force"``) or per m/s^2 of table
        acceleration (``"base"``).
    """
    check_kind(kind)
    if kind == "force":
        return np.array([1.0, 0.0])
    mp = params.pendulum_mass_kg
    return -np.array([params.frame_mass_kg + mp, mp * length_m])


def accelerations(
    params: StandParameters,
    state: tuple[Array, Array, Array, Array],
    length: tuple[Array, Array, Array],
    force_n: Array = 0.0,
    table_accel_m_s2: Array = 0.0,
    *,
    equations: str = "correct",
    nonlinear: bool = False,
    frame: tuple[Array, Array] | None = None,
) -> tuple[Array, Array]:
    """Accelerations (x'', phi'') of the model, broadcasting over arrays.

    Parameters
    ----------
    state : (x_m, phi_rad, xd_m_s, phid_rad_s)
    length : (l_m, ld_m_s, ldd_m_s2)
    force_n : force on the trolley, N (force excitation).
    table_accel_m_s2 : table acceleration a_g, m/s^2 (base excitation, relative coordinates).
    equations, nonlinear : the model variant (see the module docstring).
    frame : (k_n_per_m, c_n_s_per_m), optional
        Frame stiffness and damping at these times (a drifting structure, k(t) x and c(t) x'),
        in place of the constant ones of ``params``.

    Returns
    -------
    xdd_m_s2, phidd_rad_s2 : relative trolley and pendulum accelerations.
    """
    check_equations(equations, nonlinear)
    x, phi, xd, phid = state
    l, ld, ldd = length  # noqa: E741 (l is the cable length, as in the equations)
    mt, mp = params.frame_mass_kg, params.pendulum_mass_kg
    c, cp, k, g = (
        params.frame_damping_n_s_per_m,
        params.pendulum_damping_n_m_s,
        params.frame_stiffness_n_per_m,
        params.gravity_m_per_s2,
    )
    if frame is not None:
        k, c = frame
    ag = table_accel_m_s2
    if nonlinear:
        cos, sin = np.cos(phi), np.sin(phi)
        centripetal = mp * l * sin * phid**2
    else:
        cos, sin = 1.0, phi
        centripetal = 0.0
    if equations == "correct":
        r1 = force_n - (mt + mp) * ag + centripetal - 2 * mp * ld * cos * phid
        r1 = r1 - mp * ldd * sin - c * xd - k * x
        r2 = -mp * l * cos * ag - 2 * mp * l * ld * phid - cp * phid - mp * g * l * sin
    else:  # the paper's printed (5)-(6), with the same table loads
        r1 = force_n - (mt + mp) * ag - mp * ld * phid - c * xd - k * x
        r2 = -mp * l * ag - mp * ld * xd - (cp + 2 * mp * l * ld) * phid - mp * g * l * phi
    # Solve [[m11, m12], [m12, m22]] [xdd, phidd] = [r1, r2]; det = m_p l^2 (m_t + m_p sin^2).
    m11, m12, m22 = mt + mp, mp * l * cos, mp * l**2
    det = m11 * m22 - m12 * m12
    xdd = (m22 * r1 - m12 * r2) / det
    phidd = (m11 * r2 - m12 * r1) / det
    return xdd, phidd


def jacobian(
    params: StandParameters,
    state: tuple[float, float, float, float],
    length: tuple[float, float, float],
    force_n: float = 0.0,
    table_accel_m_s2: float = 0.0,
    *,
    equations: str = "correct",
    nonlinear: bool = False,
    frame: tuple[float, float] | None = None,
) -> FloatArray:
    """Analytic Jacobian d[x', phi', x'', phi''] / d[x, phi, x', phi'], shape (4, 4).

    In the nonlinear model the inputs enter through cos(phi) and the phi-dependent mass matrix.
    ``frame``: (k, c) at this time, as in :func:`accelerations`.

    Parameters
    ----------
    params : StandParameters
    state : tuple of 4 floats
        (x m, phi rad, x' m/s, phi' rad/s).
    length : tuple of 3 floats
        (l m, l' m/s, l'' m/s^2).
    force_n : float
        Force on the trolley, N.
    table_accel_m_s2 : float
        Table acceleration, m/s^2.
    equations : {"correct", "paper"}
    nonlinear : bool
    frame : tuple of 2 floats, optional
        The frame's (k N/m, c N s/m) at this time, in place of those of ``params``.

    Returns
    -------
    ndarray, shape (4, 4)
    """
    check_equations(equations, nonlinear)
    if frame is not None:
        params = params.replace(
            frame_stiffness_n_per_m=float(frame[0]), frame_damping_n_s_per_m=float(frame[1])
        )
    mt, mp = params.frame_mass_kg, params.pendulum_mass_kg
    c, cp, k, g = (
        params.frame_damping_n_s_per_m,
        params.pendulum_damping_n_m_s,
        params.frame_stiffness_n_per_m,
        params.gravity_m_per_s2,
    )
    _, phi, _, phid = state
    l, ld, ldd = length  # noqa: E741 (l is the cable length, as in the equations)
    jac = np.zeros((4, 4))
    jac[0, 2] = jac[1, 3] = 1.0
    if not nonlinear:
        mass, damping, stiffness = linear_matrices(params, l, ld, ldd, equations)
        inverse = np.linalg.inv(mass)
        jac[2:, :2] = -inverse @ stiffness
        jac[2:, 2:] = -inverse @ damping
        return jac
    cos, sin = np.cos(phi), np.sin(phi)
    m11, m12, m22 = mt + mp, mp * l * cos, mp * l**2
    det = m11 * m22 - m12 * m12
    inverse = np.array([[m22, -m12], [-m12, m11]]) / det
    xdd, phidd = accelerations(
        params, state, length, force_n, table_accel_m_s2, equations=equations, nonlinear=True
    )
    # d r / d(x, phi, xd, phid)
    dr = np.zeros((2, 4))
    dr[0, 0], dr[0, 2] = -k, -c
    dr[0, 1] = mp * l * cos * phid**2 + 2 * mp * ld * sin * phid - mp * ldd * cos
    dr[1, 1] = mp * l * sin * table_accel_m_s2 - mp * g * l * cos
    dr[0, 3] = 2 * mp * l * sin * phid - 2 * mp * ld * cos
    dr[1, 3] = -2 * mp * l * ld - cp
    # d M / d phi acts on the accelerations: d(M^-1 r) = M^-1 (dr - dM qdd)
    dm_qdd = np.array([-mp * l * sin * phidd, -mp * l * sin * xdd])
    dr[:, 1] -= dm_qdd
    jac[2:, :] = inverse @ dr
    return jac


def damping_stiffness_arrays(
    params: StandParameters,
    l: Any,  # noqa: E741 (l is the cable length, as in the equations)
    ld: Any,
    ldd: Any,
    equations: str = "correct",
    frame: tuple[Any, Any] | None = None,
) -> tuple[FloatArray, FloatArray]:
    """C and K of :func:`linear_matrices` for arrays of l, l', l'': shapes (N, 2, 2).

    ``frame``: (k, c) arrays (or floats) of a drifting frame in place of those of ``params``.

    Parameters
    ----------
    params : StandParameters
    l, ld, ldd : float or ndarray, shape (N,)
        Cable length (m) and its first and second time derivatives (m/s, m/s^2).
    equations : {"correct", "paper"}
    frame : tuple of 2 floats or arrays, optional
        (k N/m, c N s/m) of a drifting frame.

    Returns
    -------
    damping, stiffness : ndarray, shape (N, 2, 2)
        C and K of the linear model (units as in :func:`linear_matrices`) at each of the N
    lengths.
    """
    check_equations(equations, nonlinear=False)
    mp = params.pendulum_mass_kg
    n = np.size(l)
    k, c = (
        (params.frame_stiffness_n_per_m, params.frame_damping_n_s_per_m) if frame is None else frame
    )
    damping, stiffness = np.zeros((n, 2, 2)), np.zeros((n, 2, 2))
    damping[:, 0, 0] = c
    damping[:, 1, 1] = params.pendulum_damping_n_m_s + 2 * mp * l * ld
    stiffness[:, 0, 0] = k
    stiffness[:, 1, 1] = mp * params.gravity_m_per_s2 * l
    if equations == "correct":
        damping[:, 0, 1] = 2 * mp * ld
        stiffness[:, 0, 1] = mp * ldd
    else:
        damping[:, 0, 1] = damping[:, 1, 0] = mp * ld
    return damping, stiffness


def load_vector_array(params: StandParameters, l: Any, kind: str) -> FloatArray:  # noqa: E741
    """:func:`load_vector` for an array of lengths: shape (N, 2).

    Parameters
    ----------
    params : StandParameters
    l : float or ndarray, shape (N,)
        Cable lengths, m.
    kind : {"force", "base"}

    Returns
    -------
    ndarray, shape (N, 2)
        One load vector per length.
    """
    check_kind(kind)
    out = np.zeros((np.size(l), 2))
    if kind == "force":
        out[:, 0] = 1.0
    else:
        out[:, 0] = -(params.frame_mass_kg + params.pendulum_mass_kg)
        out[:, 1] = -params.pendulum_mass_kg * np.asarray(l)
    return out
