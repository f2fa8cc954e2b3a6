"""ODE path: the nonlinear model, ramps and irregular grids, with an analytic Jacobian.

(The linear model with a smoothly varying length on a uniform grid goes through the faster
sample-by-sample Magnus integrator, :mod:`pipeline.model.solve_magnus`, unless asked here.)

``scipy.integrate.solve_ivp`` with a stiffness-capable method (LSODA by default, switching
between Adams and BDF; Radau and BDF also accepted) and the analytic Jacobian of
:func:`pipeline.model.equations.jacobian`. Integration restarts at the schedule's breakpoints;
at a ramp corner (a jump of l', a Dirac impulse in l'') the velocities jump exactly
(``_rate_jump``) so that horizontal momentum and the moment balance hold across it.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from pipeline.arrays import FloatArray
from pipeline.errors import ConfigError, StageError
from pipeline.model.drift import FrameDrift
from pipeline.model.equations import accelerations, jacobian
from pipeline.model.parameters import StandParameters
from pipeline.model.schedules import LengthSchedule

_ODE_METHODS = ("LSODA", "Radau", "BDF", "RK45", "DOP853")
DEFAULT_RTOL = 1e-9
DEFAULT_ATOL = 1e-12


def _rate_jump(
    params: StandParameters,
    state: FloatArray,
    length_m: float,
    rate_jump_m_s: float,
    *,
    equations: str,
    nonlinear: bool,
) -> FloatArray:
    """State right after a jump of l' by ``rate_jump_m_s`` (impulsive l'' = jump * delta).

    Integrating both equations across the impulse with positions fixed gives
    Delta x' = -m_p dl' sin(phi) / (m_t + m_p sin^2 phi) and Delta phi' = -cos(phi) Delta x' / l
    (linearised: sin -> phi, sin^2 -> 0). The paper's printed equations have no l'' term, so
    under them nothing jumps.
    """
    if equations == "paper":
        return state.copy()
    phi = state[1]
    mt, mp = params.frame_mass_kg, params.pendulum_mass_kg
    if nonlinear:
        sin, cos = np.sin(phi), np.cos(phi)
        dxd = -mp * rate_jump_m_s * sin / (mt + mp * sin**2)
    else:
        cos = 1.0
        dxd = -mp * rate_jump_m_s * phi / mt
    out = state.copy()
    out[2] += dxd
    out[3] += -cos * dxd / length_m
    return out


def _zero(t_s: float) -> float:
    return 0.0


def _inputs(
    kind: str, excitation: Any
) -> tuple[Callable[[float], float], Callable[[float], float]]:
    """Scalar (force, table acceleration) functions of time."""
    return (excitation.scalar, _zero) if kind == "force" else (_zero, excitation.scalar)


def _rhs_and_jacobian(
    params: StandParameters,
    schedule: LengthSchedule,
    excitation: Any,
    kind: str,
    options: dict[str, Any],
    drift: FrameDrift | None = None,
) -> tuple[Callable[[float, FloatArray], FloatArray], Callable[[float, FloatArray], FloatArray]]:
    """The right-hand side f(t, s) and its analytic Jacobian, on scalars (fast paths)."""
    force, table = _inputs(kind, excitation)

    def frame(t: float) -> tuple[float, float] | None:
        if drift is None:
            return None
        k, c = drift.at(t)
        return float(k), float(c)

    def rhs(t: float, s: FloatArray) -> FloatArray:
        state = (float(s[0]), float(s[1]), float(s[2]), float(s[3]))
        xdd, phidd = accelerations(
            params, state, schedule.scalar(t), force(t), table(t), frame=frame(t), **options
        )
        return np.array([state[2], state[3], xdd, phidd])

    def jac(t: float, s: FloatArray) -> FloatArray:
        return jacobian(
            params, tuple(s), schedule.scalar(t), force(t), table(t), frame=frame(t), **options
        )

    return rhs, jac


def propagate_ode(
    params: StandParameters,
    t_s: FloatArray,
    *,
    schedule: LengthSchedule,
    excitation: Any,
    kind: str,
    equations: str,
    nonlinear: bool,
    initial_state: ArrayLike,
    method: str = "LSODA",
    rtol: float = DEFAULT_RTOL,
    atol: float = DEFAULT_ATOL,
    max_step_s: float = np.inf,
    drift: FrameDrift | None = None,
) -> tuple[FloatArray, dict[str, Any]]:
    """States [x, phi, x', phi'] at ``t_s`` (shape (4, N)) and solver statistics; ``drift``:
    the frame's k(t) and c(t) (integration also restarts at its breakpoints).

    Parameters
    ----------
    params : StandParameters
    t_s : ndarray, shape (N,)
        Output times, s.
    schedule : LengthSchedule
    excitation : Sine or Sampled
    kind : {"force", "base"}
    equations : {"correct", "paper"}
    nonlinear : bool
    initial_state : array_like, shape (4,)
        The state at ``t_s[0]``.
    method : {"LSODA", "Radau", "BDF", "RK45", "DOP853"}
        The ``scipy.integrate.solve_ivp`` method.
    rtol, atol : float
        Its tolerances.
    max_step_s : float
        Its largest step, s.
    drift : FrameDrift, optional

    Returns
    -------
    states : ndarray, shape (4, N)
    stats : dict
        ``nfev``, ``njev`` and ``segments`` (integrations between restarts).

    Raises
    ------
    ConfigError
        For an unknown method.
    """
    from scipy.integrate import solve_ivp

    if method not in _ODE_METHODS:
        raise ConfigError(f"ode method = {method!r}; expected one of {', '.join(_ODE_METHODS)}")
    options: dict[str, Any] = {"equations": equations, "nonlinear": nonlinear}
    rhs, jac = _rhs_and_jacobian(params, schedule, excitation, kind, options, drift)
    t_start, t_end = float(t_s[0]), float(t_s[-1])
    # times closer than this to an edge are the edge (no sliver segments for the solver)
    snap = 1e-9 * max(1.0, abs(t_start), abs(t_end))
    jumps = {_snap(t, t_start, t_end, snap): dl for t, dl in schedule.kinks}
    drift_breaks = drift.breakpoints if drift is not None else ()
    cuts = {_snap(t, t_start, t_end, snap) for t in (*schedule.breakpoints, *jumps, *drift_breaks)}
    edges = [t_start, *sorted(t for t in cuts if t_start < t < t_end), t_end]
    states = np.empty((4, t_s.size))
    state = np.asarray(initial_state, dtype=float).copy()
    if t_start in jumps:
        state = _rate_jump(params, state, _length_at(schedule, t_start), jumps[t_start], **options)
    stats = {"nfev": 0, "njev": 0, "segments": len(edges) - 1}
    extra = {"jac": jac} if method in ("LSODA", "Radau", "BDF") else {}
    for i, (ta, tb) in enumerate(itertools.pairwise(edges)):
        last = i == len(edges) - 2
        select = (t_s >= ta) & ((t_s <= tb) if last else (t_s < tb))
        wanted = t_s[select]
        evaluate = wanted if last else np.append(wanted, tb)  # tb: the state for the next one
        sol = solve_ivp(
            rhs, (ta, tb), state, method=method, t_eval=evaluate, rtol=rtol, atol=atol,
            max_step=max_step_s, **extra,
        )  # fmt: skip
        if not sol.success or sol.y.shape[1] != evaluate.size:
            raise StageError(f"ODE solver {method} failed between {ta} s and {tb} s: {sol.message}")
        states[:, select] = sol.y[:, : wanted.size]
        stats["nfev"] += int(sol.nfev)
        stats["njev"] += int(sol.njev)
        state = sol.y[:, -1].copy()
        if tb in jumps and not last:
            state = _rate_jump(params, state, _length_at(schedule, tb), jumps[tb], **options)
    return states, stats


def _snap(t: float, t_start: float, t_end: float, tolerance: float) -> float:
    for edge in (t_start, t_end):
        if abs(t - edge) <= tolerance:
            return edge
    return float(t)


def _length_at(schedule: LengthSchedule, t_s: float) -> float:
    return float(schedule(t_s)[0])
