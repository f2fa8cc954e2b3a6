"""Time-domain simulation: the public entry points :func:`simulate` and :func:`simulate_base`."""

from __future__ import annotations

from typing import Any

import numpy as np

from pipeline.errors import ConfigError
from pipeline.model.equations import accelerations, check_equations, check_kind
from pipeline.model.excitation import Sampled, Sine, check_hold
from pipeline.model.parameters import StandParameters, check_length, check_pendulum_mode
from pipeline.model.result import SimResult
from pipeline.model.schedules import (
    ConstantLength,
    LengthSchedule,
    as_schedule,
    check_positive_on,
)
from pipeline.model.solve_lti import derivatives, propagate_sampled, propagate_sine, state_space
from pipeline.model.solve_ode import DEFAULT_ATOL, DEFAULT_RTOL, propagate_ode

SOLVERS = ("auto", "exact", "piecewise", "ode")


def _check_samples(values: Any, name: str) -> np.ndarray:
    array = np.ascontiguousarray(values, dtype=float)
    if array.ndim != 1 or array.size < 2:
        raise ConfigError(f"{name} must be a 1-D array of at least 2 samples, got {array.shape}")
    bad = np.flatnonzero(~np.isfinite(array))
    if bad.size:
        raise ConfigError(f"{name} holds {array[bad[0]]!r} at sample {bad[0]}; clean it first")
    return array


def _is_uniform(t_s: np.ndarray) -> bool:
    steps = np.diff(t_s)
    return bool(steps[0] > 0 and np.allclose(steps, steps[0], rtol=1e-9, atol=0.0))


def simulate_base(
    params: StandParameters,
    length_m: float | None,
    table_accel_m_s2: np.ndarray,
    sample_rate_hz: float,
    *,
    pendulum: str = "free",
    hold: str = "foh",
) -> SimResult:
    """Response to a sampled table acceleration at constant length, from rest.

    Exact discretisation of the linear model at the sample interval with a first-order hold
    (or ``hold="zoh"``), evaluated as per-mode recursions: exact to round-off for the held
    input, about 0.2 s for 100 s at 12.8 kHz.

    Parameters
    ----------
    params : StandParameters
    length_m : float or None
        Cable length, m (may be None when the pendulum is locked or absent).
    table_accel_m_s2 : ndarray, shape (N,)
        Table acceleration a_g, m/s^2, sample k at k / sample_rate_hz.
    sample_rate_hz : float
    pendulum : {"free", "locked", "absent"}
    hold : {"foh", "zoh"}

    Returns
    -------
    SimResult
        ``x_m`` relative to the table; ``frame_accel_m_s2`` absolute.
    """
    u = _check_samples(table_accel_m_s2, "table_accel_m_s2")
    check_hold(hold)
    if not (np.isfinite(sample_rate_hz) and sample_rate_hz > 0):
        raise ConfigError(f"sample_rate_hz = {sample_rate_hz!r} must be > 0")
    length = _length_for(pendulum, length_m)
    time_s = np.arange(u.size) / float(sample_rate_hz)
    a, b = state_space(params, length, kind="base", pendulum=pendulum)
    states, method = propagate_sampled(
        a, b, u, 1.0 / sample_rate_hz, hold=hold, with_accelerations=True
    )
    excitation = Sampled(u, float(sample_rate_hz), hold=hold)
    solver = f"exact discretisation ({hold}), {method} recursions"
    return _lti_result(
        params, time_s, a, b, states, u, "base", pendulum, length, excitation, solver
    )


def _length_for(pendulum: str, length_m: float | None) -> float:
    check_pendulum_mode(pendulum)
    if pendulum != "free" and length_m is None:
        return float("nan")
    return check_length(length_m)  # type: ignore[arg-type]


def _lti_result(
    params: StandParameters,
    time_s: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    states: np.ndarray,
    u: np.ndarray,
    kind: str,
    pendulum: str,
    length_m: float,
    excitation: Sine | Sampled,
    solver: str,
) -> SimResult:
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


def simulate(
    params: StandParameters,
    t_s: np.ndarray,
    *,
    excitation: Sine | Sampled,
    length: float | LengthSchedule | None = None,
    kind: str = "base",
    pendulum: str = "free",
    equations: str = "correct",
    nonlinear: bool = False,
    solver: str = "auto",
    initial_state: Any = None,
    method: str = "LSODA",
    rtol: float = DEFAULT_RTOL,
    atol: float = DEFAULT_ATOL,
) -> SimResult:
    """Simulate the frame-plus-pendulum model on the time grid ``t_s``.

    Parameters
    ----------
    params : StandParameters
    t_s : ndarray, shape (N,)
        Increasing output times, s. The simulation starts at ``t_s[0]`` from ``initial_state``.
    excitation : Sine or Sampled
        Table acceleration (m/s^2) for ``kind="base"``, force on the trolley (N) for
        ``kind="force"``.
    length : float or LengthSchedule
        Cable length, m, or a schedule (:mod:`pipeline.model.schedules`); ignored (may be None)
        for a locked or absent pendulum.
    kind : {"base", "force"}
    pendulum : {"free", "locked", "absent"}
    equations : {"correct", "paper"}
        ``"paper"``: the paper's printed linearised equations (5)-(6).
    nonlinear : bool
        Full trigonometric model instead of the linearised one (correct equations only).
    solver : {"auto", "exact", "ode"}
        ``"exact"``: closed form for a sine, exact discretisation for a sampled input (constant
        length, linear model, uniform grid for sampled inputs). ``"ode"``: ``solve_ivp`` with
        ``method`` and the analytic Jacobian. ``"auto"`` takes ``"exact"`` whenever it applies.
    initial_state : array_like, shape (4,), optional
        [x (m), phi (rad), x' (m/s), phi' (rad/s)] at ``t_s[0]``; zero by default.
    method, rtol, atol : ODE method and tolerances (ODE path only).

    Returns
    -------
    SimResult
    """
    t_s = _check_samples(t_s, "t_s")
    if np.any(np.diff(t_s) <= 0):
        raise ConfigError("t_s must be strictly increasing")
    check_kind(kind)
    check_pendulum_mode(pendulum)
    check_equations(equations, nonlinear)
    if solver not in SOLVERS:
        raise ConfigError(f"solver = {solver!r}; expected one of {', '.join(SOLVERS)}")
    if not isinstance(excitation, Sine | Sampled):
        raise ConfigError(f"excitation must be a Sine or a Sampled signal, got {excitation!r}")
    state0 = np.zeros(4) if initial_state is None else np.asarray(initial_state, dtype=float)
    if state0.shape != (4,) or not np.all(np.isfinite(state0)):
        raise ConfigError(f"initial_state must be 4 finite numbers [x, phi, xd, phid]: {state0}")
    rigid = pendulum != "free" or params.pendulum_mass_kg == 0
    schedule = as_schedule(length) if not (rigid and length is None) else None
    if schedule is not None:
        check_positive_on(schedule, t_s)
    exact_ok = (rigid or (schedule is not None and schedule.is_constant)) and not nonlinear
    if isinstance(excitation, Sampled) and not _is_uniform(t_s):
        exact_ok = False
    piecewise_ok = (
        not nonlinear
        and not rigid
        and schedule is not None
        and schedule.varying_interval is not None
        and (_is_uniform(t_s) or not isinstance(excitation, Sampled))
    )
    if (solver == "exact" and not exact_ok) or (solver == "piecewise" and not piecewise_ok):
        raise ConfigError(
            f"solver = {solver!r} needs the linear model, a uniform time grid for a sampled "
            "input, and a constant length ('exact') or one that varies only over a finite "
            "interval ('piecewise'); use solver='ode' or 'auto'"
        )
    if solver == "auto":
        solver = "exact" if exact_ok else "piecewise" if piecewise_ok else "ode"
    if rigid and np.any(state0[[1, 3]] != 0):
        raise ConfigError("a locked or absent pendulum needs phi = phid = 0 in initial_state")
    if solver == "exact":
        return _simulate_exact(params, t_s, excitation, schedule, kind, pendulum, rigid, state0)
    if rigid:
        raise ConfigError("the ODE path needs a free pendulum; use solver='exact' or 'auto'")
    options = {"method": method, "rtol": rtol, "atol": atol}
    if solver == "piecewise":
        return _simulate_piecewise(
            params, t_s, excitation, schedule, kind, equations, state0, options
        )
    return _simulate_ode(
        params, t_s, excitation, schedule, kind, equations, nonlinear, state0, options
    )


def _simulate_piecewise(
    params: StandParameters,
    t_s: np.ndarray,
    excitation: Sine | Sampled,
    schedule: LengthSchedule,
    kind: str,
    equations: str,
    state0: np.ndarray,
    options: dict[str, Any],
) -> SimResult:
    """Exact LTI solution where the length is constant, the ODE only where it varies.

    The ODE stretch runs from the last sample at or before the change starts to the first
    sample after it ends; the length is constant outside, so the joins are exact.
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
            piece = _simulate_exact(
                params, grid, excitation, ConstantLength(float(schedule.scalar(grid[0])[0])),
                kind, "free", False, state,
            )  # fmt: skip
        else:
            piece = _simulate_ode(
                params, grid, excitation, schedule, kind, equations, False, state, options
            )
        pieces.append(piece)
        state = piece.final_state()
    return pieces[0] if len(pieces) == 1 else _join(pieces, schedule, options)


def _join(pieces: list[SimResult], schedule: LengthSchedule, options: dict[str, Any]) -> SimResult:
    """One result from the pieces of a piecewise solution (metadata of the ODE piece)."""
    result = _join_results(pieces)
    metadata = result.metadata
    ode = [p.metadata for p in pieces if "solver_stats" in p.metadata]
    metadata["solver"] = "piecewise: exact closed form / discretisation where l is constant, " + (
        f"solve_ivp {options['method']} where it varies"
    )
    metadata["length"] = schedule.describe()
    metadata["tolerance"] = {"rtol": options["rtol"], "atol": options["atol"]}
    if ode:
        metadata["solver_stats"] = ode[0]["solver_stats"]
        metadata["equations"] = ode[0]["equations"]
    return result


_ARRAYS = (
    "time_s", "x_m", "phi_rad", "xd_m_s", "phid_rad_s", "frame_accel_m_s2",
    "pendulum_accel_m_s2", "length_m", "table_accel_m_s2", "force_n",
)  # fmt: skip


def _join_results(pieces: list[SimResult], *, drop_shared: bool = False) -> SimResult:
    """Concatenate consecutive results whose boundary samples coincide.

    The shared sample is taken from the later piece (right-continuous at a jump), or dropped
    from both with ``drop_shared`` (a join time that is not an output time).
    """
    arrays = {}
    for name in _ARRAYS:
        parts = [getattr(p, name)[:-1] for p in pieces[:-1]]
        parts += [getattr(pieces[-1], name)]
        if drop_shared:
            parts = [parts[0]] + [part[1:] for part in parts[1:]]
        arrays[name] = np.concatenate(parts)
    return SimResult(metadata=dict(pieces[-1].metadata), **arrays)


def _simulate_exact(
    params: StandParameters,
    t_s: np.ndarray,
    excitation: Sine | Sampled,
    schedule: LengthSchedule | None,
    kind: str,
    pendulum: str,
    rigid: bool,
    state0: np.ndarray,
) -> SimResult:
    length_m = float(schedule(t_s[0])[0]) if schedule is not None else float("nan")
    mode = pendulum if pendulum != "free" or not rigid else "absent"
    a, b = state_space(params, length_m, kind=kind, pendulum=mode)
    s0 = state0 if a.shape[0] == 4 else state0[[0, 2]]
    if isinstance(excitation, Sine):
        states = propagate_sine(a, b, excitation, t_s, initial_state=s0)
        solver = "exact closed form (harmonic particular + modal free response)"
    else:
        u_grid = excitation(t_s)
        dt = float(t_s[1] - t_s[0])
        states, how = propagate_sampled(
            a, b, u_grid, dt, hold=excitation.hold, initial_state=s0, with_accelerations=True
        )
        solver = f"exact discretisation ({excitation.hold}), {how} recursions"
    u = excitation(t_s)
    return _lti_result(params, t_s, a, b, states, u, kind, pendulum, length_m, excitation, solver)


def _simulate_ode(
    params: StandParameters,
    t_s: np.ndarray,
    excitation: Sine | Sampled,
    schedule: LengthSchedule,
    kind: str,
    equations: str,
    nonlinear: bool,
    state0: np.ndarray,
    options: dict[str, Any],
) -> SimResult:
    states, stats = propagate_ode(
        params, t_s, schedule=schedule, excitation=excitation, kind=kind, equations=equations,
        nonlinear=nonlinear, initial_state=state0, **options,
    )  # fmt: skip
    x, phi, xd, phid = states
    l, ld, ldd = schedule(t_s)  # noqa: E741 (l is the cable length, as in the equations)
    u = excitation(t_s)
    zeros = np.zeros_like(t_s)
    force, table = (u, zeros) if kind == "force" else (zeros, u)
    xdd, phidd = accelerations(
        params, (x, phi, xd, phid), (l, ld, ldd), force, table,
        equations=equations, nonlinear=nonlinear,
    )  # fmt: skip
    frame = xdd + table
    if nonlinear:
        cos, sin = np.cos(phi), np.sin(phi)
        bob = frame + l * (cos * phidd - sin * phid**2) + 2 * ld * cos * phid + ldd * sin
    else:
        bob = frame + l * phidd + 2 * ld * phid + ldd * phi
    metadata = _metadata(
        params, kind, "free", equations, nonlinear, excitation, f"solve_ivp {options['method']}"
    )
    metadata["length"] = schedule.describe()
    metadata["tolerance"] = {"rtol": options["rtol"], "atol": options["atol"]}
    metadata["solver_stats"] = stats
    return SimResult(
        time_s=t_s, x_m=x, phi_rad=phi, xd_m_s=xd, phid_rad_s=phid, frame_accel_m_s2=frame,
        pendulum_accel_m_s2=bob, length_m=np.asarray(l, dtype=float), table_accel_m_s2=table,
        force_n=force, metadata=metadata,
    )  # fmt: skip
