"""A recorded run with a retuning policy in its loop (a ``[[runs]]`` entry with ``policy``).

:func:`controlled_source` turns the run's keys into the same objects an adaptive study steps
(:mod:`pipeline.adaptive.policies`) and puts them in the acquisition loop:

- on the virtual stand, :func:`~pipeline.acquire.virtual_cable.controlled_virtual_source`: the
  simulated cable follows the policy's commands through the actuator of
  ``[acquisition.actuator]`` (its mechanical limits; the study's defaults without one), on a
  frame that drifts as the run's ``drift`` keys say (none by default: the stand of
  ``[stand]``), driven by the crank at the run's ``excitation_hz``;
- on NI hardware, the task of :class:`~pipeline.acquire.daqmx.DaqmxSource` wrapped in a
  :class:`~pipeline.acquire.length_output.ControlledSource` that writes each command to the
  analog output of ``[acquisition.actuator]`` (:class:`DaqmxLengthOutput`); the real structure
  drifts by itself, so no drift keys apply.

The controller sees the recorded frame channel (with the sensor's noise and gross errors), as
a controller on the stand does; its model of the stand is ``[stand]``. The run's length channel
records the cable length (the produced one on the virtual stand; the sensor's on hardware).
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

from pipeline.acquire.daqmx import DaqmxSource
from pipeline.acquire.length_output import (
    ActuatorOutputSettings,
    ControlledSource,
    DaqmxLengthOutput,
)
from pipeline.acquire.virtual_cable import controlled_virtual_source
from pipeline.adaptive.actuator import Actuator
from pipeline.adaptive.policies import Context, FixedLength, PeakPicking, Policy, ZeroCrossing
from pipeline.adaptive.scenario import run_drift
from pipeline.config_stand import StandActuator, run_setting
from pipeline.model import StandParameters, tuned_length_m
from pipeline.model.drift import FrameDrift

if TYPE_CHECKING:
    from pipeline.acquire.length_output import ControlledSource
    from pipeline.config import Campaign, Run


def stand_actuator(campaign: Campaign) -> StandActuator:
    """``[acquisition.actuator]``, or its defaults (those of ``[studies.actuator]``)."""
    return campaign.acquisition.actuator or StandActuator()


def actuator_model(settings: StandActuator) -> Actuator:
    """The cable actuator's dynamics from its settings."""
    return Actuator(
        min_length_m=settings.min_length_m, max_length_m=settings.max_length_m,
        max_rate_m_s=settings.max_rate_m_per_s, max_accel_m_s2=settings.max_accel_m_per_s2,
        dead_band_m=settings.dead_band_m, lag_s=settings.lag_s,
    )  # fmt: skip


def run_policy(campaign: Campaign, run: Run) -> Policy:
    """The policy a run names, with its update interval, window and band."""
    if run.policy == "nominal":
        stand = StandParameters.from_stand(campaign.stand)
        return FixedLength(tuned_length_m(stand), name="nominal")
    common = {
        "update_s": run_setting(run, "update_s"),
        "window_s": run_setting(run, "window_s"),
        "low_hz": run_setting(run, "identify_low_hz"),
        "high_hz": run_setting(run, "identify_high_hz"),
    }
    return PeakPicking(**common) if run.policy == "peak-picking" else ZeroCrossing(**common)


def output_settings(settings: StandActuator) -> Any:
    """The :class:`~pipeline.acquire.length_output.ActuatorOutputSettings` of the actuator's
    analog output."""
    assert settings.physical_channel is not None and settings.volts_per_m is not None
    return ActuatorOutputSettings(
        settings.physical_channel, settings.volts_per_m, settings.offset_v,
        settings.min_length_m, settings.max_length_m, settings.min_v, settings.max_v,
    )  # fmt: skip


def controlled_source(
    campaign: Campaign, run: Run, backend: str, *, realtime: bool = False
) -> ControlledSource:
    """The run's source with its policy in the loop (see the module docstring)."""
    settings = stand_actuator(campaign)
    actuator = actuator_model(settings)
    policy = run_policy(campaign, run)
    if backend == "virtual":
        drift = run_drift(StandParameters.from_stand(campaign.stand), run)
        source = controlled_virtual_source(
            campaign, run, policy, actuator, realtime=realtime, drift=drift
        )
        source.info = {"actuator": actuator.describe(), "drift": _describe(drift)}
        return source
    output = DaqmxLengthOutput(output_settings(settings))
    daq = DaqmxSource(campaign, run)
    stand = StandParameters.from_stand(campaign.stand)
    frame = next(i for i, c in enumerate(daq.channels) if c.role == "frame")
    context = Context(daq.actual_rate_hz, stand, settings.min_length_m, settings.max_length_m)
    info = {"actuator": {**actuator.describe(), "output": dataclasses.asdict(settings)}}
    return ControlledSource(daq, policy, output, context, frame, info=info)


def _describe(drift: FrameDrift | None) -> dict[str, Any] | None:
    if drift is None:
        return None
    return drift.describe()
