"""The APTMD model: frame (trolley) plus pendulum on a cable of prescribed length.

Pure functions and dataclasses, usable from a notebook; SI units throughout, in the names.
``docs/model.md`` gives the equations: the correct ones (the paper misses the
``m_p l' sin(phi) x'`` term of the kinetic energy), with the table load of base excitation in
both equations. The paper's printed linearised equations are ``equations="paper"``.

- :class:`StandParameters` (the campaign's ``[stand]`` keys), length schedules
  (:class:`ConstantLength`, :class:`StepLength`, :class:`RampLength`, :class:`SmoothLength`,
  :class:`FunctionLength`), frame drift schedules k(t), c(t) (:class:`RampCoefficient`,
  :class:`StepCoefficient`) and excitations (:class:`Sine`, :class:`Sampled`; the adaptive
  scenarios of :mod:`pipeline.model.scenarios`);
- :func:`simulate_base` (constant length, sampled table signal: exact, fast),
  :func:`simulate` (everything, solver chosen automatically), :func:`simulate_activation`;
- :func:`frequency_response`, :func:`transmissibility`, :func:`natural_frequencies`;
- design: :func:`tuned_length_m`, :func:`den_hartog_length_m`, :func:`pure_absorber_length_m`,
  :func:`optimal_pendulum_damping_n_m_s`, :func:`mistuning_table`.

>>> import numpy as np
>>> from pipeline.model import Sine, StandParameters, simulate, transmissibility
>>> stand = StandParameters(0.7, 0.1, 690.8723, 1.759292, 3.543558e-4)
>>> round(stand.frame_frequency_hz, 3)
5.0
>>> t = np.arange(0, 30, 1 / 1280)
>>> run = simulate(stand, t, excitation=Sine(0.383, 5.0), length=0.02)  # base excitation
>>> steady = np.abs(run.frame_accel_m_s2[t > 20]).max()
>>> bool(abs(steady / (0.383 * abs(transmissibility(stand, 0.02, 5.0)[0])) - 1) < 1e-3)
True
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
from pipeline.model.drift import (
    CoefficientSchedule,
    ConstantCoefficient,
    FrameDrift,
    RampCoefficient,
    StepCoefficient,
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
    "CoefficientSchedule",
    "ConstantCoefficient",
    "ConstantLength",
    "FrameDrift",
    "FrequencyResponse",
    "FunctionLength",
    "LengthSchedule",
    "Modes",
    "RampCoefficient",
    "RampLength",
    "Sampled",
    "SimResult",
    "Sine",
    "SmoothLength",
    "StandParameters",
    "StepCoefficient",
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
