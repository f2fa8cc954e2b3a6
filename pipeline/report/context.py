"""Everything the report templates show, gathered into one plain mapping.

``build_context(campaign, layout)`` reads what the store holds (each piece optional): the tables,
and the figures drawn ahead of it as files (:mod:`pipeline.report.figure_files`); it builds the
tables and the figures drawn from several runs, numbers them in reading order, and writes down
what is missing.
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import TYPE_CHECKING, Any

from pipeline.report import cleaning_view, details, headline, model_view, sections, tables
from pipeline.report import study as study_view
from pipeline.report.adaptive import adaptive_section
from pipeline.report.figure_files import CampaignFigures, read_campaign_figures, read_run_figures
from pipeline.report.inputs import ReportInputs, load_inputs, run_origins, source_date_epoch
from pipeline.signal.cleaning import CleaningSpec

if TYPE_CHECKING:
    import pandas as pd

    from pipeline.config import Campaign
    from pipeline.config_types import Channel
    from pipeline.layout import Layout


def _summary(
    campaign: Campaign, metrics: pd.DataFrame | None, view: model_view.ModelView | None
) -> dict[str, Any]:
    """The summary's statements, each from the same metrics row and rounding as Table 1."""
    best = []
    frames = tables.frame_rows(metrics, campaign)
    for entry in headline.best_lengths(campaign, metrics):
        run, row, head = entry["run"], entry["row"], entry["headline"]
        ref = frames.get(run.reference or "", {})
        column = "steady_amplitude_m_s2" if head.basis == "steady amplitude" else "peak_m_s2"
        best.append(
            {
                "run": run,
                "length_cm": tables.fmt(run.length_m, 1, 100.0),
                "excitation": tables.fmt(run.excitation_hz, 2),
                "headline": head,
                "value": tables.fmt(row.get(column), 2),
                "ref_value": tables.fmt(ref.get(column), 2),
                "peak": headline.headline_of(row, "reduction_peak_pct")
                if head.column != "reduction_peak_pct"
                else None,
            }
        )
    design = view.tuned_length_m if view else None
    with_reference = [r for r in campaign.runs if r.reference]
    if metrics is None:
        reason = "the runs are not processed"
    elif not with_reference:
        reason = "no run names a reference run (reference = ...) to compare with"
    else:
        reason = "no run with a reference has a reduction against it"
    return {
        "best": best,
        "comparisons": headline.comparisons(campaign, metrics),
        "no_reduction": reason,
        "design_length_cm": tables.fmt(design, 2, 100.0) if design else None,
        "transient": tables.transient_summary(campaign, metrics),
        "model_error": tables.model_error_summary(campaign, metrics),
    }


def _channel_text(channel: Channel) -> str:
    """A channel with its hardware settings where the campaign gives them."""
    parts = [channel.role]
    if channel.physical_channel:
        parts.append(channel.physical_channel)
    if channel.role == "length":
        if channel.sensitivity_v_per_m:
            parts.append(f"{channel.sensitivity_v_per_m:g} V/m, offset {channel.offset_v:g} V")
        if channel.range_v:
            parts.append(f"±{channel.range_v:g} V")
        return f"{channel.name} ({', '.join(parts)})"
    if channel.sensitivity_mv_per_g:
        parts.append(f"{channel.sensitivity_mv_per_g:g} mV/g")
    if channel.range_g:
        parts.append(f"±{channel.range_g:g} g")
    if channel.physical_channel:
        parts.append(f"{channel.coupling.upper()} coupling")
        parts.append(
            f"IEPE {channel.iepe_current_ma:g} mA" if channel.iepe_current_ma else "IEPE off"
        )
    return f"{channel.name} ({', '.join(parts)})"


def _outlier_filter_text(inputs: ReportInputs) -> str:
    """What the process stage did to each channel, from the cleaning specs stored in the clean
    files (``processing.cleaning``), not recomputed here."""
    specs = []
    for item in inputs.runs:
        stored = item.processing.get("cleaning") or {}
        specs += [(item.run.id, name, CleaningSpec.from_metadata(d)) for name, d in stored.items()]
    if not specs:
        if any(item.clean_meta is not None for item in inputs.runs):
            return "not recorded in the cleaned runs (re-run aptmd process)"
        return "not run yet (aptmd process)"
    used = [spec for _, _, spec in specs if spec.applied]
    parts = [f"applied to {len(used)} of {len(specs)} channels"]
    if used:
        windows = sorted({f"{s.window_samples} samples ({s.window_rule})" for s in used})
        limits = sorted({f"{s.threshold:.3g}" for s in used})
        floors = [s.floor for s in used]
        parts.append(
            f"rolling median over {', '.join(windows)}; a sample is replaced by the window "
            f"median when it departs from it by more than {' / '.join(limits)} window robust σ "
            f"and by more than the channel's noise floor ({min(floors):.3g} to "
            f"{max(floors):.3g} m/s², the level its own noise reaches about once per record)"
        )
    from pipeline.stages.process import LENGTH_NOT_CLEANED

    skipped = [
        f"{run}/{name}: {spec.reason}"
        for run, name, spec in specs
        if not spec.applied and spec.reason != LENGTH_NOT_CLEANED
    ]
    lengths = sorted({name for _, name, s in specs if s.reason == LENGTH_NOT_CLEANED})
    if skipped:
        parts.append(
            f"not applied to {len(skipped)} channel{'s' if len(skipped) > 1 else ''} (left as "
            "recorded; the table below says per channel what was done and why)"
        )
    if lengths:
        parts.append(
            f"not applied to the cable-length channel {', '.join(lengths)} of any run (a slow "
            "trace in m: a moving cable is no gross error; kept as recorded)"
        )
    return "; ".join(parts)


def _given(campaign: Campaign, key: str) -> str:
    """ " (default)" when the campaign file does not set this [processing] key."""
    processing = campaign.document.get("processing")
    return "" if isinstance(processing, dict) and key in processing else " (default)"


def _derived_channels_text(campaign: Campaign) -> str:
    """Channels declared by the runs' columns: each with the source column of every run."""
    parts = []
    for channel in campaign.acquisition.channels:
        sources = [
            f"{run.id}: {run.columns[channel.name]!r}"
            for run in campaign.runs
            if channel.name in run.columns
        ]
        parts.append(f"{channel.name} ({channel.role}; " + ", ".join(sources) + ")")
    return "; ".join(parts)


def _settings(campaign: Campaign, inputs: ReportInputs) -> list[tuple[str, str | None]]:
    """The campaign's settings as given: the backend, rate and duration only when aptmd
    records a run (recordings made elsewhere have their own), no stand when nothing is
    simulated; processing settings the file leaves out are marked default."""
    acq, proc, stand = campaign.acquisition, campaign.processing, campaign.stand
    out = []
    if acq.declared:
        if any(run.source is None and run.has_damper_setting for run in campaign.runs):
            out += [
                ("Backend", acq.backend),
                ("Sample rate", f"{acq.sample_rate_hz:g} Hz"),
                ("Planned duration", f"{acq.duration_s:g} s"),
            ]
        out.append(("Channels", "; ".join(_channel_text(c) for c in acq.channels)))
    else:
        out.append(("Channels (from the runs' columns)", _derived_channels_text(campaign)))
    filter_text = _outlier_filter_text(inputs)
    out.append(("Outlier filter" + _given(campaign, "outlier_window_s"), filter_text))
    forced = any(r.excitation_hz for r in campaign.runs)
    if forced:
        own = [f"{r.id}: last {r.steady_window_s:g} s" for r in campaign.runs
               if r.steady_window_s is not None]  # fmt: skip
        frames = tables.frame_rows(inputs.metrics, campaign)
        whole = [  # the process stage warns of these: the whole run is its steady window
            r.id
            for r in campaign.runs
            if r.excitation_hz
            and (d := tables.number(frames.get(r.id, {}).get("duration_s"))) is not None
            and d <= (r.steady_window_s or proc.steady_window_s)
        ]
        if whole:
            own.append(f"the whole run where shorter: {', '.join(whole)}")
        window = f"last {proc.steady_window_s:g} s" + (f" ({'; '.join(own)})" if own else "")
        out.append(("Steady window" + _given(campaign, "steady_window_s"), window))
    kinds = _response_kinds(campaign, inputs)
    basis = ["the steady amplitude"] if "forced" in kinds else []
    if "free_decay" in kinds:
        basis.append("of the peak for a free decay" if basis else "the peak (free decay)")
    if basis:  # an ambient record has no settling time
        out.append(("Settling band" + _given(campaign, "settling_band"),
                    f"{100 * proc.settling_band:g} % of {', '.join(basis)}"))  # fmt: skip
    if stand is not None:
        out += [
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
    return out


def _response_kinds(campaign: Campaign, inputs: ReportInputs) -> set[str]:
    """The kinds of the frames' responses (forced, free_decay, ambient) as the process stage
    classified them; before it has run, as the runs declare them (forced when excited)."""
    rows = tables.frame_rows(inputs.metrics, campaign).values()
    kinds = {r["response_kind"] for r in rows if isinstance(r.get("response_kind"), str)}
    return kinds or {"forced" if r.excitation_hz else "free_decay" for r in campaign.runs}


def _number(context: dict[str, Any]) -> None:
    """Figure and table numbers in reading order (the template's section order)."""
    fig_no, tab_no = 0, 0
    for key in (
        "summary_tables",
        "cleaning_tables",
        "time_histories",
        "comparisons",
        "spectra",
        "length",
        "overlays",
        "error_tables",
        "study",
        "adaptive_items",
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


def _parts(
    inputs: ReportInputs,
    run_figs: list[sections.RunFigures],
    frames: dict[str, dict[str, Any]],
    kept: CampaignFigures | None,
) -> dict[str, Any]:
    """Every figure and table after the summary, each built on its own (see ``safely``);
    ``kept``: the campaign figures drawn in their own step, or None."""
    campaign, missing = inputs.campaign, inputs.missing
    if kept is None:
        figures: dict[str, Any] = {"spectra": None, "length": None}
        missing.append(
            "The spectra and the response against length are not drawn yet "
            f"(run `aptmd report {campaign.id}` or `aptmd run {campaign.id}`)."
        )
    else:
        figures = {"spectra": kept.spectra, "length": kept.length}
        missing.extend(kept.missing)
    parts = {
        **figures,
        "comparisons": sections.safely(
            missing, "comparison figure", sections.comparison_entry, campaign, run_figs
        ),
        "overlays": sections.safely(
            missing, "model-against-measurement figure", sections.overlay_entry, run_figs
        ),
        "error_tables": sections.safely(
            missing, "error table", details.error_table, inputs.errors,
            [r.id for r in campaign.runs], frames,
        ),
        "fit_tables": sections.safely(
            missing, "fitted-parameters table", details.fitted_table, inputs.fitted,
            campaign.stand,
        ),
    }  # fmt: skip
    out: dict[str, Any] = {key: [value] if value else [] for key, value in parts.items()}
    out["study"] = sections.safely(
        missing, "activation-study figures", study_view.study_entries, inputs
    )
    out["study"] = out["study"] or []
    if any(s.kind == "activation" for s in campaign.studies) and not out["study"]:
        missing.append(
            f"No activation-time study results yet (run `aptmd simulate {campaign.id}`)."
        )
    return out


def _utc(epoch: int, pattern: str) -> str | None:
    return datetime.fromtimestamp(epoch, UTC).strftime(pattern) if epoch else None


def build_context(campaign: Campaign, layout: Layout) -> dict[str, Any]:
    """The template context of a campaign's report, from the store: the tables, and the
    figures drawn ahead of it as files (:mod:`pipeline.report.figure_files`)."""
    inputs = load_inputs(campaign, layout)
    view = model_view.model_view(campaign, inputs.fitted, inputs.missing)
    kept = read_run_figures(campaign, layout)
    run_figs = []
    for item in inputs.runs:
        figures = kept.get(item.run.id)
        if figures is None and item.signal_path is not None:
            inputs.missing.append(
                f"The figures of run {item.run.id} are not drawn yet "
                f"(run `aptmd report {campaign.id}` or `aptmd run {campaign.id}`)."
            )
        inputs.missing.extend(figures.missing if figures else [])
        run_figs.append(figures or sections.RunFigures(item.run.id))
    frames = tables.frame_rows(inputs.metrics, campaign)
    parts = _parts(inputs, run_figs, frames, read_campaign_figures(campaign, layout))
    adaptive = adaptive_section(campaign, layout, inputs.missing)
    prov = details.provenance(inputs)
    epoch = source_date_epoch(inputs)
    origin = sections.campaign_origin(inputs)
    expected = headline.expected_table(campaign, inputs.metrics, origin)
    cleaned = sections.safely(
        inputs.missing, "outlier-filter table", cleaning_view.cleaning_table, inputs
    )
    virtual = sorted(rid for rid, o in run_origins(inputs).items() if o == "virtual stand")
    context = {
        "campaign": campaign,
        "data_time": _utc(epoch, "%Y-%m-%d %H:%M UTC"),
        "data_time_iso": _utc(epoch, "%Y-%m-%dT%H:%M:%SZ"),
        "source_date_epoch": epoch,
        "settings": _settings(campaign, inputs),
        "summary": _summary(campaign, inputs.metrics, view),
        "summary_tables": [headline.headline_table(campaign, inputs.metrics, origin)]
        + ([expected] if expected else []),
        "cleaning_tables": [cleaned] if cleaned else [],
        "origin": origin,
        "virtual_runs": virtual,
        "simulates": campaign.simulates,
        "has_lengths": bool(model_view.main_group(campaign)),
        "time_histories": [f for r in run_figs for f in (r.time_history, r.length) if f],
        **parts,
        "adaptive": adaptive,
        "adaptive_items": [item for view in adaptive for item in view.items],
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
    return context
