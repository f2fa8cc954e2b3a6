"""The APTMD model: frame (trolley) plus pendulum on a cable of prescribed length.

Pure functions and dataclasses, usable from a notebook. See ``shared/design/physics.md`` for the
derivation; the paper's printed equations are available as ``equations="paper"``.

>>> from pipeline.model import StandParameters, simulate_base
>>> stand = StandParameters(0.7, 0.1, 690.8723, 1.759292, 3.543558e-4)
>>> round(stand.frame_frequency_hz, 3)
5.0
"""

from pipeline.model.excitation import Sampled, Sine
from pipeline.model.parameters import StandParameters
from pipeline.model.result import SimResult
from pipeline.model.schedules import (
    ConstantLength,
    FunctionLength,
    LengthSchedule,
    RampLength,
    SmoothLength,
    StepLength,
)
from pipeline.model.simulate import simulate, simulate_base

__all__ = [
    "ConstantLength",
    "FunctionLength",
    "LengthSchedule",
    "RampLength",
    "Sampled",
    "SimResult",
    "Sine",
    "SmoothLength",
    "StandParameters",
    "StepLength",
    "simulate",
    "simulate_base",
]
