"""The fit stage: stand parameters identified from the measured transmissibilities.

Each processed run with a damper setting gives one complex transmissibility (frame / table at
the measured excitation frequency, ``metrics.parquet``). The closed-form model
(:func:`pipeline.model.frequency.transmissibility`) is fitted to them by weighted least squares
on the real and imaginary parts:

- ``stepwise``: frame stiffness k and damping c from the reference runs (pendulum absent or
  locked: a one-degree-of-freedom frame of known mass), then the pendulum damping c_p from the
  damper runs with k and c held;
- ``joint``: k, c and c_p from all runs together;
- ``time``: the stepwise result refined on the time histories (:mod:`pipeline.stages.fit_time`).

Weights: each transmissibility's standard uncertainty from its two sine fits, floored at
``REL_STD_FLOOR`` of its magnitude. Standard uncertainties come from the Jacobian at the
solution, ``cov = (J^T J)^-1``, multiplied by the reduced chi-square when the fit has degrees of
freedom and misfits beyond the weights. Masses and g are fixed (weighed, not fitted). The result
goes to ``processed/<id>/fitted_parameters.json``; the campaign file is never rewritten.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from pipeline.atomic import write_json_atomic
from pipeline.errors import ConfigError
from pipeline.stages.fit_frequency import METHODS, SCHEMA, fit_stand
from pipeline.stages.fit_time import time_fit
from pipeline.stages.simulation_files import require_stand
from pipeline.store import read_table

if TYPE_CHECKING:
    from pipeline.config import Campaign
    from pipeline.layout import Layout

__all__ = ["METHODS", "SCHEMA", "fit_campaign"]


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
    campaign: Campaign,
    layout: Layout,
    method: str = "stepwise",
    *,
    bootstrap: int = 0,
    progress: Any = None,
) -> dict[str, Any]:
    """Read the campaign's metrics, fit, write ``fitted_parameters.json``; return the document.

    ``method="time"`` starts from the stepwise fit and refines all three parameters on the
    cleaned time histories (:mod:`pipeline.stages.fit_time`). With ``bootstrap=N`` its
    uncertainties come from N refits to synthetic runs; ``progress(description, done, total)``
    is told of each.
    """
    require_stand(campaign, "there are no model parameters to fit")
    if bootstrap and method != "time":
        raise ConfigError(f"--bootstrap applies to the time method only, not {method!r}")
    if bootstrap == 1:
        raise ConfigError("--bootstrap needs at least 2 refits to give a spread")
    metrics = read_table(layout.metrics(campaign.id))
    if method == "time":
        doc = time_fit(campaign, layout, metrics, bootstrap, progress)
    else:
        doc = fit_stand(campaign, metrics, method)
    doc = dict(_finite(doc))
    write_json_atomic(layout.fitted_parameters(campaign.id), doc)
    return doc
