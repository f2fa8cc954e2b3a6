"""The fit stage: stand parameters identified from the measured transmissibilities.

Each processed run with a damper setting gives one complex transmissibility (frame / table at
the measured excitation frequency, ``metrics.parquet``). The closed-form model
(:func:`pipeline.model.frequency.transmissibility`) is fitted to them by weighted least squares
on the real and imaginary parts:

- ``stepwise``: frame stiffness k and damping c from the reference runs (pendulum absent or
  locked: a one-degree-of-freedom frame of known mass), then the pendulum damping c_p from the
  damper runs with k and c held;
- ``joint``: k, c and c_p from all runs together.

Weights: each transmissibility's standard uncertainty from its two sine fits, floored at
``REL_STD_FLOOR`` of its magnitude. Standard uncertainties come from the Jacobian at the
solution, ``cov = (J^T J)^-1``, multiplied by the reduced chi-square when the fit has degrees of
freedom and misfits beyond the weights. Masses and g are fixed (weighed, not fitted). The result
goes to ``processed/<id>/fitted_parameters.json``; the campaign file is never rewritten.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from pipeline.errors import StageError

SCHEMA = "aptmd-fitted-parameters/1"
REL_STD_FLOOR = 1e-3
FRAME_KEYS = ("frame_stiffness_n_per_m", "frame_damping_n_s_per_m")
PENDULUM_KEYS = ("pendulum_damping_n_m_s",)
METHODS = ("stepwise", "joint", "time")
BOOTSTRAP_SEED = 20260429  # the bootstrap's noise: fixed, so that a refit is reproducible
TIME_FIT_S = 60.0  # the first minute of each run: the start-up transient and the steady state
SAMPLES_PER_CYCLE = 200  # decimated rate for the time-history fit
SKIP_S = 0.5  # residuals start after the decimation filter's start-up


@dataclasses.dataclass(frozen=True)
class Observation:
    """One measured transmissibility (frame / table, complex) and its standard uncertainty."""

    run: str
    pendulum: str
    length_m: float | None
    frequency_hz: float
    value: complex
    std: float  # per real and imaginary part


def observations(metrics: Any) -> list[Observation]:
    """The frame-channel transmissibilities of the runs with a known damper setting."""
    out = []
    rows = metrics[(metrics["role"] == "frame")].to_dict(orient="records")
    for row in rows:
        mag, phase = row["transmissibility"], row["transmissibility_phase_deg"]
        length = row["length_m"] if np.isfinite(row["length_m"]) else None
        known = row["pendulum"] in ("absent", "locked") or length is not None
        if not known or not (np.isfinite(mag) and np.isfinite(row["excitation_hz_measured"])):
            continue
        rel = row.get("transmissibility_std", np.nan) / mag if mag > 0 else np.nan
        rel = max(rel if np.isfinite(rel) else 0.0, REL_STD_FLOOR)
        value = complex(mag * np.exp(1j * np.radians(phase)))
        out.append(Observation(row["run"], row["pendulum"], length,
                               float(row["excitation_hz_measured"]), value, rel * mag))  # fmt: skip
    return out


def _model(params: Any, obs: Observation) -> complex:
    from pipeline.model.frequency import transmissibility

    return complex(transmissibility(params, obs.length_m, obs.frequency_hz,
                                    pendulum=obs.pendulum)[0])  # fmt: skip


@dataclasses.dataclass
class FitStep:
    keys: tuple[str, ...]
    values: np.ndarray
    cov: np.ndarray
    runs: list[str]
    chi2: float
    dof: int


def _least_squares(base: Any, keys: tuple[str, ...], obs: list[Observation]) -> FitStep:
    from scipy.optimize import least_squares

    start = np.array([max(getattr(base, k), 1e-12) for k in keys])

    def residuals(logx: np.ndarray) -> np.ndarray:
        params = base.replace(**dict(zip(keys, np.exp(logx), strict=True)))
        diff = np.array([(_model(params, o) - o.value) / o.std for o in obs])
        return np.concatenate([diff.real, diff.imag])

    res = least_squares(residuals, np.log(start), method="lm", x_scale=1.0, xtol=1e-12)
    values = np.exp(res.x)
    jac = res.jac / values  # d residual / d parameter
    dof = 2 * len(obs) - len(keys)
    chi2 = float(np.sum(res.fun**2))
    scale = max(1.0, chi2 / dof) if dof > 0 else 1.0
    try:
        cov = np.linalg.inv(jac.T @ jac) * scale
    except np.linalg.LinAlgError:
        cov = np.full((len(keys), len(keys)), np.nan)
    return FitStep(keys, values, cov, [o.run for o in obs], chi2, dof)


def fit_stand(campaign: Any, metrics: Any, method: str = "stepwise") -> dict[str, Any]:
    """Fit the stand parameters; return the fitted-parameters document (JSON-ready).

    Raises
    ------
    StageError
        With no usable transmissibility, or an unknown method.
    """
    from pipeline.model import StandParameters

    if method not in METHODS:
        raise StageError(f"fit method {method!r} is not one of {', '.join(METHODS)}")
    obs = observations(metrics)
    refs = [o for o in obs if o.pendulum in ("absent", "locked")]
    dampers = [o for o in obs if o.pendulum == "free"]
    if not obs:
        raise StageError(
            f"campaign {campaign.id!r}: no run with a damper setting has a measured "
            "transmissibility; run 'aptmd process' first (runs need excitation_hz and table "
            "and frame channels)"
        )
    base = StandParameters(**dataclasses.asdict(campaign.stand))
    steps: list[FitStep] = []
    if method == "time":
        raise StageError("the time-history fit needs the cleaned runs: use fit_campaign")
    if method == "joint" or not refs:
        keys = FRAME_KEYS + (PENDULUM_KEYS if dampers else ())
        steps.append(_least_squares(base, keys, obs))
        method = "joint"
    else:
        steps.append(_least_squares(base, FRAME_KEYS, refs))
        if dampers:
            frame = base.replace(**dict(zip(FRAME_KEYS, steps[0].values, strict=True)))
            steps.append(_least_squares(frame, PENDULUM_KEYS, dampers))
    fitted = {k: float(v) for s in steps for k, v in zip(s.keys, s.values, strict=True)}
    params = base.replace(**fitted)
    return _document(campaign, params, steps, obs, method)


def _std(step_list: list[FitStep]) -> dict[str, float]:
    return {k: float(math.sqrt(s.cov[i, i])) for s in step_list for i, k in enumerate(s.keys)}


def _derived(
    params: Any, std: dict[str, float], lengths: list[float], samples: list[Any] | None = None
) -> dict[str, Any]:
    """Derived quantities with their standard uncertainties: the spread over ``samples``
    (parameter sets from a bootstrap) when given, else first-order propagation of ``std``."""

    def spread(func: Any) -> dict[str, float]:
        value = float(func(params))
        if samples:
            return {"value": value, "std": float(np.std([func(p) for p in samples], ddof=1))}
        var = 0.0
        for key, sd in std.items():
            h = getattr(params, key) * 1e-6
            grad = (func(params.replace(**{key: getattr(params, key) + h})) - value) / h
            var += (grad * sd) ** 2
        return {"value": value, "std": float(math.sqrt(var))}

    out = {
        "frame_frequency_hz": spread(lambda p: p.frame_frequency_hz),
        "frame_damping_ratio": spread(lambda p: p.frame_damping_ratio),
    }
    for length in sorted(set(lengths)):
        out[f"pendulum_damping_ratio_at_{length:g}_m"] = spread(
            lambda p, length=length: p.pendulum_damping_ratio(length)
        )
    return out


def _document(
    campaign: Any, params: Any, steps: list[FitStep], obs: list[Observation], method: str
) -> dict[str, Any]:
    from pipeline import __version__

    std = _std(steps)
    residuals = []
    for o in obs:
        model = _model(params, o)
        residuals.append({
            "run": o.run,
            "frequency_hz": o.frequency_hz,
            "measured": abs(o.value),
            "measured_phase_deg": math.degrees(np.angle(o.value)),
            "model": abs(model),
            "model_phase_deg": math.degrees(np.angle(model)),
        })  # fmt: skip
    return {
        "schema": SCHEMA,
        "campaign": campaign.id,
        "campaign_sha256": campaign.sha256,
        "aptmd_version": __version__,
        "method": method,
        "data": "frame/table transmissibility at the measured excitation frequency "
        "(processed metrics.parquet)",
        "stand": params.as_dict(),
        "fitted": [k for s in steps for k in s.keys],
        "uncertainty": std,
        "steps": [
            {
                "parameters": list(s.keys),
                "runs": s.runs,
                "covariance": s.cov.tolist(),
                "chi2": s.chi2,
                "dof": s.dof,
            }
            for s in steps
        ],
        "runs_used": sorted({r for s in steps for r in s.runs}),
        "derived": _derived(params, std, [o.length_m for o in obs if o.length_m is not None]),
        "residuals": residuals,
    }


def _finite(value: Any) -> Any:
    """NaN and inf as None, so that the document is strict JSON."""
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def fit_campaign(
    campaign: Any,
    layout: Any,
    method: str = "stepwise",
    *,
    bootstrap: int = 0,
    progress: Any = None,
) -> dict[str, Any]:
    """Read the campaign's metrics, fit, write ``fitted_parameters.json``; return the document.

    ``method="time"`` starts from the stepwise fit and refines all three parameters by least
    squares on the cleaned time histories (table in, frame out) of the first ``TIME_FIT_S`` of
    every run, decimated to ``SAMPLES_PER_CYCLE`` samples per excitation cycle by a zero-phase
    FIR filter applied alike to input and output. With ``bootstrap=N`` its uncertainties come
    from N refits to synthetic runs (see ``_bootstrap``); ``progress(description, done, total)``
    is told of each.
    """
    from pipeline.errors import ConfigError
    from pipeline.store import read_table, write_json_atomic

    if bootstrap and method != "time":
        raise ConfigError(f"--bootstrap applies to the time method only, not {method!r}")
    if bootstrap == 1:
        raise ConfigError("--bootstrap needs at least 2 refits to give a spread")
    metrics = read_table(layout.metrics(campaign.id))
    if method == "time":
        doc = _time_fit(campaign, layout, metrics, bootstrap, progress)
    else:
        doc = fit_stand(campaign, metrics, method)
    doc = _finite(doc)
    write_json_atomic(layout.fitted_parameters(campaign.id), doc)
    return doc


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


def histories(campaign: Any, layout: Any, metrics: Any) -> list[History]:
    """Decimated time histories of the processed runs with a damper setting."""
    from scipy.signal import resample_poly

    from pipeline.store import iter_run_blocks, read_run_schema

    out = []
    table = next((r for r in metrics.to_dict(orient="records") if r["role"] == "table"), None)
    for o in observations(metrics):
        path = layout.clean_run(campaign.id, o.run)
        meta, fields = read_run_schema(path)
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


def _time_fit(
    campaign: Any, layout: Any, metrics: Any, bootstrap: int = 0, progress: Any = None
) -> dict[str, Any]:
    from pipeline.model import StandParameters

    start_doc = fit_stand(campaign, metrics, "stepwise")
    keys = FRAME_KEYS + PENDULUM_KEYS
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
    doc = _document(campaign, params, [step], observations(metrics), "time")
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
    doc["derived"] = _derived(params, doc["uncertainty"], lengths, [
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
        "jacobian_uncertainty": _std([step]),
    }
    return doc


def _refine(base: Any, keys: tuple[str, ...], hist: list[History], start: Any) -> Any:
    """Least squares of the simulated against the measured frame accelerations, over the
    logarithms of ``keys`` from ``start``; returns SciPy's result."""
    from scipy.optimize import least_squares

    from pipeline.model import simulate_base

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
    params: Any, keys: tuple[str, ...], hist: list[History], refits: int, progress: Any
) -> np.ndarray:
    """Fitted values (refits x keys) from synthetic runs: each measured table, taken as the
    true table motion, drives the fitted model; both channels then get fresh white noise of
    the level measured on them, decimated as the recordings are. Seeded: the same data give
    the same document."""
    from scipy.signal import resample_poly

    from pipeline.model import simulate_base

    model = [simulate_base(params, h.length_m, h.table, h.sample_rate_hz,
                           pendulum=h.pendulum).frame_accel_m_s2 for h in hist]  # fmt: skip

    def noise(rng: Any, h: History, sd: float, size: int) -> np.ndarray:
        return resample_poly(rng.normal(0.0, sd, h.recorded_samples), 1, h.decimation)[:size]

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
