"""Input validation shared by the signal functions."""

from __future__ import annotations

import numpy as np

from pipeline.arrays import FloatArray
from pipeline.errors import DataError


class InsufficientSignalError(DataError):
    """A signal too short or too sparse for the metric asked of it (the message says which, why)."""


def as_signal(x: object, name: str = "x", *, min_samples: int = 1) -> FloatArray:
    """Return ``x`` as a 1-D float64 array, checking shape, finiteness and length."""
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim != 1:
        raise DataError(f"{name}: expected a 1-D signal, got an array of shape {arr.shape}")
    if arr.size < min_samples:
        raise InsufficientSignalError(
            f"{name}: {arr.size} samples given, at least {min_samples} needed"
        )
    if not np.all(np.isfinite(arr)):
        bad = int(np.count_nonzero(~np.isfinite(arr)))
        raise DataError(
            f"{name}: {bad} samples are NaN or infinite; clean or trim the signal first"
        )
    return arr


def check_positive(value: float, name: str) -> float:
    """Return ``value`` as float if it is finite and > 0, else raise ``ValueError`` naming it."""
    v = float(value)
    if not np.isfinite(v) or v <= 0:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return v


def samples_per_cycle(sample_rate_hz: float, frequency_hz: float, metric: str) -> float:
    """Samples in one period; raise when the sampling is too sparse to resolve a cycle's peak."""
    fs = check_positive(sample_rate_hz, "sample_rate_hz")
    f = check_positive(frequency_hz, "frequency_hz")
    spc = fs / f
    if spc < 8.0:
        raise InsufficientSignalError(
            f"{metric}: {spc:.1f} samples per cycle at {f:g} Hz and {fs:g} Hz sampling; at least 8 "
            "are needed to resolve a cycle's peak (sample faster)"
        )
    return spc
