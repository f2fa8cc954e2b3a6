"""Sample-by-sample Magnus integrator for the linear model with a varying length.

The input is folded into the state so that each sample interval is a homogeneous linear
system z' = A~(t) z: with a first-order hold z = [s, u, (u[k+1] - u[k]) / h] (u linear over
the interval, its slope constant), with a sine z = [s, u, u'] (u'' = -w^2 u, exact). Over
each interval the fourth-order Magnus expansion with two Gauss points,

    Omega = h/2 (A1 + A2) + sqrt(3) h^2 / 12 [A2, A1],    z[k+1] = exp(Omega) z[k],

is exact for a constant length and has a local error O(h^5) otherwise: at kHz sample rates
and lengths that change over milliseconds or more it agrees with a tight ODE solution to
about 1e-10. The matrix exponentials are batched (scaling and squaring of a Taylor
polynomial) and the recursion s[k+1] = Phi[k] s[k] + w[k] runs as a blocked scan, so the
cost is a few numpy passes per chunk of samples instead of one Python call per ODE step.

References: S. Blanes, F. Casas, J. A. Oteo, J. Ros, "The Magnus expansion and some of its
applications", Physics Reports 470 (2009), sec. 5.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from pipeline.arrays import FloatArray
from pipeline.model.drift import FrameDrift
from pipeline.model.equations import damping_stiffness_arrays, load_vector_array
from pipeline.model.excitation import Sampled, Sine, uniform_step
from pipeline.model.parameters import StandParameters
from pipeline.model.schedules import LengthSchedule

_CHUNK = 32768
_BLOCK = 128
_GAUSS = (0.5 - math.sqrt(3) / 6, 0.5 + math.sqrt(3) / 6)


def _system(
    params: StandParameters,
    t: FloatArray,
    schedule: LengthSchedule,
    kind: str,
    equations: str,
    drift: FrameDrift | None = None,
) -> tuple[FloatArray, FloatArray]:
    """A(t) (N, 4, 4) and B(t) (N, 4) of the linearised model at the times ``t`` (with the
    frame's k(t), c(t) of ``drift`` when given)."""
    l, ld, ldd = schedule(t)  # noqa: E741 (l is the cable length, as in the equations)
    mt, mp = params.frame_mass_kg, params.pendulum_mass_kg
    det = mt * mp * l**2  # det M = m_p l^2 (m_t + m_p sin^2 phi) at phi = 0
    inverse = np.empty((t.size, 2, 2))
    inverse[:, 0, 0], inverse[:, 0, 1] = mp * l**2 / det, -mp * l / det
    inverse[:, 1, 0], inverse[:, 1, 1] = -mp * l / det, (mt + mp) / det
    frame = None if drift is None else drift.at(t)
    damping, stiffness = damping_stiffness_arrays(params, l, ld, ldd, equations, frame)
    a = np.zeros((t.size, 4, 4))
    a[:, 0, 2] = a[:, 1, 3] = 1.0
    a[:, 2:, :2] = -inverse @ stiffness
    a[:, 2:, 2:] = -inverse @ damping
    b = np.zeros((t.size, 4))
    b[:, 2:] = np.einsum("nij,nj->ni", inverse, load_vector_array(params, l, kind))
    return a, b


def _augmented(
    params: StandParameters,
    t: FloatArray,
    schedule: LengthSchedule,
    kind: str,
    equations: str,
    excitation: Sine | Sampled,
    h: float,
    drift: FrameDrift | None = None,
) -> FloatArray:
    a, b = _system(params, t, schedule, kind, equations, drift)
    big = np.zeros((t.size, 6, 6))
    big[:, :4, :4] = a
    big[:, :4, 4] = b
    big[:, 4, 5] = 1.0  # u' = the third state: the slope (hold) or the rate (sine)
    if isinstance(excitation, Sine):
        big[:, 5, 4] = -(excitation.omega_rad_s**2)
    return big


def _expm_batched(x: FloatArray) -> FloatArray:
    """exp of each matrix of a stack (N, n, n): scaling and squaring of a Taylor polynomial.

    The stack is scaled by 2^-s until a bound theta of its largest 1-norm (n max |x_ij|) is at
    most 1/4; the Taylor degree m is the least with theta^(m+1) / (m+1)! below the
    double-precision unit round-off (m = 8 to 10 for kHz sample intervals, at most 12).
    """
    n = x.shape[-1]
    norm = n * max(float(x.max()), -float(x.min())) if x.size else 0.0
    squarings = max(0, math.ceil(math.log2(norm / 0.25))) if norm > 0.25 else 0
    theta = norm / 2.0**squarings
    degree = next(
        (m for m in range(1, 13) if theta ** (m + 1) / math.factorial(m + 1) < 1.1e-16), 12
    )
    y = x / 2.0**squarings
    result = y * (1.0 / degree)
    diagonal = result.reshape(len(x), -1)[:, :: n + 1]  # a view: the identity added in place
    diagonal += 1.0
    for k in range(degree - 1, 0, -1):  # Horner: I + y/k (I + y/(k+1) (...))
        result = np.matmul(y, result)
        result *= 1.0 / k
        result.reshape(len(x), -1)[:, :: n + 1] += 1.0
    for _ in range(squarings):
        result = np.matmul(result, result)
    return np.asarray(result, dtype=float)


def _scan(phi: FloatArray, w: FloatArray, s0: FloatArray) -> FloatArray:
    """States s[0..N] of s[k+1] = phi[k] s[k] + w[k], blocked over ``_BLOCK`` steps (fewer
    for a short stretch, so that its cost stays proportional to its length)."""
    n = phi.shape[0]
    size = max(1, min(_BLOCK, n))
    blocks = -(-n // size)
    pad = blocks * size - n
    if pad:
        phi = np.concatenate([phi, np.broadcast_to(np.eye(4), (pad, 4, 4))])
        w = np.concatenate([w, np.zeros((pad, 4))])
    phi = phi.reshape(blocks, size, 4, 4)
    w = w.reshape(blocks, size, 4)
    x = np.zeros((blocks, 4))
    product = np.broadcast_to(np.eye(4), (blocks, 4, 4)).copy()
    for j in range(size):  # each block from rest, and its transition matrix
        x = np.einsum("bij,bj->bi", phi[:, j], x) + w[:, j]
        product = phi[:, j] @ product
    starts = np.empty((blocks, 4))
    starts[0] = s0
    for i in range(1, blocks):
        starts[i] = product[i - 1] @ starts[i - 1] + x[i - 1]
    out = np.empty((blocks, size + 1, 4))
    out[:, 0] = starts
    for j in range(size):
        out[:, j + 1] = np.einsum("bij,bj->bi", phi[:, j], out[:, j]) + w[:, j]
    states = np.concatenate([out[:, :-1].reshape(-1, 4), out[-1:, -1]])
    return states[: n + 1]


def propagate_magnus(
    params: StandParameters,
    t_s: FloatArray,
    *,
    schedule: LengthSchedule,
    excitation: Sine | Sampled,
    kind: str,
    equations: str,
    initial_state: FloatArray,
    drift: FrameDrift | None = None,
) -> FloatArray:
    """States [x, phi, x', phi'] at the uniform times ``t_s``, shape (4, N); ``drift``: the
    frame's k(t) and c(t) (evaluated at the Gauss points like the length).

    Parameters
    ----------
    params : StandParameters
    t_s : ndarray, shape (N,)
        Uniform output times, s.
    schedule : LengthSchedule
        The length l(t), without kinks.
    excitation : Sine or Sampled
    kind : {"force", "base"}
    equations : {"correct", "paper"}
    initial_state : ndarray, shape (4,)
        The state at ``t_s[0]``.
    drift : FrameDrift, optional
        The frame's k(t) and c(t).

    Returns
    -------
    ndarray, shape (4, N)
    """
    h = uniform_step(t_s) or float(t_s[1] - t_s[0])
    states = np.empty((t_s.size, 4))
    states[0] = initial_state
    if isinstance(excitation, Sine):
        u = excitation(t_s)
        v = (
            excitation.amplitude
            * excitation.omega_rad_s
            * np.cos(excitation.omega_rad_s * t_s + excitation.phase_rad)
        )
    else:
        u = excitation(t_s)
        v = np.append(np.diff(u) / h, 0.0)  # the hold's slope over each interval
    for lo in range(0, t_s.size - 1, _CHUNK):
        hi = min(lo + _CHUNK, t_s.size - 1)
        start = t_s[lo:hi]
        args = (params, None, schedule, kind, equations, excitation, h, drift)
        a1 = _augmented(*_with_times(args, start + _GAUSS[0] * h))
        a2 = _augmented(*_with_times(args, start + _GAUSS[1] * h))
        omega = 0.5 * h * (a1 + a2) + (math.sqrt(3) * h**2 / 12) * (a2 @ a1 - a1 @ a2)
        # balance x (m) against phi (rad): exp(D W D^-1) = D exp(W) D^-1 with x scaled by 1/l,
        # which keeps the norm, hence the squarings, small
        scale = np.ones(6)
        scale[[0, 2]] = 1.0 / float(np.min(schedule(start)[0]))
        ratio = scale[:, None] / scale[None, :]
        e = _expm_batched(omega * ratio) / ratio
        w = e[:, :4, 4] * u[lo:hi, None] + e[:, :4, 5] * v[lo:hi, None]
        states[lo : hi + 1] = _scan(e[:, :4, :4], w, states[lo])
    return states.T


def _with_times(args: tuple[Any, ...], t: FloatArray) -> tuple[Any, ...]:
    return (args[0], t, *args[2:])
