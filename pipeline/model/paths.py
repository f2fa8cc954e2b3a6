"""The solver paths behind :func:`pipeline.model.simulate`: exact, piecewise, Magnus, ODE."""

from __future__ import annotations

from typing import Any

import numpy as np

from pipeline.arrays import FloatArray
from pipeline.model.drift import FrameDrift
from pipeline.model.equations import accelerations
from pipeline.model.excitation import Sampled, Sine, uniform_step
from pipeline.model.parameters import StandParameters
from pipeline.model.result import SimResult
from pipeline.model.schedules import ConstantLength, LengthSchedule
from pipeline.model.solve_lti import derivatives, propagate_sampled, propagate_sine, state_space
from pipeline.model.solve_magnus import propagate_magnus
from pipeline.model.solve_ode import propagate_ode


def lti_result(
    params: StandParameters,
    time_s: FloatArray,
    a: FloatArray,
    b: FloatArray,
    states: FloatArray,
    u: FloatArray,
    kind: str,
    pendulum: str,
    length_m: float,
    excitation: Sine | Sampled,
    solver: str,
) -> SimResult:
    """A :class:`SimResult` from the states of a constant-length linear solution.

    Parameters
    ----------
    params : StandParameters
    time_s : ndarray, shape (N,)
        Output times, s.
    a, b : ndarray
        The state-space model (:func:`pipeline.model.solve_lti.state_space`) the states solve.
    states : ndarray, shape (n, N) or (3 n / 2, N)
        The states, with or without the accelerations appended (computed here when absent).
    u : ndarray, shape (N,)
        The input at ``time_s``: force (N) or table acceleration (m/s^2).
    kind : {"force", "base"}
    pendulum : {"free", "locked", "absent"}
    length_m : float
        The constant cable length, m.
    excitation : Sine or Sampled
    solver : str
        The method, as the metadata records it.

    Returns
    -------
    SimResult
    """
    n = a.shape[0]
    if states.shape[0] == n:  # accelerations not yet appended
        states = np.vstack([states, derivatives(a, b, states, u)[n // 2 :]])
    zeros = np.zeros_like(time_s)
    if n == 4:
        x, phi, xd, phid, xdd, phidd = states
    else:
        (x, xd, xdd), phi, phid = states, zeros, zeros
    frame = xdd + u if kind == "base" else xdd
    if pendulum == "free" and n == 4:
        bob = frame + length_m * phidd
    else:
        bob = frame.copy() if pendulum == "locked" else np.full_like(time_s, np.nan)
    metadata = _metadata(params, kind, pendulum, "correct", False, excitation, solver)
    metadata["length"] = {"schedule": "ConstantLength", "length_m": length_m}
    metadata["tolerance"] = (
        "round-off (closed form)"
        if isinstance(excitation, Sine)
        else f"round-off (exact for the {excitation.hold}-held input)"
    )
    return SimResult(
        time_s=time_s, x_m=x, phi_rad=phi, xd_m_s=xd, phid_rad_s=phid,
        frame_accel_m_s2=frame, pendulum_accel_m_s2=bob,
        length_m=np.full_like(time_s, length_m if pendulum == "free" else np.nan),
        table_accel_m_s2=u if kind == "base" else zeros, force_n=u if kind == "force" else zeros,
        metadata=metadata,
    )  # fmt: skip


def _metadata(
    params: StandParameters,
    kind: str,
    pendulum: str,
    equations: str,
    nonlinear: bool,
    excitation: Sine | Sampled,
    solver: str,
) -> dict[str, Any]:
    return {
        "parameters": params.as_dict(),
        "kind": kind,
        "pendulum": pendulum,
        "equations": equations,
        "nonlinear": nonlinear,
        "excitation": excitation.describe(),
        "solver": solver,
    }


def simulate_piecewise(
    params: StandParameters,
    t_s: FloatArray,
    excitation: Sine | Sampled,
    schedule: LengthSchedule,
    kind: str,
    equations: str,
    state0: FloatArray,
    options: dict[str, Any],
) -> SimResult:
    """Exact LTI solution where the length is constant; Magnus (or the ODE, for a ramp's
    corners) only where it varies.

    The varying stretch runs from the last sample at or before the change starts to the first
    sample after it ends; the length is constant outside, so the joins are exact.

    Parameters
    ----------
    params : StandParameters
    t_s : ndarray, shape (N,)
        Output times, s (uniform where a sampled input is used).
    excitation : Sine or Sampled
    schedule : LengthSchedule
        A schedule whose ``varying_interval`` is finite.
    kind : {"force", "base"}
    equations : {"correct", "paper"}
    state0 : ndarray, shape (4,)
        The state at ``t_s[0]``.
    options : dict
        ``method``, ``rtol``, ``atol`` of the ODE and ``magnus`` (whether the varying stretch
        may use the Magnus integrator).

    Returns
    -------
    SimResult
    """
    start_s, end_s = schedule.varying_interval  # type: ignore[misc]
    margin = 1e-9 * max(1.0, abs(end_s))  # a corner on the last sample still lies inside
    first = max(int(np.searchsorted(t_s, start_s, side="right")) - 1, 0)
    last = min(int(np.searchsorted(t_s, end_s + margin, side="right")), t_s.size - 1)
    pieces: list[SimResult] = []
    state = state0
    bounds = [(0, first, "exact"), (first, last, "ode"), (last, t_s.size - 1, "exact")]
    for lo, hi, how in bounds:
        if hi <= lo:
            continue
        grid = t_s[lo : hi + 1]
        if how == "exact":
            piece = simulate_exact(
                params, grid, excitation, ConstantLength(float(schedule.scalar(grid[0])[0])),
                kind, "free", False, state,
            )  # fmt: skip
        elif options["magnus"]:
            piece = simulate_magnus(params, grid, excitation, schedule, kind, equations, state)
        else:
            ode_options = {k: v for k, v in options.items() if k != "magnus"}
            piece = simulate_ode(
                params, grid, excitation, schedule, kind, equations, False, state, ode_options
            )
        pieces.append(piece)
        state = piece.final_state()
    return pieces[0] if len(pieces) == 1 else _join(pieces, schedule, options)


def _join(pieces: list[SimResult], schedule: LengthSchedule, options: dict[str, Any]) -> SimResult:
    """One result from the pieces of a piecewise solution (metadata of the ODE piece)."""
    result = join_results(pieces)
    metadata = result.metadata
    varying = next(p.metadata for p in pieces if "solver_stats" in p.metadata)
    metadata["solver"] = "piecewise: exact where l is constant, " + (
        f"{varying['solver']} where it varies"
    )
    metadata["length"] = schedule.describe()
    metadata["tolerance"] = varying["tolerance"]
    metadata["solver_stats"] = varying["solver_stats"]
    metadata["equations"] = varying["equations"]
    return result


_ARRAYS = (
    "time_s", "x_m", "phi_rad", "xd_m_s", "phid_rad_s", "frame_accel_m_s2",
    "pendulum_accel_m_s2", "length_m", "table_accel_m_s2", "force_n",
)  # fmt: skip


def join_results(pieces: list[SimResult], *, drop_shared: bool = False) -> SimResult:
    """Concatenate consecutive results whose boundary samples coincide.

    The shared sample is taken from the later piece (right-continuous at a jump), or dropped
    from both with ``drop_shared`` (a join time that is not an output time).

    Parameters
    ----------
    pieces : list of SimResult
        Consecutive results, each starting where the previous one ends.
    drop_shared : bool
        Drop the shared boundary samples instead of keeping the later piece's.

    Returns
    -------
    SimResult
        With the metadata of the last piece.
    """
    arrays = {}
    for name in _ARRAYS:
        parts = [getattr(p, name)[:-1] for p in pieces[:-1]]
        parts += [getattr(pieces[-1], name)]
        if drop_shared:
            parts = [parts[0]] + [part[1:] for part in parts[1:]]
        arrays[name] = np.concatenate(parts)
    return SimResult(metadata=dict(pieces[-1].metadata), **arrays)


def simulate_exact(
    params: StandParameters,
    t_s: FloatArray,
    excitation: Sine | Sampled,
    schedule: LengthSchedule | None,
    kind: str,
    pendulum: str,
    rigid: bool,
    state0: FloatArray,
) -> SimResult:
    """Constant length: the closed form for a sine, the exact discretisation for a sampled input.

    Parameters
    ----------
    params : StandParameters
    t_s : ndarray, shape (N,)
        Output times, s.
    excitation : Sine or Sampled
    schedule : LengthSchedule or None
        A constant schedule (None for a locked or absent pendulum without a length).
    kind : {"force", "base"}
    pendulum : {"free", "locked", "absent"}
    rigid : bool
        Whether the pendulum moves with the frame (locked, absent or of zero mass).
    state0 : ndarray, shape (4,)
        The state at ``t_s[0]``.

    Returns
    -------
    SimResult
    """
    length_m = float(schedule(t_s[0])[0]) if schedule is not None else float("nan")
    mode = pendulum if pendulum != "free" or not rigid else "absent"
    a, b = state_space(params, length_m, kind=kind, pendulum=mode)
    s0 = state0 if a.shape[0] == 4 else state0[[0, 2]]
    if isinstance(excitation, Sine):
        states = propagate_sine(a, b, excitation, t_s, initial_state=s0)
        solver = "exact closed form (harmonic particular + modal free response)"
    else:
        u_grid = excitation(t_s)
        dt = uniform_step(t_s) or float(t_s[1] - t_s[0])
        states, how = propagate_sampled(
            a, b, u_grid, dt, hold=excitation.hold, initial_state=s0, with_accelerations=True
        )
        solver = f"exact discretisation ({excitation.hold}), {how} recursions"
    u = excitation(t_s)
    return lti_result(params, t_s, a, b, states, u, kind, pendulum, length_m, excitation, solver)


def simulate_ode(
    params: StandParameters,
    t_s: FloatArray,
    excitation: Sine | Sampled,
    schedule: LengthSchedule,
    kind: str,
    equations: str,
    nonlinear: bool,
    state0: FloatArray,
    options: dict[str, Any],
    drift: FrameDrift | None = None,
) -> SimResult:
    """The ODE path (``scipy.integrate.solve_ivp``): nonlinear, paper's equations, any grid.

    Parameters
    ----------
    params : StandParameters
    t_s : ndarray, shape (N,)
        Output times, s.
    excitation : Sine or Sampled
    schedule : LengthSchedule
    kind : {"force", "base"}
    equations : {"correct", "paper"}
    nonlinear : bool
    state0 : ndarray, shape (4,)
        The state at ``t_s[0]``.
    options : dict
        ``method``, ``rtol`` and ``atol`` of ``solve_ivp``.
    drift : FrameDrift, optional
        The frame's k(t) and c(t).

    Returns
    -------
    SimResult
        Its metadata holds the solver's statistics.
    """
    states, stats = propagate_ode(
        params, t_s, schedule=schedule, excitation=excitation, kind=kind, equations=equations,
        nonlinear=nonlinear, initial_state=state0, drift=drift, **options,
    )  # fmt: skip
    model = (kind, equations, nonlinear)
    result = _varying_result(params, t_s, states, excitation, schedule, model, drift)
    result.metadata["solver"] = f"solve_ivp {options['method']}"
    result.metadata["tolerance"] = {"rtol": options["rtol"], "atol": options["atol"]}
    result.metadata["solver_stats"] = stats
    return result


def simulate_magnus(
    params: StandParameters,
    t_s: FloatArray,
    excitation: Sine | Sampled,
    schedule: LengthSchedule,
    kind: str,
    equations: str,
    state0: FloatArray,
    drift: FrameDrift | None = None,
) -> SimResult:
    """The fourth-order Magnus path: the linear model with a varying length on a uniform grid.

    Parameters
    ----------
    params : StandParameters
    t_s : ndarray, shape (N,)
        Uniform output times, s.
    excitation : Sine or Sampled
    schedule : LengthSchedule
        Without kinks (a ramp's corners need the ODE path).
    kind : {"force", "base"}
    equations : {"correct", "paper"}
    state0 : ndarray, shape (4,)
        The state at ``t_s[0]``.
    drift : FrameDrift, optional
        The frame's k(t) and c(t).

    Returns
    -------
    SimResult
    """
    states = propagate_magnus(
        params, t_s, schedule=schedule, excitation=excitation, kind=kind, equations=equations,
        initial_state=state0, drift=drift,
    )  # fmt: skip
    model = (kind, equations, False)
    result = _varying_result(params, t_s, states, excitation, schedule, model, drift)
    hold = "sine exact" if isinstance(excitation, Sine) else f"{excitation.hold} input"
    result.metadata["solver"] = f"Magnus order 4 per sample ({hold})"
    result.metadata["tolerance"] = "local error O(h^5) in the length variation"
    result.metadata["solver_stats"] = {"steps": int(t_s.size - 1)}
    return result


def _varying_result(
    params: StandParameters,
    t_s: FloatArray,
    states: FloatArray,
    excitation: Sine | Sampled,
    schedule: LengthSchedule,
    model: tuple[str, str, bool],
    drift: FrameDrift | None = None,
) -> SimResult:
    """Outputs of a varying-length (or drifting-frame) solution from its states."""
    kind, equations, nonlinear = model
    x, phi, xd, phid = states
    l, ld, ldd = schedule(t_s)  # noqa: E741 (l is the cable length, as in the equations)
    u = excitation(t_s)
    zeros = np.zeros_like(t_s)
    force, table = (u, zeros) if kind == "force" else (zeros, u)
    xdd, phidd = accelerations(
        params, (x, phi, xd, phid), (l, ld, ldd), force, table,
        equations=equations, nonlinear=nonlinear, frame=None if drift is None else drift.at(t_s),
    )  # fmt: skip
    frame = xdd + table
    if nonlinear:
        cos, sin = np.cos(phi), np.sin(phi)
        bob = frame + l * (cos * phidd - sin * phid**2) + 2 * ld * cos * phid + ldd * sin
    else:
        bob = frame + l * phidd + 2 * ld * phid + ldd * phi
    metadata = _metadata(params, kind, "free", equations, nonlinear, excitation, "")
    metadata["length"] = schedule.describe()
    if drift is not None:
        metadata["frame_drift"] = drift.describe()
    return SimResult(
        time_s=t_s, x_m=x, phi_rad=phi, xd_m_s=xd, phid_rad_s=phid, frame_accel_m_s2=frame,
        pendulum_accel_m_s2=bob, length_m=np.asarray(l, dtype=float), table_accel_m_s2=table,
        force_n=force, metadata=metadata,
    )  # fmt: skip
