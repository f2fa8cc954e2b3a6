"""The report's secondary tables: model-vs-experiment error per interval, fitted parameters,
warnings met in the pipeline, and provenance (versions, hashes, sources, solver).
"""

from __future__ import annotations

import math
from dataclasses import asdict
from typing import TYPE_CHECKING, Any

from pipeline.report.tables import DASH, Cell, Table, num_cell, number, text_cell

if TYPE_CHECKING:
    import pandas as pd

    from pipeline.config_types import Stand
    from pipeline.report.inputs import ReportInputs


def _interval_rows(errors: pd.DataFrame | None) -> pd.DataFrame | None:
    """The per-interval rows of the process stage's error table (kind "interval")."""
    needed = {"run", "interval", "error_pct"}
    if errors is None or len(errors) == 0 or not needed <= set(errors.columns):
        return None
    if "kind" in errors.columns:
        errors = errors[errors["kind"] == "interval"]
    return errors.sort_values(["run", "interval"], kind="stable") if len(errors) else None


def error_table(
    errors: pd.DataFrame | None, run_order: list[str], frames: dict[str, Any]
) -> Table | None:
    """Runs as rows, successive intervals as columns (frame-amplitude error in percent), then
    the steady-state amplitude error and the waveform NRMSE from the metrics table."""
    rows_in = _interval_rows(errors)
    if rows_in is None:
        return None
    by_run: dict[str, list[dict[str, Any]]] = {}
    for rec in rows_in.to_dict("records"):
        by_run.setdefault(str(rec["run"]), []).append(rec)
    rank = {rid: i for i, rid in enumerate(run_order)}
    by_run = dict(sorted(by_run.items(), key=lambda kv: (rank.get(kv[0], len(rank)), kv[0])))
    width = max(len(v) for v in by_run.values())
    spans = {
        tuple((number(r.get("start_s")), number(r.get("end_s"))) for r in recs)
        for recs in by_run.values()
    }
    shared = next(iter(spans)) if len(spans) == 1 else None
    columns = ["Run"] + [
        _span_title(i, *(shared[i] if shared else (None, None))) for i in range(width)
    ]
    columns += ["Steady amplitude (%)", "Waveform NRMSE (%)"]
    rows = []
    for run_id, records in by_run.items():
        cells = [text_cell(run_id)]
        cells += [num_cell(r.get("error_pct"), 1) for r in records]
        cells += [Cell(DASH)] * (width - len(records))
        frame = frames.get(run_id, {})
        cells += [
            num_cell(frame.get("model_error_pct"), 1),
            num_cell(frame.get("model_nrmse_pct"), 1),
        ]
        rows.append(cells)
    note = (
        "|A_sim − A_meas| / A_meas of the frame amplitude (median per-cycle peak) in successive "
        "intervals of each run, in percent; then the same error over the steady window and the "
        "normalised RMS error of the waveforms there (simulation aligned on the table signal)."
    )
    if shared is None:
        note += " The runs differ in length, so the intervals differ too."
    return Table("errors", "Model-vs-experiment error", columns, rows, note)


def _span_title(i: int, start: object, stop: object) -> str:
    a, b = number(start), number(stop)
    if a is None or b is None:
        return f"Interval {i + 1} (%)"
    return f"{a:g}–{b:g} s (%)"


def _fit_entries(doc: dict[str, Any]) -> list[tuple[str, Any, Any]]:
    """(name, value, standard uncertainty) of each fitted parameter, then derived quantities.

    The fit stage's document (schema ``aptmd-fitted-parameters/1``) holds the whole parameter
    set under ``stand``, the names fitted under ``fitted``, their standard uncertainties under
    ``uncertainty`` and derived quantities as ``{"value", "std"}`` under ``derived``.
    """
    stand, sigmas, derived = (_table_of(doc, key) for key in ("stand", "uncertainty", "derived"))
    listed = doc.get("fitted")
    fitted = listed if isinstance(listed, list) else sorted(sigmas)
    out = [(str(k), stand.get(k), sigmas.get(k)) for k in fitted if k in stand]
    for name, entry in derived.items():
        if isinstance(entry, dict):
            out.append((f"{name} (derived)", entry.get("value"), entry.get("std")))
    return out


def _table_of(doc: dict[str, Any], key: str) -> dict[str, Any]:
    """A table of the document (empty when absent or not a table)."""
    value = doc.get(key)
    return value if isinstance(value, dict) else {}


def fitted_table(doc: dict[str, Any] | None, stand: Stand | None) -> Table | None:
    """Fitted parameters with their standard uncertainties, beside the campaign's values (a
    dash where the campaign declares no ``[stand]``)."""
    if not doc:
        return None
    entries = _fit_entries(doc)
    if not entries:
        return None
    nominal = asdict(stand) if stand is not None else {}
    rows = []
    for name, value, sigma in entries:
        value_text, sigma_text = with_uncertainty(value, sigma)
        rows.append(
            [
                text_cell(name),
                Cell(value_text, number(value), True),
                Cell(sigma_text, number(sigma), True),
                Cell(_sig(nominal.get(name)), number(nominal.get(name)), True),
            ]
        )
    method = doc.get("method", "")
    runs = doc.get("runs_used", [])
    note = f"Method: {method}" + (f", on the {doc['data']}" if doc.get("data") else "") + "."
    if isinstance(runs, list) and runs:
        note += f" Runs used: {', '.join(str(r) for r in runs)}."
    if isinstance(doc.get("uncertainty_note"), str):
        note += f" Uncertainties: {doc['uncertainty_note']}."
    columns = ["Parameter", "Fitted value", "Standard uncertainty", "Campaign value"]
    return Table("fit", "Fitted stand parameters", columns, rows, note.strip())


def with_uncertainty(value: object, sigma: object) -> tuple[str, str]:
    """A value and its standard uncertainty as written in measurement reports: the
    uncertainty to two significant digits, the value to the same last decimal place
    (690.8780 and 0.0038; 3.54315e-04 and 2.8e-08)."""
    x, u = number(value), number(sigma)
    if x is None or u is None or u <= 0:
        return _sig(value), _sig(sigma)
    exponent = math.floor(math.log10(u)) - 1  # the place of the uncertainty's second digit
    if exponent < -5 or exponent > 3:
        u_text = f"{u:.1e}"
    else:
        u_text = f"{round(u, -exponent):.{max(0, -exponent)}f}"
    if x != 0 and (abs(x) < 1e-3 or abs(x) >= 1e6):
        digits = max(0, math.floor(math.log10(abs(x))) - exponent)
        return f"{x:.{digits}e}", u_text
    return f"{round(x, -exponent):.{max(0, -exponent)}f}", u_text


def _sig(value: object) -> str:
    x = number(value)
    return DASH if x is None else f"{x:.4g}"


def pipeline_warnings(
    inputs: ReportInputs, frames: dict[str, dict[str, Any]]
) -> list[dict[str, Any]]:
    """The warnings met on the way, one entry per run and stage (recording, or ingest for a
    foreign file; cleaning, simulation, processing), in campaign order: ``{"run", "stage",
    "messages": [(text, count)]}``. A message shown for an earlier stage of the run is not
    repeated; one met several times in a stage is shown once with its count."""
    from pipeline.stages.process_tables import WARNING_SEPARATOR

    out: list[dict[str, Any]] = []
    for item in inputs.runs:
        rid = item.run.id
        raw_meta = item.raw_meta or {}
        first = "ingest" if _ingested(raw_meta) else "recording"
        stages = [(first, _recording_warnings(raw_meta))]
        for doc, stage in ((item.raw_meta, first), (item.clean_meta, "cleaning"),
                           (item.sim_meta, "simulation")):  # fmt: skip
            stages.append((stage, [str(w) for w in (doc or {}).get("warnings", []) or []]))
        processing = frames.get(rid, {}).get("warnings")
        if isinstance(processing, str) and processing:
            stages.append(("processing", processing.split(WARNING_SEPARATOR)))
        seen: set[str] = set()
        groups: dict[str, dict[str, int]] = {}
        for stage, messages in stages:
            counts = groups.setdefault(stage, {})
            for text in messages:
                if text in seen and text not in counts:
                    continue  # shown for an earlier stage
                seen.add(text)
                counts[text] = counts.get(text, 0) + 1
        for stage, counts in groups.items():
            if counts:
                out.append({"run": rid, "stage": stage, "messages": list(counts.items())})
    return out


def _ingested(meta: dict[str, Any]) -> bool:
    source = meta.get("source")
    return isinstance(source, dict) and source.get("kind") == "ingest"


def _recording_warnings(meta: dict[str, Any]) -> list[str]:
    """What the raw run's metadata says beyond its warnings: a partial run, a sample rate other
    than the one asked for (a driver's coercion) or than the one a foreign file's header
    declares (its time column's is used), irregular sampling."""
    out = []
    ingested = _ingested(meta)
    said = [str(w) for w in meta.get("warnings") or []]  # the readers' own words: not repeated
    if meta.get("status") == "partial" and not (ingested and any("partial" in w for w in said)):
        out.append(
            "partial run: the source file is truncated"
            if ingested
            else "partial run: the recording stopped before its planned end"
        )
    rate = meta.get("sample_rate_hz")
    if isinstance(rate, dict):
        req, act = number(rate.get("requested")), number(rate.get("actual"))
        if req is not None and act is not None and abs(req - act) > 1e-9 * req:
            if not ingested:
                out.append(f"sample rate coerced from {req:g} Hz to {act:g} Hz")
            elif not any(f"{req:.6g} Hz" in w for w in said):  # e.g. the LVM's Delta_X
                out.append(
                    f"the file's header gives {req:.6g} Hz; the time column's {act:.6g} Hz is used"
                )
        elif req is not None and rate.get("actual") is None:
            out.append("irregular sampling (no single actual rate)")
    return out


def _versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    from pipeline.store import package_versions

    out = dict(package_versions())
    for name in ("matplotlib", "jinja2", "weasyprint"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            continue
    return dict(sorted(out.items()))


def raw_files_table(inputs: ReportInputs) -> Table:
    """Each raw file with its sha256 and where it came from."""
    rows = []
    for item in inputs.runs:
        meta = item.raw_meta or {}
        source = meta.get("source") or {}
        origin = str(source.get("kind", DASH))
        if source.get("file"):
            origin += f": {source['file']}"
        rows.append(
            [
                text_cell(item.run.id),
                text_cell(inputs.relative(item.raw_path) if item.has_raw else "not recorded"),
                Cell(item.raw_sha256 or DASH, css="hash"),
                text_cell(origin if item.has_raw else None),
                Cell(str(source.get("sha256") or DASH), css="hash"),
                text_cell(meta.get("start_time")),
                _rate_cell(meta) if item.has_raw else Cell(DASH),
                text_cell(meta.get("status")),
            ]
        )
    columns = [
        "Run", "Raw file", "sha256", "Source", "Source sha256", "Start (UTC)", "Rate (Hz)",
        "Status",
    ]  # fmt: skip
    return Table("raw-files", "Raw files", columns, rows)


def _rate_cell(meta: dict[str, Any]) -> Cell:
    rate = meta.get("sample_rate_hz")
    actual = number(rate.get("actual")) if isinstance(rate, dict) else number(rate)
    return Cell(f"{actual:g}", actual, True) if actual is not None else Cell("irregular")


_MODEL_KEYS = ("equations", "solver", "method", "hold", "tolerance", "nonlinear", "pendulum")


def solver_entries(inputs: ReportInputs) -> list[tuple[str, str]]:
    """The model settings recorded in the simulated runs' metadata (distinct values)."""
    seen: dict[str, list[str]] = {}
    for item in inputs.runs:
        meta = item.sim_meta or {}
        settings = meta.get("model")
        model = dict(settings if isinstance(settings, dict) else meta)
        origin = meta.get("parameters_source")
        if isinstance(origin, dict) and origin.get("source"):
            model["parameters"] = origin["source"]
        for key in (*_MODEL_KEYS, "parameters"):
            if key in model and model[key] is not None and not isinstance(model[key], dict):
                text = str(model[key])
                seen.setdefault(key, [])
                if text not in seen[key]:
                    seen[key].append(text)
    return [(key, ", ".join(values)) for key, values in seen.items()]


def provenance(inputs: ReportInputs) -> dict[str, Any]:
    campaign = inputs.campaign
    return {
        "versions": _versions(),
        "campaign_file": campaign.path.name,
        "campaign_sha256": campaign.sha256,
        "raw_files": raw_files_table(inputs),
        "solver": solver_entries(inputs),
    }
