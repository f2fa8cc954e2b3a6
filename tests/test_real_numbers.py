"""The numbers aptmd gives on real recordings (../shared/real-data), each checked against an
independent computation written here with numpy/scipy, on the recorded samples.

Each recording is ingested and processed as a user would, with default settings (no
[processing] table): campaigns/iitgn-free-decay.toml as shipped, and campaigns written here
for the shaker, hammer-impact and offshore-tower recordings. The tolerances come from the
methods compared (stated at each check), not from the values seen. Skipped when the folder is
absent.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from conftest import REAL_DATA, write_campaign
from scipy import optimize, signal

from pipeline.config import load_campaign
from pipeline.layout import Layout

REPO = Path(__file__).resolve().parents[1]
SHAKER = """\
[campaign]
id = "shaker"
title = "Shaker, 5 Hz sine with and without shock"

[[runs]]
id = "vib"
excitation_hz = 5.0
source = "{data}/lvm/artslab_ds7_shaker_amp8_shock0_vib0.5.lvm"
columns = {{ table = "accelerometer_base", frame = "accelerometer_board" }}
units = {{ table = "g", frame = "g" }}

[[runs]]
id = "vibshock"
excitation_hz = 5.0
reference = "vib"
source = "{data}/lvm/artslab_ds7_shaker_amp8_shock1_vib0.5.lvm"
columns = {{ table = "accelerometer_base", frame = "accelerometer_board" }}
units = {{ table = "g", frame = "g" }}
"""
HAMMER = """\
[campaign]
id = "hammer"

[[runs]]
id = "impact"
source = "{data}/lvm/ladisk_long_single_header_multi_ch.lvm"
columns = {{ frame = "m_1", response2 = "m_2" }}
"""
TOWER = """\
[campaign]
id = "tower"

[[runs]]
id = "ambient"
source = "{data}/tdms/owi_offshore_wt_acc_30Hz_20200409_220000.tdms"
columns = {{ frame = "TW_ACC_LAT69_031deg_X", tp_x = "TP_ACC_LAT19_315deg_X", \
tw27_x = "TW_ACC_LAT27_031deg_X", tw41_y = "TW_ACC_LAT41_031deg_Y" }}
"""


def _processed(root: Path, name: str, text: str) -> tuple[Layout, pd.DataFrame]:
    from pipeline.stages.ingest import ingest_campaign
    from pipeline.stages.process import process_campaign

    campaign = load_campaign(write_campaign(root, text, name))
    layout = Layout(root)
    ingest_campaign(campaign, layout)
    result = process_campaign(campaign, layout)
    return layout, result.metrics.set_index(["run", "channel"])


def _raw(layout: Layout, cid: str, run: str) -> dict[str, np.ndarray]:
    table = pq.read_table(layout.raw_run(cid, run))
    return {name: table.column(name).to_numpy() for name in table.column_names}


@pytest.fixture(scope="module")
def data() -> Path:
    if not REAL_DATA.is_dir():
        pytest.skip(f"real recordings not present at {REAL_DATA}")
    return REAL_DATA


@pytest.fixture(scope="module")
def iitgn(data: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple:
    text = (REPO / "campaigns" / "iitgn-free-decay.toml").read_text()
    text = text.replace("../../shared/real-data", data.resolve().as_posix())
    root = tmp_path_factory.mktemp("iitgn")
    return _processed(root, "iitgn-free-decay", text)


@pytest.fixture(scope="module")
def shaker(data: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple:
    return _processed(tmp_path_factory.mktemp("shaker"), "shaker", SHAKER.format(data=data))


@pytest.fixture(scope="module")
def hammer(data: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple:
    return _processed(tmp_path_factory.mktemp("hammer"), "hammer", HAMMER.format(data=data))


@pytest.fixture(scope="module")
def tower(data: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple:
    return _processed(tmp_path_factory.mktemp("tower"), "tower", TOWER.format(data=data))


def _damped_sine_fit(t: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
    """(f_n Hz, zeta, zeta std) of ``A exp(-s t) cos(w t + p) + c`` fitted to every sample by
    scipy's curve_fit (Levenberg-Marquardt on all five parameters), started from the
    Lomb-Scargle peak of the irregular samples."""
    f = np.linspace(0.5, 0.45 / np.median(np.diff(t)), 20000)
    fd0 = f[np.argmax(signal.lombscargle(t, y - y.mean(), 2 * np.pi * f))]

    def model(tau: np.ndarray, a: float, s: float, w: float, p: float, c: float) -> np.ndarray:
        return a * np.exp(-s * tau) * np.cos(w * tau + p) + c

    p0 = [y[0], 0.5, 2 * np.pi * fd0, 0.0, 0.0]
    popt, pcov = optimize.curve_fit(model, t, y, p0=p0)
    s, w = popt[1], popt[2]
    wn = float(np.hypot(s, w))
    return wn / (2 * np.pi), s / wn, float(np.sqrt(pcov[1, 1])) / wn


@pytest.mark.parametrize("run", ["without", "with"])
def test_free_decay_numbers_of_the_tmd_model_building(iitgn: tuple, run: str) -> None:
    layout, metrics = iitgn
    row = metrics.loc[(run, "frame")]
    raw = _raw(layout, "iitgn-free-decay", run)
    t, x = raw["time_s"], raw["frame"]
    assert row.response_kind == "free_decay"
    # peak: max |x| of the recorded samples; the channel keeps its mean (0.1 % of the peak,
    # under the DC rule's 0.5 AC RMS), so max |x - mean| may differ by at most |mean|
    y = x - x.mean()
    assert row.dc_offset_m_s2 == 0.0
    assert row.peak_m_s2 == pytest.approx(np.abs(x).max(), rel=1e-12)
    assert abs(row.peak_m_s2 - np.abs(y).max()) <= abs(x.mean()) + 1e-12
    # natural frequency and damping: an independent least-squares fit of the same model (all
    # five parameters at once, another optimiser, the whole record after the largest
    # excursion) must agree within twice the stated standard deviations
    i0 = int(np.argmax(np.abs(y)))
    fn, zeta, zeta_std = _damped_sine_fit(t[i0:] - t[i0], y[i0:])
    assert abs(row.natural_frequency_hz - fn) <= 2 * row.natural_frequency_hz_std
    assert abs(row.damping_ratio_envelope - zeta) <= 2 * np.hypot(
        row.damping_ratio_envelope_std, zeta_std
    )
    # logarithmic decrement against a regression of ln(crest) on time over the sampled crests
    # above 10 noise sigmas: at 5.8 samples per cycle a sampled crest is up to
    # 1 - cos(pi / 5.8) = 14 % below the true one, at random phase, so the crests regression
    # scatters; within 3 of aptmd's stated standard deviations
    crests, _ = signal.find_peaks(y[i0:])
    crests = crests[y[i0:][crests] > 0.1]
    slope = np.polyfit(t[i0:][crests], np.log(y[i0:][crests]), 1)[0]
    zeta_crests = -slope / (2 * np.pi * fn)
    assert abs(row.damping_ratio_logdec - zeta_crests) <= 3 * row.damping_ratio_logdec_std
    # settling time: the last recorded sample outside 5 % of the peak (the definition), found
    # here on the recorded samples; aptmd states its resolution (half a period)
    outside = np.flatnonzero(np.abs(x) > 0.05 * row.peak_m_s2)
    settled = t[outside[-1] + 1] - t[0]
    assert abs(row.settling_time_s - settled) <= row.settling_time_resolution_s


def _cycles_peak(t: np.ndarray, x: np.ndarray, f_hz: float) -> float:
    """Median over whole cycles at ``f_hz`` of the largest |x| in each (the steady amplitude's
    definition), cycles counted from the first sample."""
    period = 1.0 / f_hz
    k = np.floor((t - t[0]) / period).astype(int)
    whole = k < k.max()
    peaks = [np.abs(x[whole & (k == i)]).max() for i in range(k.max())]
    return float(np.median(peaks))


@pytest.mark.parametrize("run", ["vib", "vibshock"])
def test_forced_numbers_of_the_shaker(shaker: tuple, run: str) -> None:
    layout, metrics = shaker
    frame, table = metrics.loc[(run, "frame")], metrics.loc[(run, "table")]
    raw = _raw(layout, "shaker", run)
    t, base, board = raw["time_s"], raw["table"], raw["frame"]
    fs = 1.0 / float(np.median(np.diff(t)))
    # excitation: the Hann periodogram of the table, zero-padded 64 times (grid 0.002 Hz); an
    # interpolated peak is biased by under 2 % of its 0.13 Hz bin: 0.003 Hz, plus half the grid
    nfft = 64 * base.size
    f, p = signal.periodogram(base - base.mean(), fs, window="hann", nfft=nfft)
    band = (f > 1.0) & (f < 15.0)
    f_exc = float(f[band][np.argmax(p[band])])
    assert abs(frame.excitation_hz_measured - f_exc) <= 0.02 * base.size**-1 * fs + fs / nfft
    assert frame.excitation_hz_measured == table.excitation_hz_measured
    # transmissibility: the H1 estimate |S_xy / S_xx| at the excitation (Welch, 4096-sample
    # segments): another estimator of the same linear ratio, within aptmd's stated std
    fx, sxy = signal.csd(base, board, fs, nperseg=4096)
    _, sxx = signal.welch(base, fs, nperseg=4096)
    k = int(np.argmin(np.abs(fx - f_exc)))
    assert abs(frame.transmissibility - abs(sxy[k] / sxx[k])) <= frame.transmissibility_std
    # the frame's sine amplitude: ordinary least squares of cos, sin and a constant at f_exc
    w = 2 * np.pi * frame.excitation_hz_measured
    basis = np.column_stack([np.cos(w * t), np.sin(w * t), np.ones_like(t)])
    coef = np.linalg.lstsq(basis, board, rcond=None)[0]
    assert frame.steady_fit_amplitude_m_s2 == pytest.approx(np.hypot(*coef[:2]), rel=1e-6)
    # peak and RMS of the recorded samples (the channel keeps its -0.1 m/s² mean: the DC rule
    # removes a mean only above 0.5 AC RMS; see the report's DC row)
    assert frame.dc_offset_m_s2 == 0.0
    assert frame.peak_m_s2 == pytest.approx(np.abs(board).max(), rel=1e-12)
    assert frame.rms_m_s2 == pytest.approx(np.sqrt(np.mean(board**2)), rel=1e-9)
    # steady amplitude: median per-cycle peak over the steady window (the whole 7.5 s run,
    # shorter than the default 20 s); the cycles may start at another sample than aptmd's, a
    # shift of up to one sample of 330 per cycle: within 1 %
    assert frame.steady_amplitude_m_s2 == pytest.approx(
        _cycles_peak(t, board, frame.excitation_hz_measured), rel=0.01
    )
    # settling time: the last sample at which the peak envelope (max |x| over a centred
    # one-period window, numpy's sliding windows over the edge-padded signal, its cut last
    # half period left unjudged) lies outside 5 % of the steady amplitude; the same
    # definition, another implementation: within one sample
    size = round(fs / frame.excitation_hz_measured)
    padded = np.pad(np.abs(board), size // 2, mode="edge")
    env = np.lib.stride_tricks.sliding_window_view(padded, size).max(axis=1)[: board.size]
    a = frame.steady_amplitude_m_s2
    judged = env[: env.size - size // 2]
    last = int(np.flatnonzero(np.abs(judged - a) > 0.05 * a)[-1])
    assert abs(frame.settling_time_s - (last + 1) / fs) <= 1.5 / fs
    if run == "vib":  # steady from its second cycle: every later cycle's peak within 3 %
        period = 1.0 / frame.excitation_hz_measured
        k = np.floor((t - t[0]) / period).astype(int)
        peaks = np.array([np.abs(board[k == i]).max() for i in range(1, k.max())])
        assert np.all(np.abs(peaks / a - 1) < 0.03)
        assert frame.settling_time_s < 2 * period
    # the two largest PSD peaks: the excitation and its 4th harmonic, as the zero-padded
    # periodogram of the frame finds them, within half a Welch bin of aptmd's spectrum
    spectra = pd.read_parquet(layout.processed_dir("shaker") / "spectra.parquet")
    psd = spectra[(spectra.run == run) & (spectra.channel == "frame") & (spectra.kind == "psd")]
    bin_hz = float(np.diff(np.sort(psd.frequency_hz.to_numpy()))[0])
    fb, pb = signal.periodogram(board - board.mean(), fs, window="hann", nfft=nfft)
    top = signal.find_peaks(pb, distance=int(0.5 / (fs / nfft)))[0]
    top = np.sort(fb[top[np.argsort(pb[top])[::-1][:2]]])
    got = np.sort([frame.psd_peak_1_hz, frame.psd_peak_2_hz])
    np.testing.assert_allclose(got, top, atol=0.5 * bin_hz)


def test_hammer_impacts_say_what_cannot_be_measured(hammer: tuple) -> None:
    """Two impacts 8 s apart, multi-modal responses: no single damped sine fits, so no natural
    frequency or damping ratio; on m_1 the 5 % band lies within the noise, so no settling
    time; on m_2 the settling time is that of the second, larger impact, measured from its
    onset, which is said."""
    layout, metrics = hammer
    raw = _raw(layout, "hammer", "impact")
    t = raw["time_s"]
    for name in ("frame", "response2"):
        row = metrics.loc[("impact", name)]
        assert np.isnan(row.natural_frequency_hz) and np.isnan(row.damping_ratio_envelope)
        assert row.peak_m_s2 == pytest.approx(
            np.abs(raw[name] - row.dc_offset_m_s2).max(), rel=1e-9
        )
    m1 = raw["frame"] - metrics.loc[("impact", "frame")].dc_offset_m_s2
    tail = m1[-m1.size // 4 :]
    noise = 1.4826 * np.median(np.abs(tail - np.median(tail)))
    assert 0.05 * np.abs(m1).max() < 2 * noise  # the band is noise's
    assert np.isnan(metrics.loc[("impact", "frame")].settling_time_s)
    # m_2: settled after the first impact, then struck again at 8.08 s, harder (its peak):
    # the settling time runs from that impact's onset to the last exit of the band
    m2 = raw["response2"] - metrics.loc[("impact", "response2")].dc_offset_m_s2
    out = np.flatnonzero(np.abs(m2) > 0.05 * np.abs(m2).max())
    gap = int(np.argmax(np.diff(t[out])))
    assert 7.5 < t[out[gap + 1]] < 8.5 and np.argmax(np.abs(m2)) > out[gap]
    row = metrics.loc[("impact", "response2")]
    assert row.settling_from_s == t[out[gap + 1]]
    assert row.settling_time_s == pytest.approx(
        t[out[-1] + 1] - t[out[gap + 1]], abs=row.settling_time_resolution_s
    )
    assert "response2: settling time: measured from the decay's onset at 8.084 s" in str(
        row.warnings
    )


def test_the_report_says_per_channel_what_the_outlier_filter_did(hammer: tuple, tower: tuple):
    """Hammer: the filter ran on both responses and replaced one isolated one-sample jump of
    m_1 (0.58 m/s² off its neighbours' mean), named by its time; tower: it stood aside on the
    channels too broadband for it, with the numbers that decided it."""
    from pipeline.report.cleaning_view import cleaning_table
    from pipeline.report.inputs import load_inputs

    layout, _ = hammer
    campaign = load_campaign(layout.root / "campaigns" / "hammer.toml")
    rows = {(r[0].text, r[1].text): r for r in cleaning_table(load_inputs(campaign, layout)).rows}
    m1 = rows[("impact", "frame")]
    assert (m1[2].text, m1[3].text) == ("applied", "1")
    assert "replaced 1 sample at 8.255 s" in m1[4].text
    raw = _raw(layout, "hammer", "impact")
    i = int(np.argmin(np.abs(raw["time_s"] - 8.2547)))
    x = raw["frame"]
    assert abs(x[i] - 0.5 * (x[i - 1] + x[i + 1])) > 0.55  # an isolated jump, not a crest
    assert rows[("impact", "response2")][3].text == "0"
    layout, _ = tower
    campaign = load_campaign(layout.root / "campaigns" / "tower.toml")
    rows = {(r[0].text, r[1].text): r for r in cleaning_table(load_inputs(campaign, layout)).rows}
    frame = rows[("ambient", "frame")]
    assert (frame[2].text, frame[3].text) == ("not applied", "none")
    assert re.search(
        r"left as recorded: the record's typical content \(its noise included\) reaches "
        r"[\d.]+ Hz, only "
        r"[\d.]+ samples per cycle at 30 Hz \(the filter needs 14\)",
        frame[4].text,
    )


def test_ambient_tower_is_no_free_decay(tower: tuple) -> None:
    """Ten minutes of wind-driven tower vibration: stationary (the RMS of each half within
    20 % of the other's), so no free decay to take a frequency, damping or settling time
    from; its spectrum's largest peak is the tower's first bending mode."""
    layout, metrics = tower
    raw = _raw(layout, "tower", "ambient")
    for name in ("frame", "tp_x", "tw27_x", "tw41_y"):
        row = metrics.loc[("ambient", name)]
        x = raw[name] - raw[name].mean()
        half = x.size // 2
        assert np.sqrt(np.mean(x[:half] ** 2)) == pytest.approx(
            np.sqrt(np.mean(x[half:] ** 2)), rel=0.2
        )
        assert row.response_kind == "ambient"
        for col in ("natural_frequency_hz", "damping_ratio_envelope", "damping_ratio_logdec",
                    "settling_time_s"):  # fmt: skip
            assert np.isnan(row[col]), (name, col)
    # the frame's two largest PSD peaks (the first bending mode near 0.37 Hz and a line near
    # 0.8 Hz): Welch with 60 s segments (0.017 Hz bins, six times finer than aptmd's), peaks
    # at least 0.2 Hz apart, against aptmd's, within half of aptmd's bin. Which of the two is
    # the larger depends on the resolution (a narrow line gains on a broad mode in finer
    # bins), so the pair is compared.
    x = raw["frame"] - raw["frame"].mean()
    f, p = signal.welch(x, 30.0, nperseg=1800)
    top = signal.find_peaks(np.where(f > 0.1, p, 0.0), distance=int(0.2 / f[1]))[0]
    top = np.sort(f[top[np.argsort(p[top])[::-1][:2]]])
    spectra = pd.read_parquet(layout.processed_dir("tower") / "spectra.parquet")
    psd = spectra[(spectra.channel == "frame") & (spectra.kind == "psd")]
    bin_hz = float(np.diff(np.sort(psd.frequency_hz.to_numpy()))[0])
    row = metrics.loc[("ambient", "frame")]
    got = np.sort([row.psd_peak_1_hz, row.psd_peak_2_hz])
    np.testing.assert_allclose(got, top, atol=0.5 * bin_hz)


def main() -> None:
    """Print aptmd's numbers beside the independent ones (the docs' table)."""
    import tempfile

    root = Path(tempfile.mkdtemp(prefix="aptmd-real-numbers-"))
    text = (REPO / "campaigns" / "iitgn-free-decay.toml").read_text()
    text = text.replace("../../shared/real-data", REAL_DATA.resolve().as_posix())
    layout, metrics = _processed(root / "iitgn", "iitgn-free-decay", text)
    print(f"{'run':9} {'quantity':26} {'aptmd':>10} {'independent':>12}  method")
    for run in ("without", "with"):
        row = metrics.loc[(run, "frame")]
        raw = _raw(layout, "iitgn-free-decay", run)
        t, x = raw["time_s"], raw["frame"]
        y = x - x.mean()
        i0 = int(np.argmax(np.abs(y)))
        fn, zeta, _ = _damped_sine_fit(t[i0:] - t[i0], y[i0:])
        crests, _ = signal.find_peaks(y[i0:])
        crests = crests[y[i0:][crests] > 0.1]
        slope = np.polyfit(t[i0:][crests], np.log(y[i0:][crests]), 1)[0]
        outside = np.flatnonzero(np.abs(x) > 0.05 * row.peak_m_s2)
        for name, mine, theirs, how in (
            ("peak m/s2", row.peak_m_s2, np.abs(x).max(), "max |x|, recorded samples"),
            ("natural frequency Hz", row.natural_frequency_hz, fn, "curve_fit damped sine"),
            ("zeta, envelope fit", row.damping_ratio_envelope, zeta, "curve_fit damped sine"),
            ("zeta, log. decrement", row.damping_ratio_logdec, -slope / (2 * np.pi * fn),
             "ln(sampled crests) regression"),
            ("settling time s", row.settling_time_s, t[outside[-1] + 1] - t[0],
             "last sample outside 5 % of peak"),
        ):  # fmt: skip
            print(f"{run:9} {name:26} {mine:10.4f} {theirs:12.4f}  {how}")
    layout, metrics = _processed(root / "shaker", "shaker", SHAKER.format(data=REAL_DATA))
    for run in ("vib", "vibshock"):
        frame = metrics.loc[(run, "frame")]
        raw = _raw(layout, "shaker", run)
        t, base, board = raw["time_s"], raw["table"], raw["frame"]
        fs = 1.0 / float(np.median(np.diff(t)))
        f, p = signal.periodogram(base - base.mean(), fs, window="hann", nfft=64 * base.size)
        band = (f > 1.0) & (f < 15.0)
        fx, sxy = signal.csd(base, board, fs, nperseg=4096)
        _, sxx = signal.welch(base, fs, nperseg=4096)
        f_exc = float(f[band][np.argmax(p[band])])
        k = int(np.argmin(np.abs(fx - f_exc)))
        size = round(fs / frame.excitation_hz_measured)
        padded = np.pad(np.abs(board), size // 2, mode="edge")
        env = np.lib.stride_tricks.sliding_window_view(padded, size).max(axis=1)[: board.size]
        judged = env[: env.size - size // 2]
        a = frame.steady_amplitude_m_s2
        settled = (int(np.flatnonzero(np.abs(judged - a) > 0.05 * a)[-1]) + 1) / fs
        for name, mine, theirs, how in (
            ("excitation Hz", frame.excitation_hz_measured, f_exc, "zero-padded periodogram"),
            ("transmissibility", frame.transmissibility, abs(sxy[k] / sxx[k]), "H1 = |Sxy/Sxx|"),
            ("peak m/s2", frame.peak_m_s2, np.abs(board).max(), "max |x|"),
            ("RMS m/s2", frame.rms_m_s2, np.sqrt(np.mean(board**2)), "RMS of the samples"),
            ("steady amplitude m/s2", frame.steady_amplitude_m_s2,
             _cycles_peak(t, board, frame.excitation_hz_measured), "median per-cycle max |x|"),
            ("settling time s", frame.settling_time_s, settled, "numpy one-period envelope"),
        ):  # fmt: skip
            print(f"{run:9} {name:26} {mine:10.4f} {theirs:12.4f}  {how}")


if __name__ == "__main__":
    main()
