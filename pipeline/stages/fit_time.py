"""The ``time`` method of the fit stage: the stand parameters refined on the cleaned time
histories (table in, frame out), with Jacobian lower-bound uncertainties or, with a bootstrap,
full ones from refits to synthetic runs. Started from the stepwise transmissibility fit of
:mod:`pipeline.stages.fit`, whose document it extends.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.errors import StageError
from pipeline.model import StandParameters, simulate_base
from pipeline.stages.fit_frequency import (
    FRAME_KEYS,
    PENDULUM_KEYS,
    FitStep,
    derived_quantities,
    fit_document,
    fit_stand,
    observations,
    step_std,
)
from pipeline.store import iter_run_blocks, read_run_schema

if TYPE_CHECKING:
    import pandas as pd

    from pipeline.config import Campaign
    from pipeline.layout import Layout

BOOTSTRAP_SEED = 20260429  # the bootstrap's noise: fixed, so that a refit is reproducible
TIME_FIT_S = 60.0  # the first minute of each run: the start-up transient and the steady state
SAMPLES_PER_CYCLE = 200  # decimated rate for the time-history fit
SKIP_S = 0.5  # residuals start after the decimation filter's start-up


@dataclasses.dataclass(frozen=True)
class History:
    """A run's decimated table (input) and frame (output) accelerations, m/s^2."""

    run: str
    pendulum: str
    length_m: float | None
    sample_rate_hz: float
    table: np.ndarray
    frame: np.ndarray
    decimation: int = 1  # the recorded samples per decimated one
    recorded_samples: int = 0
    noise_m_s2: tuple[float, float] = (0.0, 0.0)  # white sensor noise, table and frame


def histories(campaign: Campaign, layout: Layout, metrics: pd.DataFrame) -> list[History]:
    """Decimated time histories of the processed runs with a damper setting (not of a salvaged
    run with gaps: its measured stretch starts mid-motion, where the model starts from rest)."""
    from scipy.signal import resample_poly

    out = []
    table = next((r for r in metrics.to_dict(orient="records") if r["role"] == "table"), None)
    for o in observations(metrics):
        path = layout.clean_run(campaign.id, o.run)
        meta, fields = read_run_schema(path)
        if meta.get("gaps"):  # a salvaged run's stretch starts mid-motion; the model from rest
            continue
        frame = next(n for n, f in fields.items() if f.get("role") == "frame")
        fs = float(meta["processing"]["sample_rate_hz"])
        names = [table["channel"], frame] if table else []
        if len(names) < 2:
            continue
        parts: dict[str, list[np.ndarray]] = {n: [] for n in names}
        seen = 0
        for block in iter_run_blocks(path, names):
            for n in names:
                parts[n].append(block[n])
            seen += block[names[0]].size
            if seen >= TIME_FIT_S * fs:
                break
        q = max(1, int(fs // (SAMPLES_PER_CYCLE * o.frequency_hz)))
        x, y = (np.concatenate(parts[n])[: round(TIME_FIT_S * fs)] for n in names)
        out.append(History(o.run, o.pendulum, o.length_m, fs / q,
                           resample_poly(x, 1, q), resample_poly(y, 1, q),
                           q, x.size, (white_noise_std(x), white_noise_std(y))))  # fmt: skip
    return out


def white_noise_std(x: np.ndarray) -> float:
    """The standard deviation of the white noise on a signal sampled far above its content,
    from its third differences (a robust scale: outliers and the signal hardly count). Each
    third difference of white noise has variance 20 sigma^2."""
    d = np.diff(np.asarray(x, dtype=float), 3)
    return float(1.4826 * np.median(np.abs(d - np.median(d))) / math.sqrt(20.0))


def _autocorrelation_time(residual: np.ndarray, sizes: list[int], max_lag: int = 2000) -> float:
    """Mean integrated autocorrelation time (in samples, >= 1) of the per-run residuals."""
    taus, start = [], 0
    for n in sizes:
        r = residual[start : start + n]
        start += n
        r = r - r.mean()
        spec = np.fft.rfft(r, 2 * r.size)
        acf = np.fft.irfft(spec * np.conj(spec))[: min(max_lag, r.size)]
        acf = acf / acf[0]
        cut = np.flatnonzero(acf < 0.05)
        k = int(cut[0]) if cut.size else acf.size
        taus.append(max(1.0, 1.0 + 2.0 * float(np.sum(acf[1:k]))))
    return float(np.mean(taus))


def time_fit(
    campaign: Campaign,
    layout: Layout,
    metrics: pd.DataFrame,
    bootstrap: int = 0,
    progress: Any = None,
) -> dict[str, Any]:

    start_doc = fit_stand(campaign, metrics, "stepwise")
    keys: tuple[str, ...] = FRAME_KEYS + PENDULUM_KEYS
    hist = histories(campaign, layout, metrics)
    if not hist:
        raise StageError(f"campaign {campaign.id!r}: no cleaned run with table and frame")
    base = StandParameters(**start_doc["stand"])
    if not any(h.pendulum == "free" for h in hist):
        keys = FRAME_KEYS
    res = _refine(base, keys, hist, [getattr(base, k) for k in keys])
    values = np.exp(res.x)
    jac = res.jac / values
    dof = res.fun.size - len(keys)
    chi2 = float(np.sum(res.fun**2))
    # residuals are correlated in time (the noisy measured table drives the model too): the
    # white-noise covariance is inflated by the integrated autocorrelation time of the residual
    tau = _autocorrelation_time(res.fun, [h.frame.size - round(SKIP_S * h.sample_rate_hz)
                                          for h in hist])  # fmt: skip
    try:
        cov = np.linalg.inv(jac.T @ jac) * (chi2 / dof) * tau
    except np.linalg.LinAlgError:
        cov = np.full((len(keys), len(keys)), np.nan)
    step = FitStep(keys, values, cov, [h.run for h in hist], chi2, dof)
    params = base.replace(**dict(zip(keys, values, strict=True)))
    doc = fit_document(campaign, params, [step], observations(metrics), "time")
    doc["data"] = (
        f"cleaned time histories (first {TIME_FIT_S:g} s of each run, "
        f"{SAMPLES_PER_CYCLE} samples per excitation cycle), started from the stepwise "
        "transmissibility fit"
    )
    doc["start"] = {k: start_doc["stand"][k] for k in keys}
    if not bootstrap:
        doc["uncertainty_note"] = (
            "lower bounds: they leave out the noise of the measured table that drives the "
            "model and the model's discretisation (aptmd fit --bootstrap N gives full ones)"
        )
        return doc
    samples = _bootstrap(params, keys, hist, bootstrap, progress)
    lengths = [o.length_m for o in observations(metrics) if o.length_m is not None]
    doc["uncertainty"] = {k: float(np.std(samples[:, i], ddof=1)) for i, k in enumerate(keys)}
    doc["derived"] = derived_quantities(params, doc["uncertainty"], lengths, [
        params.replace(**dict(zip(keys, row, strict=True))) for row in samples])  # fmt: skip
    doc["uncertainty_note"] = (
        f"parametric bootstrap: the spread of {bootstrap} refits to synthetic runs (the fitted "
        "model driven by each measured table, fresh white sensor noise of the measured level "
        "on table and frame)"
    )
    doc["bootstrap"] = {
        "refits": bootstrap,
        "seed": BOOTSTRAP_SEED,
        "noise_m_s2": {h.run: {"table": h.noise_m_s2[0], "frame": h.noise_m_s2[1]} for h in hist},
        "bias": {k: float(np.mean(samples[:, i]) - values[i]) for i, k in enumerate(keys)},
        "jacobian_uncertainty": step_std([step]),
    }
    return doc


def _refine(base: StandParameters, keys: tuple[str, ...], hist: list[History], start: Any) -> Any:
    """Least squares of the simulated against the measured frame accelerations, over the
    logarithms of ``keys`` from ``start``; returns SciPy's result."""
    from scipy.optimize import least_squares

    def residuals(logx: np.ndarray) -> np.ndarray:
        params = base.replace(**dict(zip(keys, np.exp(logx), strict=True)))
        out = []
        for h in hist:
            sim = simulate_base(params, h.length_m, h.table, h.sample_rate_hz,
                                pendulum=h.pendulum).frame_accel_m_s2  # fmt: skip
            skip = round(SKIP_S * h.sample_rate_hz)
            diff = (sim - h.frame)[skip:]
            out.append(diff / (np.sqrt(np.mean(h.frame[skip:] ** 2)) * np.sqrt(diff.size)))
        return np.concatenate(out)

    return least_squares(residuals, np.log(start), method="trf", x_scale=1.0, xtol=1e-10)


def _bootstrap(
    params: StandParameters, keys: tuple[str, ...], hist: list[History], refits: int, progress: Any
) -> np.ndarray:
    """Fitted values (refits x keys) from synthetic runs: each measured table, taken as the
    true table motion, drives the fitted model; both channels then get fresh white noise of
    the level measured on them, decimated as the recordings are. Seeded: the same data give
    the same document."""
    from scipy.signal import resample_poly

    model = [simulate_base(params, h.length_m, h.table, h.sample_rate_hz,
                           pendulum=h.pendulum).frame_accel_m_s2 for h in hist]  # fmt: skip

    def noise(rng: Any, h: History, sd: float, size: int) -> np.ndarray:
        noisy = resample_poly(rng.normal(0.0, sd, h.recorded_samples), 1, h.decimation)
        return np.asarray(noisy[:size])

    start = [getattr(params, k) for k in keys]
    out = np.empty((refits, len(keys)))
    for b in range(refits):
        if progress:
            progress(f"bootstrap refit {b + 1} of {refits}", b, refits)
        rng = np.random.default_rng([BOOTSTRAP_SEED, b])
        synthetic = [
            dataclasses.replace(
                h,
                table=h.table + noise(rng, h, h.noise_m_s2[0], h.table.size),
                frame=m + noise(rng, h, h.noise_m_s2[1], h.frame.size),
            )
            for h, m in zip(hist, model, strict=True)
        ]
        out[b] = np.exp(_refine(params, keys, synthetic, start).x)
    if progress:
        progress("bootstrap refits", refits, refits)
    return out
