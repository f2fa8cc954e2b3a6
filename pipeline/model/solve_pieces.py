"""The exact sampled solution over many constant pieces at once (a slowly drifting structure).

A fixed cable on a frame whose stiffness and damping drift is solved piece by piece, each piece
time-invariant (its coefficients held, :mod:`pipeline.adaptive.solver`). One call of
:func:`pipeline.model.solve_lti.propagate_sampled` per piece costs a few hundred microseconds of
Python and LAPACK overhead for a few dozen samples; here every piece is discretised in one
batched eigen-decomposition, the zero-state responses of all pieces run side by side, and only
the hand-over of the state from each piece to the next is a loop (a 4-vector per piece). The
discretisation (first-order hold, closed form per mode) and the recursion are those of
``propagate_sampled``; results agree with it to rounding.
"""

from __future__ import annotations

import numpy as np

from pipeline.arrays import ComplexArray, FloatArray
from pipeline.model.solve_lti import MAX_MODAL_CONDITION, _phi_functions


def _modes(a: FloatArray) -> tuple[ComplexArray, ComplexArray, ComplexArray] | None:
    """Per piece: the eigenvalues with positive imaginary part (one of each pair), their right
    eigenvectors and the matching rows of the inverse; None unless every piece has only
    complex pairs and well-conditioned eigenvectors (the general solver handles the rest)."""
    eigenvalues, vectors = np.linalg.eig(a)
    if np.any(eigenvalues.imag == 0) or np.any(np.linalg.cond(vectors) > MAX_MODAL_CONDITION):
        return None
    inverse = np.linalg.inv(vectors)
    upper = np.argsort(eigenvalues.imag <= 0, axis=1, kind="stable")[:, : a.shape[1] // 2]
    lam = np.take_along_axis(eigenvalues, upper, axis=1)
    right = np.take_along_axis(vectors, upper[:, None, :], axis=2)
    left = np.take_along_axis(inverse, upper[:, :, None], axis=1)
    return lam, right, left


def propagate_pieces(
    a: FloatArray,
    b: FloatArray,
    u: FloatArray,
    bounds: list[tuple[int, int]],
    dt_s: float,
    initial_state: FloatArray,
) -> FloatArray | None:
    """States at every sample of consecutive time-invariant pieces driven by held samples.

    Piece ``i`` has the matrices ``a[i]``, ``b[i]`` and spans the samples ``bounds[i][0]`` to
    ``bounds[i][1]`` (inclusive; each piece starts on the previous one's last sample, whose
    state it takes over). The input is held by a first-order hold.

    Parameters
    ----------
    a : ndarray, shape (P, n, n)
        State matrices of the P pieces.
    b : ndarray, shape (P, n)
        Input vectors.
    u : ndarray, shape (N,)
        Input samples over the whole span (u[k] at k dt).
    bounds : list of (first, last) sample indices, consecutive, ``last > first``.
    dt_s : float
        Sample interval, s.
    initial_state : ndarray, shape (n,)
        The state at ``bounds[0][0]``.

    Returns
    -------
    ndarray, shape (n, N) or None
        The states (columns outside the pieces left zero); None when a piece has a real mode
        or nearly repeated ones (then solve piece by piece with ``propagate_sampled``).
    """
    modes = _modes(a)
    if modes is None:
        return None
    lam, right, left = modes
    count, n = b.shape
    x = lam * dt_s
    phi1, phi2 = _phi_functions(x)
    mix = 2.0 * right  # each kept mode stands for its conjugate pair
    beta_b = np.einsum("pkn,pn->pk", left, b)
    decay = np.exp(x)
    phi = np.einsum("pnk,pk,pkm->pnm", mix, decay, left).real
    p0 = np.einsum("pnk,pk->pn", mix, dt_s * phi1 * beta_b).real
    g1 = np.einsum("pnk,pk->pn", mix, dt_s * phi2 * beta_b).real
    g0 = p0 - g1
    # xi[k] = s[k] - G1 u[k] obeys xi[k+1] = Phi xi[k] + gamma u[k]; on the modes
    # eta[k+1] = lam eta[k] + beta u[k], split into the free response from the piece's first
    # state and the zero-state response F (the same for every start), computed side by side
    gamma = np.einsum("pnm,pm->pn", phi, g1) + g0
    beta = np.einsum("pkn,pn->pk", left, gamma)
    first = np.array([lo for lo, _ in bounds])
    length = np.array([hi - lo + 1 for lo, hi in bounds])
    width = int(length.max())
    index = np.minimum(first[:, None] + np.arange(width), first[:, None] + length[:, None] - 1)
    held = u[index]  # (P, width): each piece's inputs, its last one repeated past its end
    forced = np.zeros((count, width, lam.shape[1]), dtype=complex)
    for j in range(width - 1):
        forced[:, j + 1] = decay * forced[:, j] + beta * held[:, j, None]
    powers = decay[:, None, :] ** np.arange(width)[None, :, None]
    starts = np.empty((count, lam.shape[1]), dtype=complex)
    state = np.asarray(initial_state, dtype=float)
    for i in range(count):
        last = length[i] - 1
        starts[i] = left[i] @ (state - g1[i] * held[i, 0])
        eta_end = powers[i, last] * starts[i] + forced[i, last]
        state = (mix[i] @ eta_end).real + g1[i] * held[i, last]
    eta = powers * starts[:, None, :] + forced  # (P, width, modes)
    pieces = np.einsum("pnk,pjk->pnj", mix, eta).real + g1[:, :, None] * held[:, None, :]
    out = np.zeros((n, u.size))
    for i, (lo, hi) in enumerate(bounds):  # later pieces write the shared samples
        out[:, lo : hi + 1] = pieces[i, :, : hi - lo + 1]
    return out
