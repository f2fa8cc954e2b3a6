"""``aptmd fit``: stand parameters identified from the measured runs."""

from __future__ import annotations

import json
from enum import StrEnum
from typing import Annotated

import typer

from pipeline.cli.app import app, state
from pipeline.cli.progress import progress_bar


class Method(StrEnum):
    stepwise = "stepwise"
    joint = "joint"
    time = "time"


@app.command()
def fit(
    ctx: typer.Context,
    campaign: Annotated[str, typer.Argument(help="Campaign file, or a campaign id.")],
    method: Annotated[
        Method,
        typer.Option(
            help="stepwise: frame from the reference runs, then pendulum damping from the "
            "damper runs; joint: all parameters from all runs; time: joint, refined on the "
            "time histories."
        ),
    ] = Method.stepwise,
    bootstrap: Annotated[
        int,
        typer.Option(
            min=0,
            help="time method: uncertainties from this many refits to synthetic runs "
            "(about a second each; 0: the lower bounds from the Jacobian).",
        ),
    ] = 0,
    as_json: Annotated[bool, typer.Option("--json", help="Print the fitted document.")] = False,
) -> None:
    """Fit frame stiffness, frame damping and pendulum damping to the measured runs.

    Uses the transmissibilities in processed/<id>/metrics.parquet (run aptmd process first)
    and writes processed/<id>/fitted_parameters.json, which aptmd simulate uses when present.
    The campaign file is never changed.

    Example: aptmd fit paper-5hz --method joint
    """
    from pipeline.stages.fit import fit_campaign

    st = state(ctx)
    camp = st.campaign(campaign)
    with progress_bar(st.show_progress and not as_json) as tick:
        doc = fit_campaign(camp, st.layout(), method.value, bootstrap=bootstrap, progress=tick)
    if as_json:
        typer.echo(json.dumps(doc, indent=2, sort_keys=True))
        return
    st.info(f"{camp.id}: {doc['method']} fit on runs {', '.join(doc['runs_used'])}")
    for key in doc["fitted"]:
        value, std = doc["stand"][key], doc["uncertainty"][key]
        shown = "n/a" if std is None else f"{std:.3g}"
        st.info(f"  {key:<34} {value:.6g} +- {shown}")
    for key, item in doc["derived"].items():
        std = "n/a" if item["std"] is None else f"{item['std']:.3g}"
        st.info(f"  {key:<34} {item['value']:.6g} +- {std}")
    if "uncertainty_note" in doc:
        st.info(f"  uncertainties: {doc['uncertainty_note']}")
    st.info(f"wrote {st.layout().fitted_parameters(camp.id)}")
