"""Everything the report templates show, gathered into one plain mapping.

``build_context(campaign, layout)`` reads what the store holds (each piece optional), builds the
figures and tables, numbers them in reading order, and writes down what is missing.
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

from pipeline.report import details, model_view, sections, tables
from pipeline.report import study as study_view
from pipeline.report.inputs import ReportInputs, load_inputs, source_date_epoch

MISSING_SIM = "No simulated matching cases yet"


def _summary(campaign: Any, metrics: Any, view: Any) -> dict[str, Any]:
    best = []
    frames = tables.frame_rows(metrics, campaign)
    for entry in tables.best_lengths(campaign, metrics):
        run, row = entry["run"], entry["row"]
        ref = frames.get(run.reference or "", {})
        best.append(
            {
                "run": run,
                "length_cm": tables.fmt(run.length_m, 1, 100.0),
                "excitation": tables.fmt(run.excitation_hz, 2),
                "reduction": tables.fmt(entry["reduction_pct"], 1),
                "basis": entry["basis"],
                "steady": tables.fmt(row.get("steady_amplitude_m_s2"), 2),
                "ref_steady": tables.fmt(ref.get("steady_amplitude_m_s2"), 2),
                "peak_reduction": tables.fmt(row.get("reduction_peak_pct"), 1),
            }
        )
    design = view.tuned_length_m if view else None
    return {
        "best": best,
        "design_length_cm": tables.fmt(design, 2, 100.0) if design else None,
        "transient": tables.transient_summary(campaign, metrics),
        "model_error": tables.model_error_summary(campaign, metrics),
    }


def _settings(campaign: Any) -> list[tuple[str, str]]:
    acq, proc, stand = campaign.acquisition, campaign.processing, campaign.stand
    channels = ", ".join(f"{c.name} ({c.role})" for c in acq.channels)
    return [
        ("Backend", acq.backend),
        ("Sample rate", f"{acq.sample_rate_hz:g} Hz"),
        ("Planned duration", f"{acq.duration_s:g} s"),
        ("Channels", channels),
        (
            "Outlier filter",
            f"{proc.outlier_window_s * 1000:g} ms window, {proc.outlier_threshold:g} σ",
        ),
        ("Steady window", f"last {proc.steady_window_s:g} s"),
        ("Settling band", f"{100 * proc.settling_band:g} % of the steady amplitude"),
        (
            "Frame",
            f"{stand.frame_mass_kg:g} kg, {stand.frame_stiffness_n_per_m:g} N/m, "
            f"{stand.frame_damping_n_s_per_m:g} N s/m",
        ),
        (
            "Pendulum",
            f"{stand.pendulum_mass_kg:g} kg, damping {stand.pendulum_damping_n_m_s:g} N m s",
        ),
    ]


def _run_figures(inputs: ReportInputs) -> list[sections.RunReduction]:
    frames = tables.frame_rows(inputs.metrics, inputs.campaign)
    out = []
    for item in inputs.runs:
        settling = tables.number(frames.get(item.run.id, {}).get("settling_time_s"))
        out.append(sections.reduce_run(inputs, item, settling))
    return out


def _number(context: dict[str, Any]) -> None:
    """Figure and table numbers in reading order (the template's section order)."""
    fig_no, tab_no = 0, 0
    for key in (
        "summary_tables",
        "time_histories",
        "spectra",
        "length",
        "overlays",
        "error_tables",
        "study",
        "fit_tables",
        "provenance_tables",
    ):
        for item in context[key]:
            if isinstance(item, tables.Table):
                tab_no += 1
                item.number = tab_no
            else:
                fig_no += 1
                item.number = fig_no


def build_context(campaign: Any, layout: Any) -> dict[str, Any]:
    """The template context of a campaign's report."""
    inputs = load_inputs(campaign, layout)
    view = model_view.model_view(campaign, inputs.fitted, inputs.missing)
    reductions = _run_figures(inputs)
    frames = tables.frame_rows(inputs.metrics, campaign)
    spectra = sections.spectra_entry(
        inputs, reductions, model_view.transmissibility_curves(campaign, view), frames
    )
    overlays = sections.overlay_entry(reductions)
    length = model_view.length_entry(campaign, inputs.metrics, view)
    errors = details.error_table(inputs.errors, [r.id for r in campaign.runs], frames)
    fit = details.fitted_table(inputs.fitted, campaign.stand)
    study = study_view.study_entries(inputs)
    if campaign.studies and not study:
        inputs.missing.append(
            f"No activation-time study results yet (run `aptmd simulate {campaign.id}`)."
        )
    prov = details.provenance(inputs)
    epoch = source_date_epoch(inputs)
    context = {
        "campaign": campaign,
        "data_time": datetime.fromtimestamp(epoch, UTC).strftime("%Y-%m-%d %H:%M UTC")
        if epoch
        else None,
        "settings": _settings(campaign),
        "summary": _summary(campaign, inputs.metrics, view),
        "summary_tables": [tables.headline_table(campaign, inputs.metrics)],
        "time_histories": [r.time_history for r in reductions if r.time_history],
        "spectra": [spectra] if spectra else [],
        "length": [length] if length else [],
        "overlays": [overlays] if overlays else [],
        "error_tables": [errors] if errors else [],
        "study": study,
        "fit_tables": [fit] if fit else [],
        "provenance_tables": [prov["raw_files"]],
        "provenance": prov,
        "model_source": view.source if view else None,
        "warnings": details.pipeline_warnings(inputs, frames),
        "missing": list(dict.fromkeys(inputs.missing)),
        "has_metrics": inputs.metrics is not None,
        "has_sim": any(item.sim_meta is not None for item in inputs.runs),
        "fitted_present": inputs.fitted is not None,
    }
    _number(context)
    context["source_date_epoch"] = epoch
    context["data_time_iso"] = (
        datetime.fromtimestamp(epoch, UTC).strftime("%Y-%m-%dT%H:%M:%SZ") if epoch else None
    )
    return context
