"""Exact solvers for the linear model at constant length (every experimental run).

The state s = [x, phi, x', phi'] (or [x, x'] for a locked or absent pendulum) obeys
s' = A s + B u. Sampled inputs are held by a first-order (or zero-order) hold and the state is
propagated by the exact discretisation at the sample interval (in closed form on the modes of
A, or the matrix exponential of an augmented matrix when A is nearly defective), then
evaluated as independent first-order recursions on the modes of A (``scipy.signal.lfilter``
on each complex mode). A sine input is solved in closed form:
particular harmonic solution plus the exact free response. Neither goes through transfer
function polynomials, whose roots sit too close to z = 1 at kHz rates to be accurate.

References: Franklin, Powell & Workman, *Digital Control of Dynamic Systems*, 3rd ed., sec. 6.3
(first-order hold equivalent).
"""

from __future__ import annotations

import math
from typing import cast

import numpy as np
import scipy.linalg

from pipeline.arrays import ComplexArray, FloatArray
from pipeline.errors import ConfigError
from pipeline.model.equations import linear_matrices, load_vector
from pipeline.model.excitation import Sine, check_hold
from pipeline.model.parameters import StandParameters, check_pendulum_mode

# Above this condition number of the eigenvector matrix the modal recursion loses digits
# (nearly repeated eigenvalues); the solver then falls back to a direct state recursion.
MAX_MODAL_CONDITION = 1e7


def state_space(
    params: StandParameters,
    length_m: float,
    *,
    kind: str = "base",
    pendulum: str = "free",
) -> tuple[FloatArray, FloatArray]:
    """Continuous state-space matrices (A, B) of the linear model at constant length.

    Parameters
    ----------
    params : StandParameters
    length_m : float
        Cable length, m (ignored for a locked or absent pendulum).
    kind : {"base", "force"}
        Input: table acceleration (m/s^2, relative coordinates) or force on the trolley (N).
    pendulum : {"free", "locked", "absent"}

    Returns
    -------
    A : ndarray, shape (n, n); B : ndarray, shape (n,), n = 4 (free) or 2.
    """
    check_pendulum_mode(pendulum)
    if pendulum != "free" or params.pendulum_mass_kg == 0:
        p = params.effective(pendulum if pendulum != "free" else "absent")
        m, c, k = p.frame_mass_kg, p.frame_damping_n_s_per_m, p.frame_stiffness_n_per_m
        a = np.array([[0.0, 1.0], [-k / m, -c / m]])
        b = np.array([0.0, 1.0 / m if kind == "force" else -1.0])
        load_vector(params, 1.0, kind)  # validates kind
        return a, b
    mass, damping, stiffness = linear_matrices(params, length_m)
    inverse = np.linalg.inv(mass)
    a = np.zeros((4, 4))
    a[:2, 2:] = np.eye(2)
    a[2:, :2] = -inverse @ stiffness
    a[2:, 2:] = -inverse @ damping
    b = np.concatenate([np.zeros(2), inverse @ load_vector(params, length_m, kind)])
    return a, b


def discretise(
    a: FloatArray, b: FloatArray, dt_s: float, hold: str = "foh"
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Exact discretisation: s[k+1] = Phi s[k] + G0 u[k] + G1 u[k+1].

    With a first-order hold (u linear between samples) G1 = int_0^h e^{A(h-t)} B t/h dt and
    G0 = int_0^h e^{At} dt B - G1; with a zero-order hold G1 = 0.

    Parameters
    ----------
    a : ndarray, shape (n, n)
        State matrix.
    b : ndarray, shape (n,)
        Input vector.
    dt_s : float
        Sample interval h, s.
    hold : {"foh", "zoh"}

    Returns
    -------
    phi, g0, g1 : ndarray
        Phi, shape (n, n); G0 and G1, shape (n,).
    """
    check_hold(hold)
    n = a.shape[0]
    big = np.zeros((n + 2, n + 2))
    big[:n, :n] = a * dt_s
    big[:n, n] = b * dt_s
    big[n, n + 1] = 1.0
    e = scipy.linalg.expm(big)
    phi, p0, p1 = e[:n, :n], e[:n, n], e[:n, n + 1]
    if hold == "zoh":
        return phi, p0, np.zeros(n)
    return phi, p0 - p1, p1


_SERIES_1 = tuple(1.0 / math.factorial(j + 1) for j in range(12, -1, -1))  # x^j/(j+1)!
_SERIES_2 = tuple(1.0 / math.factorial(j + 2) for j in range(12, -1, -1))  # x^j/(j+2)!


def _phi_functions(x: ComplexArray) -> tuple[ComplexArray, ComplexArray]:
    """phi1(x) = (e^x - 1)/x and phi2(x) = (e^x - 1 - x)/x^2, accurate for small |x| too."""
    small = np.abs(x) < 0.1
    safe = np.where(small, 1.0, x)
    em1 = np.expm1(safe)
    phi1, phi2 = em1 / safe, (em1 - safe) / safe**2
    if small.any():  # Taylor series (Horner) where the closed forms cancel
        xs = x[small]
        s1, s2 = np.zeros_like(xs), np.zeros_like(xs)
        for c1, c2 in zip(_SERIES_1, _SERIES_2, strict=True):
            s1, s2 = s1 * xs + c1, s2 * xs + c2
        phi1[small], phi2[small] = s1, s2
    # complex for complex modes (real when the modes all are: the general case is the type)
    return cast(ComplexArray, phi1), cast(ComplexArray, phi2)


def discretise_modal(
    modes: tuple[ComplexArray, ComplexArray, ComplexArray, FloatArray],
    b: FloatArray,
    dt_s: float,
    hold: str = "foh",
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """:func:`discretise` from the modes of A, in closed form per mode (no matrix exponential).

    For a mode lambda with input weight beta and x = lambda h: Phi = e^x, the zero-order-hold
    integral h phi1(x) beta and the first-order-hold gain G1 = h phi2(x) beta.

    Parameters
    ----------
    modes : tuple
        :func:`modal_decomposition` of A.
    b : ndarray, shape (n,)
        Input vector.
    dt_s : float
        Sample interval h, s.
    hold : {"foh", "zoh"}

    Returns
    -------
    phi, g0, g1 : ndarray
        Phi, shape (n, n); G0 and G1, shape (n,).
    """
    check_hold(hold)
    eigenvalues, vectors, inverse, weight = modes
    phi1, phi2 = _phi_functions(eigenvalues * dt_s)
    mix = vectors * weight
    beta = inverse @ b
    phi = ((mix * np.exp(eigenvalues * dt_s)) @ inverse).real
    p0 = (mix @ (dt_s * phi1 * beta)).real
    if hold == "zoh":
        return phi, p0, np.zeros(b.size)
    p1 = (mix @ (dt_s * phi2 * beta)).real
    return phi, p0 - p1, p1


def modal_decomposition(
    a: FloatArray,
) -> tuple[ComplexArray, ComplexArray, ComplexArray, FloatArray] | None:
    """Eigen-decomposition keeping one mode of each conjugate pair, with its weight (1 or 2).

    Returns None when the eigenvectors are too ill-conditioned for a modal solution.

    Parameters
    ----------
    a : ndarray, shape (n, n)
        State matrix.

    Returns
    -------
    tuple of (eigenvalues, vectors, inverse, weight) or None
        The kept eigenvalues (k,), their right eigenvectors (n, k), the matching rows of the
        inverse eigenvector matrix (k, n), complex, and the weights (k,); None above
        ``MAX_MODAL_CONDITION``.
    """
    eigenvalues, vectors = np.linalg.eig(a)
    if np.linalg.cond(vectors) > MAX_MODAL_CONDITION:
        return None
    inverse = np.linalg.inv(vectors)
    keep = eigenvalues.imag >= 0
    weight = np.where(eigenvalues.imag > 0, 2.0, 1.0)[keep]
    return eigenvalues[keep], vectors[:, keep], inverse[keep, :], weight


def _recombine(vectors: ComplexArray, weight: FloatArray, modal: ComplexArray) -> FloatArray:
    """Real state history from the kept modal histories (one per conjugate pair)."""
    states: FloatArray = ((vectors * weight) @ modal).real
    return states


def propagate_sampled(
    a: FloatArray,
    b: FloatArray,
    u: FloatArray,
    dt_s: float,
    *,
    hold: str = "foh",
    initial_state: FloatArray | None = None,
    with_accelerations: bool = False,
) -> tuple[FloatArray, str]:
    """State history, shape (n, N), driven by the held samples ``u`` (u[k] at k dt).

    With ``with_accelerations`` the rows of the accelerations (the second half of A s + B u)
    follow the states, shape (3 n / 2, N), computed in the same pass. Returns the history and
    the name of the method used (``"modal"`` or ``"direct"``).

    Parameters
    ----------
    a : ndarray, shape (n, n)
        State matrix.
    b : ndarray, shape (n,)
        Input vector.
    u : ndarray, shape (N,)
        Input samples (N or m/s^2).
    dt_s : float
        Sample interval, s.
    hold : {"foh", "zoh"}
    initial_state : ndarray, shape (n,), optional
        The state at the first sample (default: rest).
    with_accelerations : bool
        Append the acceleration rows.

    Returns
    -------
    states : ndarray, shape (n, N) or (3 n / 2, N)
    method : str
        ``"modal"`` or ``"direct"``.
    """
    from scipy.signal import lfilter

    modes = modal_decomposition(a)
    phi, g0, g1 = (
        discretise(a, b, dt_s, hold) if modes is None else discretise_modal(modes, b, dt_s, hold)
    )
    n = a.shape[0]
    s0 = np.zeros(n) if initial_state is None else np.asarray(initial_state, dtype=float)
    # xi[k] = s[k] - G1 u[k] turns the FOH recursion into xi[k+1] = Phi xi[k] + gamma u[k]
    gamma = phi @ g1 + g0
    xi0 = s0 - g1 * u[0]
    # outputs = C_out s + D_out u: the states, then (optionally) the accelerations
    c_out, d_out = np.eye(n), np.zeros(n)
    if with_accelerations:
        c_out = np.vstack([c_out, a[n // 2 :]])
        d_out = np.concatenate([d_out, b[n // 2 :]])
    if modes is None:
        xi = _propagate_direct(phi, gamma, u, xi0)
        return c_out @ xi + np.outer(c_out @ g1 + d_out, u), "direct"
    eigenvalues, vectors, inverse, weight = modes
    lam = np.exp(eigenvalues * dt_s)
    beta = inverse @ gamma
    eta0 = inverse @ xi0
    m = lam.size
    # One real product: outputs = [Re(W), -Im(W), D] @ [Re(eta); Im(eta); u]
    stacked = np.empty((2 * m + 1, u.size))
    for i in range(m):
        eta = lfilter([0.0, beta[i]], [1.0, -lam[i]], u, zi=[eta0[i]])[0]
        stacked[i], stacked[m + i] = eta.real, eta.imag
    stacked[2 * m] = u
    w = c_out @ vectors * weight
    gains = np.hstack([w.real, -w.imag, (c_out @ g1 + d_out)[:, None]])
    return gains @ stacked, "modal"


def _propagate_direct(
    phi: FloatArray, gamma: FloatArray, u: FloatArray, xi0: FloatArray
) -> FloatArray:
    """Direct recursion xi[k+1] = Phi xi[k] + gamma u[k] (slow path, nearly defective A)."""
    from scipy.signal import dlsim

    n = phi.shape[0]
    _, _, xi = dlsim((phi, gamma[:, None], np.eye(n), np.zeros((n, 1)), 1.0), u, x0=xi0)
    return np.asarray(xi, dtype=float).T


def propagate_sine(
    a: FloatArray,
    b: FloatArray,
    sine: Sine,
    t_s: FloatArray,
    *,
    initial_state: FloatArray | None = None,
    start_s: float | None = None,
) -> FloatArray:
    """Exact state history, shape (n, N), for u = sine(t), from the state at ``start_s``.

    s(t) = Im(S e^{i(Omega t + psi)}) + e^{A (t - t0)} (s(t0) - s_p(t0)), with
    S = (i Omega I - A)^{-1} B amplitude. ``start_s`` defaults to ``t_s[0]``.

    Parameters
    ----------
    a : ndarray, shape (n, n)
        State matrix.
    b : ndarray, shape (n,)
        Input vector.
    sine : Sine
        The input.
    t_s : ndarray, shape (N,)
        Output times, s (any grid).
    initial_state : ndarray, shape (n,), optional
        The state at ``start_s`` (default: rest).
    start_s : float, optional
        When that state holds, s.

    Returns
    -------
    ndarray, shape (n, N)

    Raises
    ------
    ConfigError
        When the sine's frequency lies exactly on an undamped mode.
    """
    n = a.shape[0]
    t0 = float(t_s[0]) if start_s is None else float(start_s)
    s0 = np.zeros(n) if initial_state is None else np.asarray(initial_state, dtype=float)
    omega = sine.omega_rad_s
    try:
        amplitude = np.linalg.solve(1j * omega * np.eye(n) - a, b * sine.amplitude)
    except np.linalg.LinAlgError as exc:
        raise ConfigError(
            f"the sine at {sine.frequency_hz} Hz sits exactly on an undamped mode: the "
            "response grows without bound; add damping or move the frequency"
        ) from exc
    phase = np.exp(1j * (omega * t_s + sine.phase_rad))
    particular: FloatArray = (amplitude[:, None] * phase[None, :]).imag
    sp0 = (amplitude * np.exp(1j * (omega * t0 + sine.phase_rad))).imag
    modes = modal_decomposition(a)
    tau = t_s - t0
    if modes is None:
        free = _free_response_direct(a, s0 - sp0, tau)
    else:
        eigenvalues, vectors, inverse, weight = modes
        modal = np.exp(eigenvalues[:, None] * tau[None, :]) * (inverse @ (s0 - sp0))[:, None]
        free = _recombine(vectors, weight, modal)
    states: FloatArray = particular + free
    return states


def _free_response_direct(a: FloatArray, s0: FloatArray, tau: FloatArray) -> FloatArray:
    """e^{A tau} s0 without a modal decomposition (slow path, nearly defective systems)."""
    steps = np.diff(tau)
    free = np.empty((a.shape[0], tau.size))
    free[:, 0] = scipy.linalg.expm(a * tau[0]) @ s0
    uniform = steps.size > 0 and np.allclose(steps, steps[0], rtol=1e-12, atol=0)
    step_matrix = scipy.linalg.expm(a * steps[0]) if uniform else None
    for k in range(1, tau.size):
        matrix = scipy.linalg.expm(a * steps[k - 1]) if step_matrix is None else step_matrix
        free[:, k] = matrix @ free[:, k - 1]
    return free


def derivatives(a: FloatArray, b: FloatArray, states: FloatArray, u: FloatArray) -> FloatArray:
    """State derivatives A s + B u at every sample, shape (n, N).

    Parameters
    ----------
    a : ndarray, shape (n, n)
        State matrix.
    b : ndarray, shape (n,)
        Input vector.
    states : ndarray, shape (n, N)
    u : ndarray, shape (N,)
        The input at the same samples.

    Returns
    -------
    ndarray, shape (n, N)
    """
    rates: FloatArray = a @ states + np.outer(b, u)
    return rates
