"""Free-decay analysis: natural frequency, damping ratio and settling time of a released or
struck structure, from the recorded samples (uniform or irregular in time).

The response after its largest excursion is modelled as a damped sine,
``x(t) = A exp(-zeta w_n t) cos(w_d t + phi) + c`` with ``w_d = w_n sqrt(1 - zeta^2)``.

- **Frequency** ``f_d``: first from the mean crossings (a start value), then from the
  envelope fit. ``natural_frequency_hz`` is ``f_n = sqrt(f_d^2 + (sigma / 2 pi)^2)``,
  ``sigma = zeta w_n`` the envelope's decay rate.
- **Logarithmic decrement**: the amplitude ``a_k`` of each whole cycle k at its centre (a
  least-squares sine at ``f_d``, decaying within the cycle at the envelope fit's rate, over the
  cycle's samples, so that sparse samples that miss the crest do not matter), ``ln a_k``
  regressed on the cycle times, weighted by ``a_k sqrt(m_k)`` (the inverse of its standard
  deviation, m_k samples in the cycle): slope ``-sigma``, ``delta = sigma / f_d``,
  ``zeta = delta / sqrt(4 pi^2 + delta^2)``. Cycles whose amplitude is below
  ``NOISE_CYCLES`` times the record's noise are left out. Standard deviation: the weighted
  regression slope's.
- **Envelope fit**: the damped sine fitted to every sample of the decay (variable projection:
  ``A``, ``phi``, ``c`` linear, ``sigma`` and ``w_d`` by ``scipy.optimize.least_squares``);
  ``zeta = sigma / w_n``. Standard deviations from the fit's covariance
  ``s^2 (J^T J)^-1``.
- **Is it a decay at all**: a record without excitation may be a release or an impact, or an
  ambient (wind, traffic) or random response. The analysis needs the former: the RMS over the
  first tenth of the record after its largest excursion must be at least
  ``DECAY_RMS_RATIO`` (3) times that over its last quarter. A stationary random response gives
  a ratio near 1 (0.98 to 1.81 on 21 ambient, white-noise and shaker-driven channels of real
  structures); a decay recorded over more than about 1.5 time constants gives more (4.8 to 92
  on 6 real free decays and impacts). Otherwise every estimate is NaN, the settling time
  included, and ``is_decay`` is False.
- **A fit that fails** (it runs to a bound: no single damped sine fits, as for several modes
  beating or a multi-modal impact response) leaves every frequency and damping estimate NaN: the
  crossings' frequency of such a record is no natural frequency.
- **Settling time**: from the decay's onset (the first sample of the event that holds the peak
  among the samples after ``start_s`` with ``|x| > band x peak``; events are separated by
  stays inside the band longer than ``EVENT_GAP`` of the record) to the first sample after the
  last one outside the band; not given when the band is narrower than ``BAND_NOISE_RATIO`` (2)
  times the noise (robust sigma of the record's last quarter after the peak: Gaussian noise
  leaves a 2-sigma band on 5 % of its samples, so the last exit would mark the record's end),
  and said when a second event (another impact) leaves the band after a long settled stretch.
  Its resolution is half a damped period (the envelope is only seen at
  the crests) or the largest sampling step, whichever is longer; it is a number at any rate.

Accuracy (held by ``tests/test_signal_free_decay.py``: damped sines at f_n = 3 Hz, zeta = 0.02
and 0.05, Gaussian noise of 1 % of the initial amplitude, 10 seeds each): at 8 samples per cycle
the natural frequency is within 0.1 %, the envelope-fit damping ratio within 2 % and the
logarithmic-decrement one within 5 % of the true value; at 1000 samples per cycle within
0.01 %, 1 % and 1 %. The errors stay within 4 stated standard deviations for each of them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from pipeline.arrays import FloatArray
from pipeline.signal._checks import InsufficientSignalError

MIN_SAMPLES_PER_CYCLE = 3.0
MIN_CYCLES = 3
NOISE_CYCLES = 10.0  # cycles with an amplitude below this many noise sigmas are left out
BAND_NOISE_RATIO = 2.0  # a settling band narrower than this many noise sigmas is noise's
DECAY_RMS_RATIO = 3.0  # RMS of the first tenth after the largest excursion / of the last quarter


EVENT_GAP = 0.2
"""A stay inside the settling band longer than this fraction of the record separates two
events (impacts, knocks) in one record."""


@dataclass(frozen=True)
class FreeDecay:
    """Free-decay estimates (Hz, dimensionless, s); NaN where they cannot be had."""

    natural_frequency_hz: float
    natural_frequency_hz_std: float
    damped_frequency_hz: float
    damping_ratio_logdec: float
    damping_ratio_logdec_std: float
    damping_ratio_envelope: float
    damping_ratio_envelope_std: float
    cycles: int
    samples_per_cycle: float
    decay_start_s: float
    settling_time_s: float
    settling_time_resolution_s: float
    problems: tuple[str, ...] = ()
    is_decay: bool = True  # False: an ambient or random response, no decay to analyse
    band_in_noise: bool = False  # True: the settling band is noise's; no settling time
    settling_from_s: float = float("nan")  # the decay's onset, where the settling time starts


def _crossing_frequency(t: FloatArray, x: FloatArray, noise: float) -> float:
    """Damped frequency from the mean crossings, with hysteresis: only samples beyond
    ``3 noise`` count, so that noise near zero adds no crossings; a crossing lies midway
    between the last sample beyond the level on one side and the first on the other."""
    strong = np.flatnonzero(np.abs(x) > 3.0 * noise)
    if strong.size < 3:
        return float("nan")
    sign = np.signbit(x[strong])
    change = np.flatnonzero(sign[1:] != sign[:-1])
    if change.size < 3:
        return float("nan")
    tc = 0.5 * (t[strong[change]] + t[strong[change + 1]])
    return float((change.size - 1) / (2.0 * (tc[-1] - tc[0])))


def _basis(tau: FloatArray, sigma: float, wd: float) -> FloatArray:
    e = np.exp(-sigma * tau)
    return np.column_stack([e * np.cos(wd * tau), e * np.sin(wd * tau), np.ones_like(tau)])


def _cycle_amplitudes(
    tau: FloatArray, x: FloatArray, fd: float, noise: float, sigma: float = 0.0
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(centre time, amplitude, samples) of each whole cycle whose amplitude is well above the
    noise: a sine at ``fd`` decaying at ``sigma`` within the cycle, its amplitude at the
    cycle's centre."""
    period = 1.0 / fd
    wd = 2.0 * np.pi * fd
    times, amps, counts = [], [], []
    cycles = int(np.floor(tau[-1] / period + 1e-9))
    bounds = np.searchsorted(tau, np.arange(cycles + 1) * period)
    for k in range(cycles):
        lo, hi = int(bounds[k]), int(bounds[k + 1])
        if hi - lo < 4:
            continue
        ts = tau[lo:hi]
        decay = np.exp(-sigma * (ts - (k + 0.5) * period))
        basis = np.column_stack(
            [decay * np.cos(wd * ts), decay * np.sin(wd * ts), np.ones_like(ts)]
        )
        coef, *_ = np.linalg.lstsq(basis, x[lo:hi], rcond=None)
        amp = float(np.hypot(coef[0], coef[1]))
        if not amp > NOISE_CYCLES * noise:
            break
        times.append((k + 0.5) * period)
        amps.append(amp)
        counts.append(hi - lo)
    return np.asarray(times), np.asarray(amps), np.asarray(counts, dtype=float)


def _zeta(sigma: float, wd: float) -> float:
    return float(sigma / np.hypot(sigma, wd))


def _envelope_fit(
    tau: FloatArray, x: FloatArray, sigma0: float, wd0: float
) -> tuple[float, float, float, float, float]:
    """(sigma, w_d, zeta std, f_n std, residual rms) of the damped-sine least-squares fit."""
    from scipy.optimize import least_squares

    def residual(p: FloatArray) -> FloatArray:
        basis = _basis(tau, p[0], p[1])
        coef, *_ = np.linalg.lstsq(basis, x, rcond=None)
        return basis @ coef - x

    # a damped oscillation: 0 <= zeta < 0.7 and w_d near the crossings' estimate
    lower, upper = [0.0, 0.7 * wd0], [wd0, 1.3 * wd0]
    start = [min(max(sigma0, 1e-6), 0.5 * wd0), wd0]
    fit = least_squares(residual, start, bounds=(lower, upper), x_scale=[max(sigma0, 1e-3), wd0])
    sigma, wd = float(fit.x[0]), float(fit.x[1])
    basis = _basis(tau, sigma, wd)
    coef, *_ = np.linalg.lstsq(basis, x, rcond=None)
    a, b = float(coef[0]), float(coef[1])
    e = np.exp(-sigma * tau)
    c, s = np.cos(wd * tau), np.sin(wd * tau)
    model_ab = e * (a * c + b * s)
    # Jacobian in (a, b, c, sigma, w_d) for the covariance of all five parameters
    jac = np.column_stack([
        e * c, e * s, np.ones_like(tau), -tau * model_ab, tau * e * (-a * s + b * c),
    ])  # fmt: skip
    res = basis @ coef - x
    dof = max(tau.size - 5, 1)
    s2 = float(res @ res) / dof
    cov = s2 * np.linalg.pinv(jac.T @ jac)
    block = cov[3:, 3:]
    wn = np.hypot(sigma, wd)
    g_zeta = np.array([wd**2, -sigma * wd]) / wn**3
    g_wn = np.array([sigma, wd]) / wn
    zeta_std = float(np.sqrt(max(g_zeta @ block @ g_zeta, 0.0)))
    fn_std = float(np.sqrt(max(g_wn @ block @ g_wn, 0.0))) / (2.0 * np.pi)
    return sigma, wd, zeta_std, fn_std, float(np.sqrt(s2))


def _settling(
    t: FloatArray, x: FloatArray, start_s: float, band: float
) -> tuple[float, float, list[str]]:
    """The settling time, measured from the decay's onset, that onset, and notes.

    The samples outside the band form events, apart where the response stays inside it for
    more than a fifth of the record (``EVENT_GAP``). The onset is the first sample of the event
    that holds the peak: the release or the impact as the record shows it, later than
    ``start_s`` when a quiet stretch (a pre-trigger, a lone noise sample) comes first. The
    settling time runs to the last exit of the band, in a later event too (said)."""
    after = t >= start_s
    peak = float(np.max(np.abs(x[after])))
    outside = np.flatnonzero(after & (np.abs(x) > band * peak))
    quiet_s = EVENT_GAP * (t[-1] - start_s)
    breaks = np.flatnonzero(np.diff(t[outside]) > quiet_s)  # an event ends at outside[b]
    at_peak = int(np.argmax(np.abs(x[outside])))
    earlier = breaks[breaks < at_peak]
    first = int(earlier[-1]) + 1 if earlier.size else 0
    onset, last = float(t[outside[first]]), int(outside[-1])
    problems = []
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    if onset - start_s > max(0.01 * (t[-1] - start_s), 2.0 * dt):
        since = f"activation_s = {start_s:g} s" if start_s > t[0] else "the record's start"
        problems.append(
            f"settling time: measured from the decay's onset at {onset:.4g} s, where the "
            f"response leaves the band for the event that holds its peak ({since} is earlier)"
        )
    if last + 1 >= t.size:
        problems.append("settling time: the decay is still outside the band at the end")
        return float("nan"), onset, problems
    later = breaks[breaks >= at_peak]
    again = float(np.max(np.abs(x[outside[later[0] + 1 :]]))) if later.size else 0.0
    if again > 0.3 * peak:  # another impact, a knock, after the response had settled
        k = int(later[0])
        problems.append(
            f"settling time: the response settled at {t[outside[k] + 1] - onset:.4g} s, "
            f"then a second event at {t[outside[k + 1]]:.4g} s (up to "
            f"{100 * again / peak:.0f} % of the peak) left the band "
            "again: several impacts in one record; the settling time runs to the last one"
        )
    return float(t[last + 1] - onset), onset, problems


def free_decay(time_s: ArrayLike, x: ArrayLike, band: float, *, start_s: float = 0.0) -> FreeDecay:
    """Natural frequency, damping ratios and settling time of a free decay.

    Parameters
    ----------
    time_s : array_like, shape (n,)
        Sample times in s, strictly increasing (uniform or not).
    x : array_like, shape (n,)
        The response (e.g. acceleration in m/s^2), its static offset removed.
    band : float
        Settling band as a fraction of the peak ``max |x|`` after ``start_s``.
    start_s : float
        The release or impact instant in s, or earlier: the settling time is measured from the
        decay's onset, the first sample of the event (samples outside the band, apart where the
        response stays inside it for more than ``EVENT_GAP`` of the record) that holds the peak
        after it; the decay analysed starts at the largest excursion after it.

    Returns
    -------
    FreeDecay
        The estimates; ``problems`` says why one is NaN.

    Raises
    ------
    InsufficientSignalError
        Fewer than 8 samples after ``start_s``.
    """
    t = np.asarray(time_s, dtype=float)
    y = np.asarray(x, dtype=float)
    after = t >= start_s
    if np.count_nonzero(after) < 8:
        raise InsufficientSignalError(
            f"free decay: {np.count_nonzero(after)} samples after {start_s:g} s; at least 8 needed"
        )
    nan = float("nan")
    problems: list[str] = []
    settling, onset, said = _settling(t, y, start_s, band)
    problems += said
    i0 = int(np.flatnonzero(after)[np.argmax(np.abs(y[after]))])
    tau, seg = t[i0:] - t[i0], y[i0:]
    tail = seg[-max(8, seg.size // 4) :]
    noise = 1.4826 * float(np.median(np.abs(tail - np.median(tail))))
    if not noise > 0:  # a quantised, quiet tail: half its resolution
        gaps = np.diff(np.unique(tail))
        noise = 0.5 * float(gaps.min()) if gaps.size else 1e-12 * float(np.max(np.abs(seg)))
    # the decay ends at the last sample that noise alone would not reach in a record this long
    # (Gaussian extremes grow as sqrt(2 ln n)); with 3 noise, a long quiet tail's own excursions
    # would stretch it, and their sparse crossings would pull the frequency down
    strong = np.abs(seg) > max(3.0, np.sqrt(2.0 * np.log(seg.size)) + 1.0) * noise
    last_strong = int(np.flatnonzero(strong)[-1]) if strong.any() else seg.size - 1
    level = band * float(np.max(np.abs(y[after])))
    if np.isfinite(settling) and level < BAND_NOISE_RATIO * noise:
        problems = [p for p in problems if not p.startswith("settling")]
        problems.append(
            f"settling time: the band ({level:.3g}) is only {level / noise:.2g} times the noise "
            f"(robust sigma {noise:.3g} of the record's end): noise alone leaves it, so its last "
            "exit says how long the record is, not when the decay ended; not given (widen "
            "settling_band)"
        )
        settling = nan
    in_noise = bool(problems and "noise alone leaves it" in problems[-1])
    centred = seg - np.median(tail)
    head = centred[: max(8, seg.size // 10)]
    ratio = float(np.sqrt(np.mean(head**2)) / max(np.sqrt(np.mean((tail - np.median(tail)) ** 2)),
                                                 1e-300))  # fmt: skip
    if ratio < DECAY_RMS_RATIO:
        problems = [
            f"no free decay: after its largest excursion (at {t[i0]:.4g} s) the response's RMS "
            f"over the next tenth of the record is {ratio:.2f} times that over its last quarter "
            f"(a decay gives more than {DECAY_RMS_RATIO:g}): a sustained response (ambient, "
            "random, or driven by an excitation the campaign does not declare), so no natural "
            "frequency, damping ratio or settling time is given"
        ]
        return FreeDecay(nan, nan, nan, nan, nan, nan, nan, 0, nan, float(t[i0]), nan,
                         nan, tuple(problems), is_decay=False)  # fmt: skip
    fd0 = _crossing_frequency(tau[: last_strong + 1], centred[: last_strong + 1], noise)
    step = float(np.max(np.diff(t))) if t.size > 1 else nan
    empty = FreeDecay(nan, nan, nan, nan, nan, nan, nan, 0, nan, float(t[i0]), settling,
                      step, tuple(problems), band_in_noise=in_noise,
                      settling_from_s=onset)  # fmt: skip
    if not np.isfinite(fd0) or fd0 <= 0:
        problems.append("free decay: fewer than two oscillation cycles above the noise")
        return FreeDecay(**{**empty.__dict__, "problems": tuple(problems)})
    spc = 1.0 / (fd0 * float(np.median(np.diff(t))))
    resolution = max(0.5 / fd0, step)
    if spc < MIN_SAMPLES_PER_CYCLE:
        problems.append(
            f"free decay: {spc:.1f} samples per cycle at {fd0:.3g} Hz; at least "
            f"{MIN_SAMPLES_PER_CYCLE:g} are needed to see the oscillation"
        )
        return FreeDecay(**{**empty.__dict__, "samples_per_cycle": spc,
                            "settling_time_resolution_s": resolution,
                            "problems": tuple(problems)})  # fmt: skip
    # start value of the decay rate: the cycles' decrement at the crossings' frequency, else
    # the strong part's span, ln(peak / 3 noise)
    times0, amps0, _ = _cycle_amplitudes(tau, centred, fd0, noise)
    if amps0.size >= 2 and amps0[-1] < amps0[0]:
        sigma0 = -float(np.polyfit(times0, np.log(amps0), 1)[0])
    else:
        span = max(tau[last_strong], 1.0 / fd0)
        sigma0 = np.log(max(np.abs(centred[0]) / max(3 * noise, 1e-300), 2.0)) / span
    fit_end = min(seg.size, last_strong + 1 + int(2 * spc))
    sigma, wd, zeta_env_std, fn_std, _ = _envelope_fit(
        tau[:fit_end], seg[:fit_end], sigma0, 2 * np.pi * fd0
    )
    zeta_env = float(_zeta(sigma, wd))
    wd0 = 2 * np.pi * fd0
    if not 0 < sigma < 0.99 * wd0 or not 0.71 * wd0 < wd < 1.29 * wd0:
        problems.append(
            "envelope fit: no damped sine fits the decay (the fit ran to its bounds: zeta "
            f"{zeta_env:.3g}, {wd / (2 * np.pi):.3g} Hz): several modes, or no single-mode "
            "decay; no natural frequency or damping ratio is given"
        )
        return FreeDecay(**{**empty.__dict__, "samples_per_cycle": spc,
                            "settling_time_resolution_s": resolution,
                            "problems": tuple(problems)})  # fmt: skip
    fd = wd / (2 * np.pi)
    fn = float(np.hypot(sigma, wd) / (2 * np.pi))
    times, amps, counts = _cycle_amplitudes(tau, centred, fd, noise, sigma)
    zeta_ld = zeta_ld_std = nan
    if amps.size >= MIN_CYCLES:
        # ln a_k has the standard deviation noise / (a_k sqrt(m_k / 2)): weighted regression
        weight = amps * np.sqrt(counts)
        (slope, _), cov = np.polyfit(times, np.log(amps), 1, w=weight, cov="unscaled")
        residual = weight * (np.log(amps) - np.polyval([slope, _], times))
        scale = float(residual @ residual) / max(amps.size - 2, 1)
        slope_std = float(np.sqrt(cov[0, 0] * scale))
        zeta_ld = _zeta(-float(slope), wd)
        zeta_ld_std = abs(_zeta(-float(slope) + slope_std, wd) - zeta_ld)
    else:
        problems.append(
            f"logarithmic decrement: {amps.size} whole cycles above {NOISE_CYCLES:g} times the "
            f"noise; at least {MIN_CYCLES} are needed"
        )
    return FreeDecay(
        natural_frequency_hz=fn,
        natural_frequency_hz_std=fn_std,
        damped_frequency_hz=fd,
        damping_ratio_logdec=float(zeta_ld),
        damping_ratio_logdec_std=float(zeta_ld_std),
        damping_ratio_envelope=zeta_env,
        damping_ratio_envelope_std=zeta_env_std,
        cycles=int(amps.size),
        samples_per_cycle=float(1.0 / (fd * float(np.median(np.diff(t))))),
        decay_start_s=float(t[i0]),
        settling_time_s=settling,
        settling_time_resolution_s=max(0.5 / fd, step),
        problems=tuple(problems),
        band_in_noise=in_noise,
        settling_from_s=onset,
    )
