"""``aptmd simulate``: the matching case of every run, and the campaign's studies."""

from __future__ import annotations

from enum import StrEnum
from typing import Annotated

import typer

from pipeline.cli.app import app, state
from pipeline.cli.progress import progress_bar


class ParameterSource(StrEnum):
    auto = "auto"
    campaign = "campaign"
    fitted = "fitted"


@app.command()
def simulate(
    ctx: typer.Context,
    campaign: Annotated[str, typer.Argument(help="Campaign file, or a campaign id.")],
    run: Annotated[
        list[str] | None,
        typer.Option("--run", help="Only this run (repeatable); studies are then skipped."),
    ] = None,
    studies: Annotated[
        bool, typer.Option("--studies/--no-studies", help="Also run the [[studies]].")
    ] = True,
    parameters: Annotated[
        ParameterSource,
        typer.Option(
            help="Stand parameters: the campaign's [stand], the fitted ones (aptmd fit), or "
            "auto (fitted when present and current)."
        ),
    ] = ParameterSource.auto,
) -> None:
    """Simulate the matching case of each run, and the studies, into processed/<id>/.

    Each run is driven by its measured table acceleration when its raw file exists (gross
    errors removed), otherwise by the nominal sine at its excitation_hz; the model is the
    correct linear one, solved exactly. Outputs: processed/<id>/sim/<run>.parquet in the raw
    format plus the model's states, processed/<id>/studies/activation/ (time histories per
    activation time and spectra.parquet) and processed/<id>/studies/adaptive/ (each retuning
    policy's run and the metrics, interval, search and robustness tables).

    Example: aptmd simulate paper-5hz --run l020
    """
    from pipeline.stages.simulate import simulate_campaign
    from pipeline.stages.simulation_files import require_stand
    from pipeline.stages.studies import simulate_studies

    st = state(ctx)
    camp = st.campaign(campaign)
    require_stand(camp, "there is nothing to simulate")

    with progress_bar(st.show_progress) as tick:
        paths = simulate_campaign(
            camp, st.layout(), run_ids=run or None, progress=tick, parameters=parameters.value
        )
        if studies and not run:
            paths += simulate_studies(camp, st.layout(), tick, parameters.value)
    if parameters.value == "auto":  # as aptmd run simulates: its steps need not run again
        from pipeline.stages.run import remember

        made = set(paths)
        keys = [f"simulate/{r.id}" for r in camp.runs if st.layout().sim_run(camp.id, r.id) in made]
        if studies and not run:
            keys += [f"studies/{kind}" for kind in dict.fromkeys(s.kind for s in camp.studies)]
        note = remember(camp, st.layout(), keys)
        if note:
            st.warn(note)
    for path in paths:
        st.info(f"wrote {path}")
    waiting = [r.id for r in camp.runs if r.policy and (not run or r.id in run)
               and not st.layout().raw_run(camp.id, r.id).exists()]  # fmt: skip
    if waiting:
        st.warn(
            f"not simulated: {', '.join(waiting)} (a policy in the loop: the matching case "
            f"needs the cable length the run records; record it with aptmd acquire {camp.id})"
        )
    from pipeline.acquire.salvage import NO_MATCHING_CASE, lacks_matching_case

    gapped = [r.id for r in camp.runs if not run and r.has_damper_setting
              and lacks_matching_case(st.layout().raw_run(camp.id, r.id))]  # fmt: skip
    if gapped:
        st.warn(f"not simulated: {', '.join(gapped)} ({NO_MATCHING_CASE})")
    if not paths and not waiting and not gapped:
        st.warn("nothing to simulate: no run has a raw file or an excitation_hz")
