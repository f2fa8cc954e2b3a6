"""The result of a simulation: time histories of states and accelerations, plus metadata."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from pipeline.arrays import FloatArray


@dataclasses.dataclass(frozen=True, eq=False)
class SimResult:
    """Time histories of one simulation, all arrays of shape (N,), SI units.

    Attributes
    ----------
    time_s : time, s.
    x_m, xd_m_s : trolley displacement and velocity; relative to the table for base
        excitation, absolute for force excitation.
    phi_rad, phid_rad_s : pendulum angle from the downward vertical and its rate (0 when the
        pendulum is locked or absent).
    frame_accel_m_s2 : absolute horizontal frame acceleration (what the frame accelerometer reads).
    pendulum_accel_m_s2 : absolute horizontal acceleration of the pendulum bob (equal to the
        frame's for a locked pendulum, NaN for an absent one).
    length_m : cable length l(t) (NaN for a locked or absent pendulum).
    table_accel_m_s2 : table acceleration (0 for force excitation).
    force_n : force on the trolley (0 for base excitation).
    metadata : parameters, equations, solver, tolerance, excitation, pendulum mode.
    """

    time_s: FloatArray
    x_m: FloatArray
    phi_rad: FloatArray
    xd_m_s: FloatArray
    phid_rad_s: FloatArray
    frame_accel_m_s2: FloatArray
    pendulum_accel_m_s2: FloatArray
    length_m: FloatArray
    table_accel_m_s2: FloatArray
    force_n: FloatArray
    metadata: dict[str, Any]

    @property
    def state(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """(x, phi, x', phi') as a tuple of arrays."""
        return self.x_m, self.phi_rad, self.xd_m_s, self.phid_rad_s

    def final_state(self) -> FloatArray:
        """[x, phi, x', phi'] at the last sample (to continue a simulation)."""
        return np.array([a[-1] for a in self.state])

    def to_frame(self) -> Any:
        """The arrays as a pandas DataFrame (imported lazily)."""
        import pandas as pd

        names = [f.name for f in dataclasses.fields(self) if f.name != "metadata"]
        return pd.DataFrame({name: getattr(self, name) for name in names})
