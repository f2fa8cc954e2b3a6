"""The variable-length linear model advanced one chunk at a time, cheaply.

Over a chunk the actuator's :class:`~pipeline.adaptive.actuator.Motion` says where the cable
moves. Where it stands still the model is time-invariant and the exact discretisation applies
(first-order hold on the table samples, :func:`pipeline.model.solve_lti.propagate_sampled`);
only where it moves does the fourth-order Magnus integrator run, sample by sample, on the exact
piecewise-quadratic length with its consistent l' and l'' (:mod:`pipeline.model.solve_magnus`).
Both carry the same state [x, phi, x', phi'] across the joins, which are exact.

The frame's stiffness and damping of a drifting structure are held over pieces of the chunk at
their mid-piece values (the exponential midpoint rule, second order); a chunk is cut into as
many pieces as keep the relative change of k and c within a piece below ``COEFFICIENT_TOL``.
For a drift of -20 % over 100 s at 0.1 s chunks that is one piece per chunk; for -20 % over
8 s the frame acceleration agrees with the exact k(t) solution (Magnus with k at the Gauss
points) to 5e-4 of its amplitude (tests/test_adaptive.py).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from typing import Any

import numpy as np

from pipeline.adaptive.actuator import Motion
from pipeline.model import Sampled, StandParameters
from pipeline.model.drift import FrameDrift
from pipeline.model.equations import accelerations
from pipeline.model.schedules import LengthSchedule
from pipeline.model.solve_lti import propagate_sampled, state_space
from pipeline.model.solve_magnus import propagate_magnus

COEFFICIENT_TOL = 1e-3


@dataclasses.dataclass(frozen=True)
class QuadraticMotion(LengthSchedule):
    """The actuator's motion as a length schedule on local time (0 at the first sample)."""

    motion: Motion

    def __call__(self, t_s: Any) -> tuple[Any, Any, Any]:
        m = self.motion
        t = np.asarray(t_s, dtype=float)
        j = np.clip(np.floor(t / m.step_s).astype(np.int64), 0, m.rate_m_s.size - 1)
        tau = t - j * m.step_s
        a, v = m.accel_m_s2[j], m.rate_m_s[j]
        return m.length_m[j] + v * tau + 0.5 * a * tau**2, v + a * tau, a

    def describe(self) -> dict[str, Any]:
        return {"schedule": "actuator motion (piecewise quadratic)"}


@dataclasses.dataclass
class ChunkOutput:
    """States (4, n) and absolute frame acceleration (n,) at a chunk's samples."""

    states: np.ndarray
    frame_m_s2: np.ndarray


def _runs(flags: np.ndarray) -> list[tuple[int, int, bool]]:
    """(start, end, flag) of the maximal runs of equal flags (end exclusive)."""
    if flags.size == 0:
        return []
    edges = np.flatnonzero(np.diff(flags.astype(np.int8))) + 1
    starts = np.concatenate([[0], edges])
    ends = np.concatenate([edges, [flags.size]])
    return [(int(a), int(b), bool(flags[a])) for a, b in zip(starts, ends, strict=True)]


class ChunkSolver:
    """Advances the base-excited linear model over successive chunks (see the module doc)."""

    def __init__(self, params: StandParameters, drift: FrameDrift | None, sample_rate_hz: float):
        self.params, self.drift = params, drift
        self.step_s = 1.0 / sample_rate_hz
        self.fs = float(sample_rate_hz)
        self.stats = {"exact_samples": 0, "magnus_samples": 0, "pieces": 0}

    def _pieces(self, t_s: np.ndarray) -> list[tuple[int, int, StandParameters]]:
        """Index ranges (sample intervals) with the frame coefficients held over each."""
        n = t_s.size - 1
        if self.drift is None or self.drift.is_constant:
            return [(0, n, self.params)]
        k, c = self.drift.at(np.array([t_s[0], t_s[-1]]))  # the schedules are monotone
        change = max(
            float(np.ptp(k)) / float(np.min(k)),
            float(np.ptp(c)) / max(float(np.max(c)), 1e-300),
        )
        count = min(n, max(1, math.ceil(change / COEFFICIENT_TOL)))
        bounds = np.linspace(0, n, count + 1).round().astype(int)
        out = []
        for lo, hi in itertools.pairwise(bounds):
            if hi <= lo:
                continue
            mid = 0.5 * (t_s[lo] + t_s[hi])
            k_mid, c_mid = (float(v) for v in self.drift.at(mid))
            params = self.params.replace(
                frame_stiffness_n_per_m=k_mid, frame_damping_n_s_per_m=c_mid
            )
            out.append((int(lo), int(hi), params))
        return out

    def advance(
        self, t_s: np.ndarray, table_m_s2: np.ndarray, motion: Motion, state: np.ndarray
    ) -> ChunkOutput:
        """The chunk from ``state`` at its first sample; ``motion`` over its intervals."""
        n = t_s.size
        states = np.empty((4, n))
        states[:, 0] = state
        xdd = np.empty(n)
        l, ld, ldd = motion.at_samples()  # noqa: E741 (l is the cable length)
        moving = motion.moving
        for lo, hi, params in self._pieces(t_s):
            self.stats["pieces"] += 1
            for a, b, moves in _runs(moving[lo:hi]):
                p, q = lo + a, lo + b  # intervals p..q-1, samples p..q
                u = table_m_s2[p : q + 1]
                if moves:
                    local = Motion(self.step_s, l[p : q + 1], motion.rate_m_s[p:q],
                                   motion.accel_m_s2[p:q])  # fmt: skip
                    grid = np.arange(q - p + 1, dtype=np.float64) * self.step_s
                    out = propagate_magnus(
                        params, grid, schedule=QuadraticMotion(local),
                        excitation=Sampled(u, self.fs), kind="base", equations="correct",
                        initial_state=states[:, p],
                    )  # fmt: skip
                    states[:, p : q + 1] = out
                    self.stats["magnus_samples"] += q - p
                else:
                    am, bm = state_space(params, float(l[p]), kind="base")
                    if q - p == 1:
                        u = np.array([u[0], u[1]])
                    out, _ = propagate_sampled(am, bm, u, self.step_s, initial_state=states[:, p])
                    states[:, p : q + 1] = out
                    self.stats["exact_samples"] += q - p
                rows = slice(p, q + 1)
                length = (l[rows], ld[rows], ldd[rows])
                xdd[rows], _ = accelerations(params, tuple(states[:, rows]), length, 0.0, u)
        return ChunkOutput(states, xdd + table_m_s2)
