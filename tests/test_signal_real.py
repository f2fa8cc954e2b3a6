"""Metrics on real recordings from ../shared/real-data (skipped when the folder is absent)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipeline import signal as S
from pipeline.formats import read_recording

G = 9.80665


def _uniform(t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, float]:
    """Resample an irregular record at its median step (what the process stage does)."""
    step = float(np.median(np.diff(t)))
    grid = t[0] + np.arange(int((t[-1] - t[0]) / step) + 1) * step
    return np.interp(grid, t, x), 1.0 / step


def _channels(path: Path) -> dict:
    return {ch.name: ch for ch in read_recording(path).channels}


def test_tuned_mass_damper_pair_free_decays(real_data: Path) -> None:
    """The same model building, free decay with and without its TMD (phone sensor, ~19 Hz)."""
    out = {}
    for name in ("with", "without"):
        ch = read_recording(real_data / f"csv/iitgn_tmd_model_{name}_tmd.csv").channels[0]
        x, fs = _uniform(ch.time_s, ch.data)
        x, _ = S.remove_dc(x)
        out[name] = (S.peak(x), S.rms(x), S.interpolated_peak_hz(x, fs, min_hz=0.3), x, fs)
    assert out["with"][0] < 0.8 * out["without"][0]  # the TMD lowers the peak
    assert out["with"][1] < out["without"][1]
    assert out["with"][2] == pytest.approx(out["without"][2], abs=0.2)  # same structure, ~3.1 Hz
    assert 2.9 < out["without"][2] < 3.3
    x, fs = out["with"][3], out["with"][4]
    # 6 samples per cycle: the peak envelope cannot resolve a cycle, and says so
    with pytest.raises(S.InsufficientSignalError, match=r"6\.\d samples per cycle at 3\.1"):
        S.free_decay_settling_time_s(x, fs, 0.05)


def test_shock_transient(real_data: Path) -> None:
    ch = _channels(real_data / "lvm/artslab_ds7_shaker_amp8_shock1_vib0.0.lvm")
    base = ch["accelerometer_base"]
    fs = base.sample_rate_hz
    assert fs == pytest.approx(1652.89, abs=0.01)
    x = base.data - np.median(base.data[:1000])  # offset from the quiet start
    shock_s = int(np.argmax(np.abs(x))) / fs
    assert 4.0 < shock_s < 4.1
    assert S.crest_factor(x) > 10  # impulsive
    cleaned = S.hampel(base.data, 7).cleaned - np.median(base.data[:1000])
    assert S.peak(cleaned) == pytest.approx(S.peak(x), rel=0.05)  # the shock is kept
    ts = S.free_decay_settling_time_s(cleaned, fs, 0.05, start_s=shock_s)
    assert 0.05 < ts < 1.0
    board = ch["accelerometer_board"].data
    with pytest.raises(S.InsufficientSignalError, match="samples per cycle at 58"):
        S.free_decay_settling_time_s(board - board.mean(), fs, 0.05, start_s=shock_s)


def test_shaker_sine_frequency_and_transmissibility(real_data: Path) -> None:
    ch = _channels(real_data / "lvm/artslab_ds7_shaker_amp8_shock0_vib0.5.lvm")
    fs = ch["accelerometer_base"].sample_rate_hz
    f_cmd = S.excitation_frequency_hz(ch["excitation_vibration"].data, fs)
    f_base = S.excitation_frequency_hz(ch["accelerometer_base"].data, fs)
    assert f_cmd == pytest.approx(5.0, abs=0.02)
    assert f_base == pytest.approx(f_cmd, abs=2e-3)
    tr = S.transmissibility(
        ch["accelerometer_board"].data, ch["accelerometer_base"].data, fs, f_base
    )
    assert abs(tr) == pytest.approx(1.0, abs=0.1)  # the board moves with the base at 5 Hz
    assert abs(np.degrees(np.angle(tr))) < 5
    board, _ = S.remove_dc(ch["accelerometer_board"].data)
    amp = S.steady_amplitude(board, fs, f_base)
    fit = S.sine_fit(board, fs, f_base).amplitude
    # per-cycle peaks carry the board's high-frequency content on top of the 5 Hz sine
    assert fit < amp < 2 * fit


def test_dc_coupled_sensor_gravity_offset(real_data: Path) -> None:
    with read_recording(real_data / "tdms/owi_scb_acc_250Hz_plus_ambient_20220604.tdms") as rec:
        x_axis = rec.channels[0]
        assert x_axis.unit == "g"
        accel = np.asarray(x_axis.data) * G
    y, offset = S.remove_dc(accel)
    assert offset == pytest.approx(0.97 * G, abs=0.1)  # gravity on a tilted axis
    assert S.rms(y) < 1e-2 < S.rms(accel)


def test_clipping_flags_rails_not_sensors(real_data: Path) -> None:
    shock = _channels(real_data / "lvm/artslab_ds7_shaker_amp8_shock1_vib0.5.lvm")
    pulse = S.detect_clipping(shock["excitation_shock"].data)
    assert pulse.clipped and pulse.samples > 6000  # a rectangular command sits on its rails
    files = [
        "lvm/artslab_ds7_shaker_amp8_shock1_vib0.5.lvm",
        "lvm/artslab_ds4_beam_NI9234_test3_ds32.lvm",
        "lvm/ladisk_long_single_header_multi_ch.lvm",
        "tdms/owi_offshore_wt_acc_30Hz_20200409_220000.tdms",
    ]
    for name in files:
        with read_recording(real_data / name) as rec:
            for ch in rec.channels:
                if "acc" in ch.name.lower() or ch.name.startswith("m_"):
                    assert not S.detect_clipping(np.asarray(ch.data)).clipped, (name, ch.name)
