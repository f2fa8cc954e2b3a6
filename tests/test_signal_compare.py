"""Model-vs-experiment error functions against closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.signal import InsufficientSignalError, cycle_peaks
from pipeline.signal.compare import interval_errors, nrmse, phase_shift_s, shift_signal

FS = 2000.0


def test_interval_errors_of_scaled_simulation() -> None:
    t = np.arange(round(10 * FS)) / FS
    amp = 1.0 + 0.1 * t  # growing amplitude: intervals differ
    meas = amp * np.sin(2 * np.pi * 5 * t)
    sim = 1.02 * meas
    errs = interval_errors(cycle_peaks(meas, FS, 5), cycle_peaks(sim, FS, 5), FS, 5, 10.0, 5)
    assert [e.index for e in errs] == [1, 2, 3, 4, 5]
    assert [e.cycles for e in errs] == [10] * 5
    np.testing.assert_allclose([e.error_pct for e in errs], 2.0, rtol=1e-6)
    assert errs[0].measured < errs[-1].measured
    assert (errs[1].start_s, errs[1].end_s) == (2.0, 4.0)
    with pytest.raises(InsufficientSignalError, match="holds no whole cycle"):
        interval_errors(cycle_peaks(meas, FS, 5), cycle_peaks(sim, FS, 5), FS, 5, 10.0, 200)


@pytest.mark.parametrize("delay_s", [0.0, 0.0123, -0.031])
def test_phase_alignment_recovers_delay(delay_s: float) -> None:
    t = np.arange(round(4 * FS)) / FS
    f = 5.0
    measured = np.sin(2 * np.pi * f * t + 0.4)
    simulated = np.sin(2 * np.pi * f * (t - delay_s) + 0.4)  # the simulation lags by delay_s
    shift = phase_shift_s(measured, simulated, FS, f)
    assert shift == pytest.approx(delay_s, abs=1e-9)
    aligned = shift_signal(simulated, shift, FS)
    core = slice(200, -200)
    assert nrmse(aligned[core], measured[core]) < 1e-4
    assert nrmse(simulated[core], measured[core]) == pytest.approx(
        2 * abs(np.sin(np.pi * f * delay_s)), abs=1e-3
    )


def test_nrmse_closed_form_and_errors() -> None:
    x = np.sin(np.linspace(0, 20 * np.pi, 4001))
    assert nrmse(1.1 * x, x) == pytest.approx(0.1, rel=1e-9)
    assert np.isnan(nrmse(x, 0 * x))
    with pytest.raises(InsufficientSignalError, match="lengths differ"):
        nrmse(x[:-1], x)
