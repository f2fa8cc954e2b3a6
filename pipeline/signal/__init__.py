"""Pure signal processing for aptmd: arrays in, arrays or numbers out, no I/O.

- :mod:`pipeline.signal.outliers`: Hampel-type gross-error removal, whole or streamed.
- :mod:`pipeline.signal.cleaning`: the cleaning specification of a channel (window, limit,
  whether the filter applies, DC rule), shared by every stage.
- :mod:`pipeline.signal.free_decay`: natural frequency, damping ratios and settling time of a
  free decay.
- :mod:`pipeline.signal.metrics`: peak, RMS, crest factor, per-cycle peaks, envelopes, clipping.
- :mod:`pipeline.signal.settling`: transient (settling) times of forced and free responses.
- :mod:`pipeline.signal.spectra`: spectra, excitation frequency, sine fits, transmissibility.
"""

from pipeline.signal._checks import InsufficientSignalError
from pipeline.signal.metrics import (
    Clipping,
    crest_factor,
    cycle_peaks,
    detect_clipping,
    detrend_linear,
    envelope,
    hilbert_envelope,
    peak,
    peak_to_peak,
    remove_dc,
    rms,
    steady_amplitude,
)
from pipeline.signal.outliers import (
    HampelResult,
    HampelStream,
    hampel,
    noise_flag_rate,
    window_samples,
)
from pipeline.signal.settling import (
    forced_settling_time_s,
    free_decay_settling_time_s,
    settling_time_s,
)
from pipeline.signal.spectra import (
    SineFit,
    WelchStream,
    amplitude_spectrum,
    excitation_frequency_hz,
    interpolated_peak_hz,
    sine_fit,
    spectral_peaks,
    transmissibility,
    welch_psd,
)

__all__ = [
    "Clipping",
    "HampelResult",
    "HampelStream",
    "InsufficientSignalError",
    "SineFit",
    "WelchStream",
    "amplitude_spectrum",
    "crest_factor",
    "cycle_peaks",
    "detect_clipping",
    "detrend_linear",
    "envelope",
    "excitation_frequency_hz",
    "forced_settling_time_s",
    "free_decay_settling_time_s",
    "hampel",
    "hilbert_envelope",
    "interpolated_peak_hz",
    "noise_flag_rate",
    "peak",
    "peak_to_peak",
    "remove_dc",
    "rms",
    "settling_time_s",
    "sine_fit",
    "spectral_peaks",
    "steady_amplitude",
    "transmissibility",
    "welch_psd",
    "window_samples",
]
