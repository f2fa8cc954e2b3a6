"""Activation: the damper inactive until an activation time, then released at its length.

This is the paper's activation-time study (its Fig. 3 and 4): before the activation time t0
the frame runs with the damper inactive, and at t0 the pendulum is released at the study length
and acts from then on. Inactive means, by default, ``before="absent"``: no pendulum mass, the
paper's reference case (its t0 = 90 s curve is "a system without an absorber", resonant at the
excitation). ``before="locked"`` keeps the mass riding rigidly with the frame instead.

At the release the frame's position and velocity are continuous and the pendulum starts
hanging straight down with no rate relative to the frame (phi = phi' = 0): it was carried by
the frame. Both stretches are linear and time-invariant, so each is solved exactly (closed form
for a sine, exact discretisation for a sampled table signal); the join is exact too. For a
sampled input the activation happens at the first sample at or after the activation time.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from pipeline.arrays import FloatArray
from pipeline.errors import ConfigError
from pipeline.model.excitation import Sampled, Sine
from pipeline.model.parameters import StandParameters, check_length
from pipeline.model.paths import join_results
from pipeline.model.result import SimResult
from pipeline.model.simulate import simulate

BEFORE_MODES = ("absent", "locked")


def simulate_activation(
    params: StandParameters,
    t_s: ArrayLike,
    *,
    excitation: Sine | Sampled,
    length_m: float,
    activation_s: float,
    before: str = "absent",
    kind: str = "base",
    initial_state: FloatArray | None = None,
) -> SimResult:
    """Simulate with the damper inactive until ``activation_s``, then free at ``length_m``.

    Parameters
    ----------
    params : StandParameters
    t_s : ndarray, shape (N,)
        Output times, s (uniform for a sampled excitation).
    excitation : Sine or Sampled
        Table acceleration (m/s^2) or force (N), see ``kind``.
    length_m : float
        Cable length after the activation, m.
    activation_s : float
        Activation (release) time, s; at or before ``t_s[0]`` the damper acts throughout, at or
        after ``t_s[-1]`` it never acts.
    before : {"absent", "locked"}
        The inactive damper: no pendulum mass, or the mass locked to the frame.
    kind : {"base", "force"}
    initial_state : array_like, shape (4,), optional
        [x, phi, x', phi'] at ``t_s[0]`` (zero by default), to continue an earlier stretch;
        phi and phi' must be 0 while the damper is inactive.

    Returns
    -------
    SimResult
        ``metadata["activation"]`` records the time used and the mode before it.
    """
    length_m = check_length(length_m)
    if before not in BEFORE_MODES:
        raise ConfigError(f"before = {before!r}; expected 'absent' or 'locked'")
    t_s = np.asarray(t_s, dtype=float)
    t0 = float(activation_s)
    if isinstance(excitation, Sampled) and t_s[0] < t0 < t_s[-1]:
        t0 = float(t_s[int(np.searchsorted(t_s, t0 - 1e-9 * (t_s[1] - t_s[0])))])

    def part(grid: FloatArray, state: FloatArray | None, **mode: Any) -> SimResult:
        return simulate(params, grid, excitation=excitation, kind=kind, initial_state=state, **mode)

    if t0 <= t_s[0]:
        result = part(t_s, initial_state, length=length_m)
    elif t0 >= t_s[-1]:
        result = part(t_s, initial_state, pendulum=before)
    else:
        split = int(np.searchsorted(t_s, t0, side="left"))
        on_grid = t_s[split] == t0
        first_grid = t_s[: split + 1] if on_grid else np.append(t_s[:split], t0)
        first = part(first_grid, initial_state, pendulum=before)
        x, _, xd, _ = first.final_state()
        second_grid = t_s[split:] if on_grid else np.insert(t_s[split:], 0, t0)
        released = np.array([x, 0.0, xd, 0.0])  # released: hanging straight down
        second = part(second_grid, released, length=length_m)
        result = join_results([first, second], drop_shared=not on_grid)
        result.metadata["solver"] = second.metadata["solver"]
    result.metadata["activation"] = {"activation_s": t0, "before": before, "length_m": length_m}
    return result
