"""One adaptive run in simulation: scenario, policy, actuator and model, chunk by chunk.

The loop is the stand's: the acquisition delivers a chunk of samples (``chunk_s``); the policy
sees the frame accelerometer's samples of that chunk (plus the sensor's noise, seeded) and
answers with a length command; the actuator moves the cable towards it over the next chunk;
the model (:class:`~pipeline.adaptive.solver.ChunkSolver`) advances the structure with the
length the cable actually takes. The command therefore acts one chunk late, as on hardware.
Nothing here is random apart from the seeded sensor noise: a run repeated gives the same
samples, bit for bit. A fixed length on a frame that does not drift is solved in one piece;
on a drifting frame it goes through the same loop as the controllers (the same hold of k and
c), so that fixed and retuned lengths are compared on equal terms.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from pipeline.adaptive.actuator import Actuator, CableState, Motion
from pipeline.adaptive.policies import Context, FixedLength, Policy
from pipeline.adaptive.scenario import Scenario
from pipeline.adaptive.solver import ChunkSolver
from pipeline.errors import ConfigError
from pipeline.model import Sampled, StandParameters, simulate
from pipeline.model.equations import accelerations
from pipeline.model.solve_lti import propagate_sampled, state_space
from pipeline.model.solve_pieces import propagate_pieces


@dataclasses.dataclass
class AdaptiveRun:
    """Time histories of one policy's run (SI units), one entry per sample."""

    policy: str
    time_s: np.ndarray
    table_m_s2: np.ndarray
    frame_m_s2: np.ndarray
    commanded_length_m: np.ndarray
    length_m: np.ndarray
    rate_m_s: np.ndarray
    identified_hz: np.ndarray
    excitation_hz: np.ndarray
    frame_hz: np.ndarray
    stats: dict[str, Any]


def _absent_chunk(params: StandParameters, u: np.ndarray, h: float, state: np.ndarray) -> Any:
    """The frame without the pendulum mass over a chunk: states [x, x'] and frame accel."""
    a, b = state_space(params, math.nan, kind="base", pendulum="absent")
    out, _ = propagate_sampled(a, b, u, h, initial_state=state, with_accelerations=True)
    return out[:2], out[2] + u


def _fixed_run(
    stand: StandParameters,
    scenario: Scenario,
    policy: FixedLength,
    actuator: Actuator,
    t: np.ndarray,
    table: np.ndarray,
    excitation_hz: np.ndarray,
) -> AdaptiveRun:
    """A fixed length on a frame that does not drift needs no loop: the exact LTI solution of
    the whole run at once."""
    began = time.perf_counter()
    fs = 1.0 / (t[1] - t[0])
    length = actuator.clip(policy.length_m)
    result = simulate(stand, t, excitation=Sampled(table, fs), length=length)
    full = np.full(t.size, length)
    return AdaptiveRun(
        policy=policy.name, time_s=t, table_m_s2=table, frame_m_s2=result.frame_accel_m_s2,
        commanded_length_m=full, length_m=full.copy(), rate_m_s=np.zeros(t.size),
        identified_hz=np.full(t.size, np.nan), excitation_hz=excitation_hz,
        frame_hz=scenario.true_frame_hz(stand, t),
        stats={"solver": result.metadata["solver"], "compute_s": time.perf_counter() - began,
               "policy_s": 0.0},
    )  # fmt: skip


def _fixed_drifting_run(
    solver: ChunkSolver,
    scenario: Scenario,
    policy: FixedLength,
    actuator: Actuator,
    t: np.ndarray,
    table: np.ndarray,
    excitation_hz: np.ndarray,
    chunk: int,
) -> AdaptiveRun | None:
    """A fixed length on a drifting frame: the chunk loop's pieces (the same hold of k and c)
    solved in one batch (:func:`pipeline.model.solve_pieces.propagate_pieces`), as the cable
    never moves and the policy never changes its answer. None where the batch does not apply
    (a piece with a real mode): the loop solves it then."""
    began = time.perf_counter()
    n, length = t.size, actuator.clip(policy.length_m)
    pieces = []
    for i0 in range(0, n - 1, chunk):
        i1 = min(i0 + chunk, n - 1)
        pieces += [(i0 + lo, i0 + hi, p) for lo, hi, p in solver._pieces(t[i0 : i1 + 1])]
    matrices = [state_space(p, length, kind="base") for _, _, p in pieces]
    a = np.stack([m[0] for m in matrices])
    b = np.stack([m[1] for m in matrices])
    bounds = [(lo, hi) for lo, hi, _ in pieces]
    states = propagate_pieces(a, b, table, bounds, solver.step_s, np.zeros(4))
    if states is None:
        return None
    frame = np.empty(n)
    for lo, hi, params in pieces:
        rows = slice(lo, hi + 1)
        still = (np.full(hi - lo + 1, length), np.zeros(hi - lo + 1), np.zeros(hi - lo + 1))
        xdd, _ = accelerations(params, tuple(states[:, rows]), still, 0.0, table[rows])
        frame[rows] = xdd + table[rows]
    full = np.full(n, length)
    stats = {"exact_samples": n - 1, "magnus_samples": 0, "pieces": len(pieces),
             "compute_s": time.perf_counter() - began, "policy_s": 0.0}  # fmt: skip
    return AdaptiveRun(
        policy=policy.name, time_s=t, table_m_s2=table, frame_m_s2=frame,
        commanded_length_m=full, length_m=full.copy(), rate_m_s=np.zeros(n),
        identified_hz=np.full(n, np.nan), excitation_hz=excitation_hz,
        frame_hz=scenario.true_frame_hz(solver.params, t), stats=stats,
    )  # fmt: skip


def run_policy(
    stand: StandParameters,
    scenario: Scenario,
    policy: Policy | None,
    actuator: Actuator,
    duration_s: float,
    sample_rate_hz: float,
    *,
    chunk_s: float = 0.1,
    controller_stand: StandParameters | None = None,
    noise_rms_m_s2: float = 0.0,
    noise_seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
) -> AdaptiveRun:
    """Run ``policy`` (None: no pendulum mass, the reference) through ``scenario``.

    Parameters
    ----------
    stand : the true stand (its k and c drift as the scenario says).
    scenario, policy, actuator : see :mod:`pipeline.adaptive`.
    duration_s, sample_rate_hz : the run's length and the stand's sample rate.
    chunk_s : the acquisition's chunk: the policy is stepped once per chunk.
    controller_stand : the controller's model of the stand (default: ``stand``).
    noise_rms_m_s2, noise_seed : white noise added to what the policy sees.
    progress : called with (chunks done, chunks) after each chunk (given, a fixed length on a
        drifting frame goes through the chunk loop instead of the batch).
    """
    n = round(duration_s * sample_rate_hz) + 1
    chunk = max(1, round(chunk_s * sample_rate_hz))
    if n < 2 * chunk:
        raise ConfigError(
            f"duration_s = {duration_s!r} must cover at least two chunks of {chunk_s} s"
        )
    h = 1.0 / sample_rate_hz
    t = np.arange(n) * h
    table, excitation_hz = scenario.table(stand, t)
    drift = scenario.frame_drift(stand)
    if isinstance(policy, FixedLength) and drift.is_constant:
        return _fixed_run(stand, scenario, policy, actuator, t, table, excitation_hz)
    solver = ChunkSolver(stand, drift, sample_rate_hz)
    if isinstance(policy, FixedLength) and progress is None:
        run = _fixed_drifting_run(solver, scenario, policy, actuator, t, table, excitation_hz,
                                  chunk)  # fmt: skip
        if run is not None:
            return run
    frame = np.empty(n)
    length, rate, commanded = np.full(n, np.nan), np.zeros(n), np.full(n, np.nan)
    identified = np.full(n, np.nan)
    rng = np.random.default_rng(noise_seed)
    began = time.perf_counter()
    policy_s = 0.0
    if policy is not None:
        model = controller_stand or stand
        context = Context(sample_rate_hz, model, actuator.min_length_m, actuator.max_length_m)
        command = policy.start(context)
        cable = CableState(actuator, command.length_m)
        state = np.zeros(4)
    else:
        state = np.zeros(2)
    starts = list(range(0, n - 1, chunk))
    for index, i0 in enumerate(starts):
        i1 = min(i0 + chunk, n - 1)
        rows = slice(i0, i1 + 1)
        if policy is None:
            k, c = (float(v) for v in drift.at(0.5 * (t[i0] + t[i1])))
            params = stand.replace(frame_stiffness_n_per_m=k, frame_damping_n_s_per_m=c)
            states, values = _absent_chunk(params, table[rows], h, state)
            frame[rows] = values
            state = states[:, -1]
        else:
            cable.command(command.length_m)
            motion: Motion = cable.advance(i1 - i0, h)
            out = solver.advance(t[rows], table[rows], motion, state)
            frame[rows] = out.frame_m_s2
            length[rows], rate[rows], _ = motion.at_samples()
            commanded[rows] = cable.actuator.clip(command.length_m)
            identified[rows] = command.identified_hz
            state = out.states[:, -1]
            arrived = slice(i0 if index == 0 else i0 + 1, i1 + 1)
            seen = frame[arrived]
            if noise_rms_m_s2 > 0:
                seen = seen + rng.normal(0.0, noise_rms_m_s2, seen.size)
            tick = time.perf_counter()
            command = policy.step(t[arrived], seen)
            policy_s += time.perf_counter() - tick
        if progress is not None:
            progress(index + 1, len(starts))
    stats = {**solver.stats, "compute_s": time.perf_counter() - began, "policy_s": policy_s}
    name = policy.name if policy is not None else "none"
    return AdaptiveRun(
        policy=name, time_s=t, table_m_s2=table, frame_m_s2=frame, commanded_length_m=commanded,
        length_m=length, rate_m_s=rate, identified_hz=identified, excitation_hz=excitation_hz,
        frame_hz=scenario.true_frame_hz(stand, t), stats=stats,
    )  # fmt: skip
