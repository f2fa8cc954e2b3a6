"""Time-domain simulation: the public entry points :func:`simulate` and :func:`simulate_base`."""

from __future__ import annotations

from typing import Any

import numpy as np

from pipeline.arrays import FloatArray
from pipeline.errors import ConfigError
from pipeline.model.drift import CoefficientSchedule, FrameDrift
from pipeline.model.equations import check_equations, check_kind
from pipeline.model.excitation import Sampled, Sine, check_hold, uniform_step
from pipeline.model.parameters import StandParameters, check_length, check_pendulum_mode
from pipeline.model.paths import (
    lti_result,
    simulate_exact,
    simulate_magnus,
    simulate_ode,
    simulate_piecewise,
)
from pipeline.model.result import SimResult
from pipeline.model.schedules import (
    LengthSchedule,
    as_schedule,
    check_positive_on,
)
from pipeline.model.solve_lti import propagate_sampled, state_space
from pipeline.model.solve_ode import DEFAULT_ATOL, DEFAULT_RTOL

SOLVERS = ("auto", "exact", "piecewise", "magnus", "ode")


def _check_samples(values: Any, name: str) -> FloatArray:
    array = np.ascontiguousarray(values, dtype=float)
    if array.ndim != 1 or array.size < 2:
        raise ConfigError(f"{name} must be a 1-D array of at least 2 samples, got {array.shape}")
    bad = np.flatnonzero(~np.isfinite(array))
    if bad.size:
        raise ConfigError(f"{name} holds {array[bad[0]]!r} at sample {bad[0]}; clean it first")
    return array


def simulate_base(
    params: StandParameters,
    length_m: float | None,
    table_accel_m_s2: FloatArray,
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

    Examples
    --------
    A 5 Hz table sine: after the transient the frame's amplitude is the table's times the
    closed-form transmissibility.

    >>> import numpy as np
    >>> from pipeline.model import StandParameters, simulate_base, transmissibility
    >>> stand = StandParameters(0.7, 0.1, 690.8723, 1.759292, 3.543558e-4)
    >>> fs = 1280.0
    >>> t = np.arange(0, 30, 1 / fs)
    >>> run = simulate_base(stand, 0.02, 0.383 * np.sin(2 * np.pi * 5.0 * t), fs)
    >>> steady = float(np.abs(run.frame_accel_m_s2[t > 25]).max())
    >>> round(steady, 3), round(0.383 * float(abs(transmissibility(stand, 0.02, 5.0)[0])), 3)
    (1.795, 1.795)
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
    return lti_result(params, time_s, a, b, states, u, "base", pendulum, length, excitation, solver)


def _length_for(pendulum: str, length_m: float | None) -> float:
    check_pendulum_mode(pendulum)
    if pendulum != "free" and length_m is None:
        return float("nan")
    return check_length(length_m)


def _check_inputs(
    t_s: Any,
    kind: str,
    pendulum: str,
    equations: str,
    nonlinear: bool,
    solver: str,
    excitation: Any,
    initial_state: Any,
) -> tuple[FloatArray, FloatArray]:
    """Validate the options of :func:`simulate`; the time grid and initial state as arrays."""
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
    return t_s, state0


def _applicable(
    t_s: FloatArray,
    excitation: Sine | Sampled,
    schedule: LengthSchedule | None,
    rigid: bool,
    nonlinear: bool,
) -> dict[str, bool]:
    """Which solvers apply, in the order ``solver="auto"`` prefers them."""
    uniform = uniform_step(t_s) is not None
    sampled_ok = uniform or not isinstance(excitation, Sampled)
    constant = rigid or (schedule is not None and schedule.is_constant)
    free = schedule if not nonlinear and not rigid else None  # the linear free pendulum's
    return {
        "exact": constant and not nonlinear and sampled_ok,
        "piecewise": free is not None and free.varying_interval is not None and sampled_ok,
        "magnus": free is not None and not free.kinks and uniform,
    }


def simulate(
    params: StandParameters,
    t_s: FloatArray,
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
    stiffness: float | CoefficientSchedule | None = None,
    damping: float | CoefficientSchedule | None = None,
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
    solver : {"auto", "exact", "piecewise", "magnus", "ode"}
        ``"exact"``: closed form for a sine, exact discretisation for a sampled input (constant
        length, linear model, uniform grid for sampled inputs). ``"magnus"``: the linear model
        with a varying length, sample by sample (:mod:`pipeline.model.solve_magnus`; uniform
        grid, no ramp corners). ``"piecewise"``: exact where the length is constant, Magnus
        (or the ODE) where it varies. ``"ode"``: ``solve_ivp`` with ``method`` and the
        analytic Jacobian (the nonlinear model, ramps, irregular grids). ``"auto"`` takes the
        first that applies in that order.
    initial_state : array_like, shape (4,), optional
        [x (m), phi (rad), x' (m/s), phi' (rad/s)] at ``t_s[0]``; zero by default.
    method, rtol, atol : ODE method and tolerances (ODE path only).
    stiffness, damping : float or CoefficientSchedule, optional
        The frame's stiffness k(t) (N/m) and damping c(t) (N s/m) in place of those of
        ``params`` (:mod:`pipeline.model.drift`): a drifting structure. Constant values take
        the exact paths; a varying one needs a free pendulum and the linear model on a uniform
        grid ("magnus", chosen by "auto" when the length has no ramp corners) or "ode".

    Returns
    -------
    SimResult
    """
    t_s, state0 = _check_inputs(t_s, kind, pendulum, equations, nonlinear, solver, excitation,
                                initial_state)  # fmt: skip
    drift = None
    if stiffness is not None or damping is not None:
        drift = FrameDrift.of(params, stiffness, damping)
        drift.check_on(t_s)
        if drift.is_constant:
            k, c = drift.at(float(t_s[0]))
            params = params.replace(
                frame_stiffness_n_per_m=float(k), frame_damping_n_s_per_m=float(c)
            )
            drift = None
    rigid = pendulum != "free" or params.pendulum_mass_kg == 0
    if drift is not None and rigid:
        raise ConfigError(
            "a drifting frame (stiffness or damping schedule) needs a free pendulum; give "
            "constant values for a locked or absent pendulum"
        )
    schedule = as_schedule(length) if not (rigid and length is None) else None
    if schedule is not None:
        check_positive_on(schedule, t_s)
    allowed = _applicable(t_s, excitation, schedule, rigid, nonlinear)
    if drift is not None:
        allowed["exact"] = allowed["piecewise"] = False
    if not allowed.get(solver, True):
        raise ConfigError(
            f"solver = {solver!r} needs the linear model and a uniform time grid (for a sampled "
            "input, or always for 'magnus', which also refuses ramp corners), and a constant "
            "length ('exact') or one that varies only over a finite interval ('piecewise'), and "
            "for both a constant frame stiffness and damping; use solver='ode' or 'auto'"
        )
    if solver == "auto":
        solver = next((name for name, ok in allowed.items() if ok), "ode")
    magnus_ok = allowed["magnus"]
    if rigid and np.any(state0[[1, 3]] != 0):
        raise ConfigError("a locked or absent pendulum needs phi = phid = 0 in initial_state")
    if solver == "exact":
        return simulate_exact(params, t_s, excitation, schedule, kind, pendulum, rigid, state0)
    if rigid:
        raise ConfigError("the ODE path needs a free pendulum; use solver='exact' or 'auto'")
    assert schedule is not None  # a free pendulum always has one (as_schedule above)
    options = {"method": method, "rtol": rtol, "atol": atol, "magnus": magnus_ok}
    if solver == "piecewise":
        return simulate_piecewise(
            params, t_s, excitation, schedule, kind, equations, state0, options
        )
    if solver == "magnus":
        return simulate_magnus(params, t_s, excitation, schedule, kind, equations, state0, drift)
    del options["magnus"]
    return simulate_ode(
        params, t_s, excitation, schedule, kind, equations, nonlinear, state0, options, drift
    )
