"""The frequency-domain fit: stand parameters from the measured transmissibilities (the
``stepwise`` and ``joint`` methods of :mod:`pipeline.stages.fit`, and the starting point of its
``time`` method). The method, the weights and the uncertainties: see :mod:`pipeline.stages.fit`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.errors import StageError
from pipeline.model.frequency import transmissibility
from pipeline.model.parameters import StandParameters
from pipeline.version import __version__

if TYPE_CHECKING:
    import pandas as pd

    from pipeline.config import Campaign

SCHEMA = "aptmd-fitted-parameters/1"
REL_STD_FLOOR = 1e-3
FRAME_KEYS = ("frame_stiffness_n_per_m", "frame_damping_n_s_per_m")
PENDULUM_KEYS = ("pendulum_damping_n_m_s",)
METHODS = ("stepwise", "joint", "time")


@dataclasses.dataclass(frozen=True)
class Observation:
    """One measured transmissibility (frame / table, complex) and its standard uncertainty."""

    run: str
    pendulum: str
    length_m: float | None
    frequency_hz: float
    value: complex
    std: float  # per real and imaginary part


def observations(metrics: pd.DataFrame) -> list[Observation]:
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


def _model(params: StandParameters, obs: Observation) -> complex:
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


def _least_squares(base: StandParameters, keys: tuple[str, ...], obs: list[Observation]) -> FitStep:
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


def fit_stand(
    campaign: Campaign, metrics: pd.DataFrame, method: str = "stepwise"
) -> dict[str, Any]:
    """Fit the stand parameters; return the fitted-parameters document (JSON-ready).

    Raises
    ------
    StageError
        With no usable transmissibility, or an unknown method.
    """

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
    base = StandParameters.from_stand(campaign.stand)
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
    return fit_document(campaign, params, steps, obs, method)


def step_std(step_list: list[FitStep]) -> dict[str, float]:
    return {k: float(math.sqrt(s.cov[i, i])) for s in step_list for i, k in enumerate(s.keys)}


def derived_quantities(
    params: StandParameters,
    std: dict[str, float],
    lengths: list[float],
    samples: list[Any] | None = None,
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


def fit_document(
    campaign: Campaign,
    params: StandParameters,
    steps: list[FitStep],
    obs: list[Observation],
    method: str,
) -> dict[str, Any]:

    std = step_std(steps)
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
        "derived": derived_quantities(
            params, std, [o.length_m for o in obs if o.length_m is not None]
        ),
        "residuals": residuals,
    }
