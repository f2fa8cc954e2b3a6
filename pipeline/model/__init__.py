"""The APTMD model: frame (trolley) plus pendulum on a cable of prescribed length.

Pure functions and dataclasses, usable from a notebook. See ``shared/design/physics.md`` for the
derivation; the paper's printed equations are available as ``equations="paper"``.

>>> from pipeline.model import StandParameters, simulate_base
>>> stand = StandParameters(0.7, 0.1, 690.8723, 1.759292, 3.543558e-4)
>>> round(stand.frame_frequency_hz, 3)
5.0
"""

from pipeline.model.activation import simulate_activation
from pipeline.model.design import (
    den_hartog_fixed_frequencies_hz,
    den_hartog_length_m,
    mistuning_table,
    optimal_damping_ratio,
    optimal_pendulum_damping_n_m_s,
    pure_absorber_length_m,
    tuned_length_m,
)
from pipeline.model.excitation import Sampled, Sine
from pipeline.model.frequency import (
    FrequencyResponse,
    Modes,
    frequency_response,
    natural_frequencies,
    transmissibility,
)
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
    "FrequencyResponse",
    "FunctionLength",
    "LengthSchedule",
    "Modes",
    "RampLength",
    "Sampled",
    "SimResult",
    "Sine",
    "SmoothLength",
    "StandParameters",
    "StepLength",
    "den_hartog_fixed_frequencies_hz",
    "den_hartog_length_m",
    "frequency_response",
    "mistuning_table",
    "natural_frequencies",
    "optimal_damping_ratio",
    "optimal_pendulum_damping_n_m_s",
    "pure_absorber_length_m",
    "simulate",
    "simulate_activation",
    "simulate_base",
    "transmissibility",
    "tuned_length_m",
]
