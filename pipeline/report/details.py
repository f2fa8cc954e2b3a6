"""The report's secondary tables: model-vs-experiment error per interval, fitted parameters,
warnings met in the pipeline, and provenance (versions, hashes, sources, solver).
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

from pipeline.report.tables import DASH, Cell, Table, num_cell, number, text_cell

_START = ("start_s", "t_start_s", "window_start_s", "interval_start_s", "t0_s")
_STOP = ("stop_s", "end_s", "t_end_s", "window_end_s", "interval_end_s", "t1_s")
_PCT = ("relative_error_pct", "error_pct", "amplitude_error_pct", "model_error_pct")
_FRACTION = ("relative_error", "error")


def _first(columns: Any, names: tuple[str, ...]) -> str | None:
    return next((n for n in names if n in columns), None)


def _error_values(errors: Any) -> tuple[Any, str | None, float]:
    pct = _first(errors.columns, _PCT)
    if pct is not None:
        return errors, pct, 1.0
    frac = _first(errors.columns, _FRACTION)
    return errors, frac, 100.0


def error_table(errors: Any, run_order: list[str]) -> Table | None:
    """Runs as rows, successive intervals as columns, the frame-amplitude error in percent."""
    if errors is None or "run" not in errors.columns or len(errors) == 0:
        return None
    errors, value_col, scale = _error_values(errors)
    if value_col is None:
        return None
    if "channel" in errors.columns and "role" in errors.columns:
        errors = errors[errors["role"] == "frame"]
    start, stop = _first(errors.columns, _START), _first(errors.columns, _STOP)
    order = [c for c in ("run", "interval", "window", start) if c and c in errors.columns]
    errors = errors.sort_values(order, kind="stable")
    spans: list[tuple[Any, Any]] = []
    by_run: dict[str, list[Any]] = {}
    for rec in errors.to_dict("records"):
        by_run.setdefault(str(rec["run"]), []).append(rec)
    rank = {rid: i for i, rid in enumerate(run_order)}
    by_run = dict(sorted(by_run.items(), key=lambda kv: (rank.get(kv[0], len(rank)), kv[0])))
    width = max(len(v) for v in by_run.values())
    first_run = max(by_run.values(), key=len)
    for rec in first_run:
        spans.append((rec.get(start) if start else None, rec.get(stop) if stop else None))
    columns = ["Run"] + [_span_title(i, a, b) for i, (a, b) in enumerate(spans)]
    rows = []
    for run_id, records in by_run.items():
        cells = [text_cell(run_id)]
        cells += [num_cell(number(r.get(value_col)), 1, scale) for r in records]
        cells += [Cell(DASH)] * (width - len(records))
        rows.append(cells)
    note = (
        "|A_sim − A_meas| / A_meas of the frame amplitude in successive intervals of each run, "
        "in percent."
    )
    return Table("errors", "Model-vs-experiment error per interval", columns, rows, note)


def _span_title(i: int, start: Any, stop: Any) -> str:
    a, b = number(start), number(stop)
    if a is None or b is None:
        return f"Interval {i + 1} (%)"
    return f"{a:g}–{b:g} s (%)"


def _fit_entries(doc: dict[str, Any]) -> list[tuple[str, Any, Any]]:
    params = doc.get("parameters")
    if isinstance(params, dict):
        out = []
        for name, entry in sorted(params.items()):
            if isinstance(entry, dict):
                sigma = entry.get(
                    "uncertainty", entry.get("std", entry.get("standard_uncertainty"))
                )
                out.append((name, entry.get("value"), sigma))
            else:
                out.append((name, entry, None))
        return out
    values = doc.get("values", {})
    sigmas = doc.get("uncertainties", doc.get("standard_uncertainties", {}))
    if not isinstance(values, dict):
        return []
    sigmas = sigmas if isinstance(sigmas, dict) else {}
    return [(name, values[name], sigmas.get(name)) for name in sorted(values)]


def fitted_table(doc: dict[str, Any] | None, stand: Any) -> Table | None:
    """Fitted parameters with their standard uncertainties, beside the campaign's values."""
    if not doc:
        return None
    entries = _fit_entries(doc)
    if not entries:
        return None
    nominal = asdict(stand)
    rows = []
    for name, value, sigma in entries:
        rows.append(
            [
                text_cell(name),
                Cell(_sig(value), number(value), True),
                Cell(_sig(sigma), number(sigma), True),
                Cell(_sig(nominal.get(name)), number(nominal.get(name)), True),
            ]
        )
    method = doc.get("method", "")
    runs = doc.get("runs", [])
    note = f"Method: {method}." if method else ""
    if isinstance(runs, list) and runs:
        note += f" Runs used: {', '.join(str(r) for r in runs)}."
    columns = ["Parameter", "Fitted value", "Standard uncertainty", "Campaign value"]
    return Table("fit", "Fitted stand parameters", columns, rows, note.strip())


def _sig(value: Any) -> str:
    x = number(value)
    return DASH if x is None else f"{x:.4g}"


def pipeline_warnings(inputs: Any, frames: dict[str, dict[str, Any]]) -> list[tuple[str, str]]:
    """(run, message) for every warning met on the way: recording, cleaning, simulation."""
    out: list[tuple[str, str]] = []
    for item in inputs.runs:
        rid = item.run.id
        meta = item.raw_meta or {}
        if meta.get("status") == "partial":
            out.append((rid, "partial run: the recording stopped before its planned end"))
        rate = meta.get("sample_rate_hz")
        if isinstance(rate, dict):
            req, act = number(rate.get("requested")), number(rate.get("actual"))
            if req is not None and act is not None and abs(req - act) > 1e-9 * req:
                out.append((rid, f"sample rate coerced from {req:g} Hz to {act:g} Hz"))
            elif req is not None and rate.get("actual") is None:
                out.append((rid, "irregular sampling (no single actual rate)"))
        for doc, stage in ((meta, "raw"), (item.clean_meta, "clean"), (item.sim_meta, "sim")):
            for text in (doc or {}).get("warnings", []) or []:
                out.append((rid, f"{stage}: {text}"))
        outliers = number(frames.get(rid, {}).get("outliers_total"))
        if outliers is None:
            outliers = _outliers(inputs.metrics, rid)
        if outliers:
            out.append((rid, f"{int(outliers)} outlier samples removed (all channels)"))
    return out


def _outliers(metrics: Any, run_id: str) -> float | None:
    if metrics is None or "outliers" not in metrics.columns or "run" not in metrics.columns:
        return None
    values = [number(v) for v in metrics.loc[metrics["run"] == run_id, "outliers"]]
    values = [v for v in values if v is not None]
    return sum(values) if values else None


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


def raw_files_table(inputs: Any) -> Table:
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
                text_cell(meta.get("status")),
            ]
        )
    columns = ["Run", "Raw file", "sha256", "Source", "Source sha256", "Start (UTC)", "Status"]
    return Table("raw-files", "Raw files", columns, rows)


_MODEL_KEYS = ("equations", "solver", "method", "hold", "tolerance", "nonlinear", "pendulum")


def solver_entries(inputs: Any) -> list[tuple[str, str]]:
    """The model settings recorded in the simulated runs' metadata (distinct values)."""
    seen: dict[str, list[str]] = {}
    for item in inputs.runs:
        meta = item.sim_meta or {}
        model = meta.get("model") if isinstance(meta.get("model"), dict) else meta
        for key in _MODEL_KEYS:
            if key in model and model[key] is not None:
                text = str(model[key])
                seen.setdefault(key, [])
                if text not in seen[key]:
                    seen[key].append(text)
    return [(key, ", ".join(values)) for key, values in seen.items()]


def provenance(inputs: Any) -> dict[str, Any]:
    campaign = inputs.campaign
    return {
        "versions": _versions(),
        "campaign_file": inputs.relative(campaign.path),
        "campaign_sha256": campaign.sha256,
        "raw_files": raw_files_table(inputs),
        "solver": solver_entries(inputs),
    }
