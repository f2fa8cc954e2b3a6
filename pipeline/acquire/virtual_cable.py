"""The virtual stand with a cable actuator and a retuning policy in the loop.

:func:`controlled_virtual_source` builds a virtual-stand run whose cable length is set by a
policy while the run records: the stand's frame and pendulum respond through the
variable-length model (:class:`~pipeline.adaptive.solver.ChunkSolver`: exact while the cable
stands, Magnus while it moves) to the length an :class:`~pipeline.adaptive.actuator.Actuator`
actually produces from the policy's commands, and the policy is stepped with each chunk the
stand delivers (:class:`~pipeline.acquire.length_output.ControlledSource`), exactly as on
hardware with :class:`~pipeline.acquire.length_output.DaqmxLengthOutput`. The produced length
is kept per sample (``length_m``), the trace a cable-length sensor would record.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from pipeline.acquire.length_output import ControlledSource
from pipeline.acquire.virtual import VirtualSource
from pipeline.adaptive.actuator import Actuator, CableState
from pipeline.adaptive.policies import Context, Policy
from pipeline.adaptive.solver import ChunkSolver
from pipeline.model import StandParameters
from pipeline.model.drift import FrameDrift
from pipeline.model.equations import accelerations

if TYPE_CHECKING:
    from pipeline.config import Campaign, Run


class CabledStructure:
    """The virtual stand's structure with a moving cable (the interface of ``_Structure``)."""

    def __init__(self, params: StandParameters, actuator: Actuator, length_m: float,
                 rate_hz: float, drift: FrameDrift | None = None) -> None:  # fmt: skip
        self.params = params
        self.cable = CableState(actuator, length_m)
        self.solver = ChunkSolver(params, drift, rate_hz)
        self.dt_s = 1.0 / rate_hz
        self.state = np.zeros(4)
        self.length_m: list[np.ndarray] = []
        self._last_table: float | None = None

    def cable_length_m(self, n: int) -> np.ndarray:
        """The produced cable length at the last chunk's ``n`` samples (the length sensor)."""
        return self.length_m[-1][-n:]

    def response(self, table: np.ndarray, first: int) -> tuple[np.ndarray, np.ndarray]:
        """Absolute frame and bob accelerations for the table samples from ``first``."""
        # the chunk joined to the previous one by its last sample, as the solver expects
        joined = table if self._last_table is None else np.concatenate([[self._last_table], table])
        motion = self.cable.advance(joined.size - 1, self.dt_s)
        t = (first - (joined.size - table.size) + np.arange(joined.size)) * self.dt_s
        out = self.solver.advance(t, joined, motion, self.state)
        self.state = out.states[:, -1]
        l, ld, ldd = motion.at_samples()  # noqa: E741 (l is the cable length)
        params = self.params
        if self.solver.drift is not None:  # the frame's k and c at the chunk's middle
            k, c = (float(v) for v in self.solver.drift.at(0.5 * (t[0] + t[-1])))
            params = params.replace(frame_stiffness_n_per_m=k, frame_damping_n_s_per_m=c)
        _, phidd = accelerations(params, tuple(out.states), (l, ld, ldd), 0.0, joined)
        _, phi, _, phid = out.states
        bob = out.frame_m_s2 + l * phidd + 2 * ld * phid + ldd * phi
        keep = slice(joined.size - table.size, None)
        self._last_table = float(table[-1])
        self.length_m.append(l[keep])
        return out.frame_m_s2[keep], bob[keep]


@dataclasses.dataclass
class VirtualCableOutput:
    """The policy's command to the virtual stand's actuator (the role of the NI output)."""

    structure: CabledStructure
    last_length_m: float | None = None

    def open(self, length_m: float) -> None:
        self.write(length_m)

    def write(self, length_m: float) -> None:
        self.structure.cable.command(length_m)
        self.last_length_m = length_m

    def hold(self) -> None:
        """Stop retuning: the cable goes on to the last commanded length and stays there."""


def controlled_virtual_source(
    campaign: Campaign,
    run: Run,
    policy: Policy,
    actuator: Actuator,
    *,
    realtime: bool = False,
    chunk: int | None = None,
    drift: FrameDrift | None = None,
) -> ControlledSource:
    """A virtual-stand run of ``run`` with ``policy`` retuning the cable through ``actuator``
    (from the run's ``length_m``, else from the policy's first command), on a frame
    whose stiffness and damping follow ``drift`` (None: constant, those of ``[stand]``)."""
    source = VirtualSource(campaign, run, realtime=realtime, chunk=chunk)
    params = StandParameters.from_stand(campaign.stand)
    context = Context(source.actual_rate_hz, params, actuator.min_length_m, actuator.max_length_m)
    start = run.length_m or policy.start(context).length_m  # else where the policy begins
    structure = CabledStructure(params, actuator, actuator.clip(start), source.actual_rate_hz,
                                drift)  # fmt: skip
    source._structure = structure  # the virtual stand's structure, now with a moving cable
    frame = next(i for i, c in enumerate(source.channels) if c.role == "frame")
    return ControlledSource(source, policy, VirtualCableOutput(structure), context, frame)
