"""The HTML report: its tables hold the metrics table's numbers, its figures have labelled axes
with units, hostile campaign text is escaped, nothing is loaded from outside, missing pieces are
stated, and rendering twice gives the same bytes."""

from __future__ import annotations

import math
import re
from html.parser import HTMLParser
from pathlib import Path

import pytest
from conftest import CAMPAIGN_TOML, write_campaign
from test_report_fixtures import (  # noqa: F401
    FRAME_AMPLITUDE,
    STUDY_TOML,
    build_store,
    drawn_context,
    metrics_frame,
    shared_context,
    shared_html,
    shared_store,
    store,
    write_raw,
)
from typer.testing import CliRunner

from pipeline.cli import app
from pipeline.report.render import render_html
from pipeline.stages.report import report_campaign


class TableParser(HTMLParser):
    """Collects every table's rows as lists of (text, data-value) pairs, keyed by table id."""

    def __init__(self) -> None:
        super().__init__()
        self.tables: dict[str, list[list[tuple[str, str | None]]]] = {}
        self._table: str | None = None
        self._cell: list[str] | None = None
        self._value: str | None = None

    def handle_starttag(self, tag: str, attrs: list) -> None:
        attrs = dict(attrs)
        if tag == "table":
            self._table = attrs.get("id")
            self.tables[self._table] = []
        elif tag == "tr" and self._table:
            self.tables[self._table].append([])
        elif tag in ("td", "th") and self._table:
            self._cell, self._value = [], attrs.get("data-value")

    def handle_endtag(self, tag: str) -> None:
        if tag in ("td", "th") and self._cell is not None and self._table:
            self.tables[self._table][-1].append(("".join(self._cell).strip(), self._value))
            self._cell = None
        elif tag == "table":
            self._table = None

    def handle_data(self, data: str) -> None:
        if self._cell is not None:
            self._cell.append(data)


def tables_of(html: str) -> dict[str, list[list[tuple[str, str | None]]]]:
    parser = TableParser()
    parser.feed(html)
    return parser.tables


def test_headline_table_holds_the_metrics_numbers(shared_store, shared_html) -> None:  # noqa: F811
    campaign, _ = shared_store
    rows = tables_of(shared_html)["table-headline"]
    header, body = [c[0] for c in rows[0]], rows[1:]
    assert [r[0][0] for r in body] == [r.id for r in campaign.runs]
    metrics = metrics_frame(campaign)
    frame = metrics[metrics["role"] == "frame"].set_index("run")
    table = metrics[metrics["role"] == "table"].set_index("run")
    columns = {
        "Peak frame accel. (m/s²)": (frame, "peak_m_s2", 2),
        "Steady frame amplitude (m/s²)": (frame, "steady_amplitude_m_s2", 2),
        "Steady reduction (%)": (frame, "reduction_steady_pct", 1),
        "Peak reduction (%)": (frame, "reduction_peak_pct", 1),
        "Settling time (s)": (frame, "settling_time_s", 2),
        "Model error (%)": (frame, "model_error_pct", 1),
        "Excitation, measured (Hz)": (table, "excitation_hz_measured", 3),
    }
    for title, (source, column, digits) in columns.items():
        i = header.index(title)
        for row in body:
            expected = source.loc[row[0][0], column]
            text, value = row[i]
            if isinstance(expected, float) and math.isnan(expected):
                assert (text, value) == ("–", None), (title, row[0][0])
            else:
                assert float(value) == pytest.approx(expected, rel=1e-12), (title, row[0][0])
                assert text == f"{expected:.{digits}f}"


def test_summary_states_best_length_reduction_transient_and_model_error(shared_html) -> None:  # noqa: F811
    reduction = 100 * (1 - FRAME_AMPLITUDE["l020"] / FRAME_AMPLITUDE["ref"])
    text = re.sub(r"<[^>]+>", "", shared_html)
    assert "Best tuned length at 5.00 Hz: 2.0 cm" in text
    assert f"by {reduction:.1f} %" in text
    assert "settles within 0.47 s" in text  # the fixture's l020 settling time 0.4667 s
    assert "error median 4.8 %" in text  # frame model errors 4.321 and 5.321


def test_every_figure_has_labelled_axes_with_units(shared_context) -> None:  # noqa: F811
    context = shared_context
    entries = [
        e
        for key in ("time_histories", "spectra", "length", "overlays", "study")
        for e in context[key]
    ]
    assert len(entries) == 7  # 2 time histories, spectra, length, overlays, study x 2
    for entry in entries:
        assert entry.axis_labels, entry.key
        for xlabel, ylabel in entry.axis_labels:
            for label in (xlabel, ylabel):
                units = r"s|Hz|cm|m/s²|\(m/s²\)²/Hz|%|-"
                assert re.search(rf"\(({units})\)$", label), (entry.key, label)
            assert xlabel in entry.svg and ylabel in entry.svg


def test_figures_and_tables_are_numbered_in_reading_order(shared_html) -> None:  # noqa: F811
    html = shared_html
    figures = [
        int(n)
        for n in re.findall(
            r'<figure id="[^"]+" class="figure(?: rows)?" data-number="(\d+)"', html
        )
    ]
    tables = [int(n) for n in re.findall(r'<table id="[^"]+" data-number="(\d+)"', html)]
    assert figures == list(range(1, len(figures) + 1)) and len(figures) == 8
    assert tables == list(range(1, len(tables) + 1)) and len(tables) >= 3
    for n in figures:
        assert f"Figure {n}." in html


def test_error_table_lists_each_interval_in_campaign_order(shared_html) -> None:  # noqa: F811
    rows = tables_of(shared_html)["table-errors"]
    assert [c[0] for c in rows[0]] == [
        "Run", "0–1 s (%)", "1–2 s (%)", "2–3 s (%)", "3–4 s (%)",
        "Steady amplitude (%)", "Waveform NRMSE (%)",
    ]  # fmt: skip
    assert [c[0] for c in rows[1]] == ["ref", "2.0", "2.5", "3.0", "3.5", "4.3", "7.5"]
    assert [c[0] for c in rows[2]] == ["l020", "3.0", "3.5", "4.0", "4.5", "5.3", "8.5"]


def test_html_is_self_contained(shared_html) -> None:  # noqa: F811
    html = shared_html
    without_namespaces = re.sub(r'xmlns(:\w+)?="http://www\.w3\.org/[^"]*"', "", html)
    assert "http://" not in without_namespaces and "https://" not in without_namespaces
    assert not re.search(r"<(script|link|img|iframe|object)\b", html)
    assert "@import" not in html and "url(http" not in html
    assert html.count("<svg") == 9 and "<style>" in html  # 8 figures, one of them in 2 rows


HOSTILE = '<script>alert("x")</script> & <img src=x onerror=alert(1)> $5 {{ 7*7 }}'


def test_hostile_campaign_text_is_escaped(tmp_path: Path) -> None:
    text = CAMPAIGN_TOML.replace('notes = "a <b>note</b>"', f"notes = '{HOSTILE}'")
    text = text.replace('label = "l = 2 cm"', "label = '<b onmouseover=alert(2)>l</b> $x$'")
    path = write_campaign(tmp_path, text)
    campaign, layout = build_store(path)
    html = render_html(drawn_context(campaign, layout))
    assert "<script" not in html and "<img" not in html and "<b onmouseover" not in html
    assert "&lt;script&gt;alert(&#34;x&#34;)&lt;/script&gt; &amp; &lt;img src=x" in html
    assert "{{ 7*7 }}" in html  # shown as typed, not evaluated
    assert "&lt;b onmouseover=alert(2)&gt;l&lt;/b&gt;" in html


def test_report_without_any_data_renders_and_says_what_is_missing(tmp_path: Path) -> None:
    path = write_campaign(tmp_path, CAMPAIGN_TOML + STUDY_TOML)
    campaign, layout = build_store(path, raw=False, tables=False)
    html = render_html(drawn_context(campaign, layout))
    text = re.sub(r"<[^>]+>", "", html)
    assert "What this report lacks" in text
    assert "Run ref: no recording in raw/ yet." in text
    assert "No metrics table yet (run `aptmd process demo`)." in text
    assert "No reduction against a reference: the runs are not processed." in text
    assert "No activation-time study results yet (run `aptmd simulate demo`)." in text
    assert "<svg" in html  # the model's curves need no measurement


def test_report_without_simulation_or_reference_states_it(tmp_path: Path) -> None:
    text = CAMPAIGN_TOML.replace('reference = "ref"\n', "")
    campaign, layout = build_store(write_campaign(tmp_path, text), sim=False)
    html = render_html(drawn_context(campaign, layout))
    plain = re.sub(r"<[^>]+>", "", html)
    assert "Run l020: no simulated matching case yet." in plain
    assert "No simulated matching cases of recorded runs yet." in plain
    assert 'id="fig-ov-' not in html


def test_partial_run_and_rate_coercion_are_warned(store) -> None:  # noqa: F811
    campaign, layout = store
    write_raw(
        layout,
        campaign,
        campaign.run("l020"),
        status="partial",
        duration_s=2.5,
        warnings=["clipping on frame at 3 samples"],
    )
    html = render_html(drawn_context(campaign, layout))
    plain = re.sub(r"<[^>]+>", "", html)
    assert "Run l020: the recording is partial." in plain
    # one bullet per run and stage, its messages a list in it
    assert re.search(r"l020, recording \(2\):\s*partial run: the recording stopped before its "
                     r"planned end\s+clipping on frame at 3 samples", plain)  # fmt: skip
    assert re.search(r"<li>partial run: the recording stopped before its planned end</li>"
                     r"\s*<li>clipping on frame at 3 samples</li>", html)  # fmt: skip
    assert "l020, cleaning" not in plain  # the cleaned run repeats it: shown once
    assert re.search(r"ref, processing( \(\d+\))?:\s*[^\n]*steady window shorter than asked", plain)
    # flagged samples are no warning by themselves: the settings say what noise alone gives
    assert "outlier samples" not in plain
    # the cleaning specs stored in the clean files, not recomputed
    assert re.search(r"Outlier filter\s*applied to \d+ of \d+ channels; rolling median over "
                     r"\d+ samples \(outlier_window_s = [\d.]+ s\); a sample is replaced",
                     plain)  # fmt: skip


def test_rendering_twice_gives_identical_html(shared_store, shared_html) -> None:  # noqa: F811
    campaign, layout = shared_store
    written = report_campaign(campaign, layout, "html")[0].read_bytes()
    assert written == shared_html.encode("utf-8")  # a fresh build, byte for byte


def test_cli_writes_and_prints_paths(shared_store) -> None:  # noqa: F811
    _, layout = shared_store
    runner = CliRunner()
    result = runner.invoke(app, ["--root", str(layout.root), "report", "demo", "--format", "html"])
    assert result.exit_code == 0, result.output
    assert result.output.strip() == str(layout.report_html("demo"))
    assert layout.report_html("demo").read_text().startswith("<!DOCTYPE html>")


def test_cli_rejects_bad_format_and_unknown_campaign(shared_store) -> None:  # noqa: F811
    _, layout = shared_store
    runner = CliRunner()
    bad = runner.invoke(app, ["--root", str(layout.root), "report", "demo", "--format", "doc"])
    assert bad.exit_code == 2
    missing = runner.invoke(app, ["--root", str(layout.root), "report", "nope"])
    assert missing.exit_code == 1
    assert missing.output.startswith("Error: ") and "not found" in missing.output


def test_fitted_parameters_are_tabled_and_drive_the_model_curves(tmp_path: Path) -> None:
    campaign, layout = build_store(write_campaign(tmp_path), fitted=True)
    html = render_html(drawn_context(campaign, layout))
    rows = {r[0][0]: [c[0] for c in r[1:]] for r in tables_of(html)["table-fit"][1:]}
    assert rows["frame_stiffness_n_per_m"] == ["701.5", "3.2", "690.9"]
    assert rows["frame_damping_n_s_per_m"] == ["1.810", "0.070", "1.759"]
    assert rows["frame_frequency_hz (derived)"][:2] == ["5.038", "0.011"]
    mu = 0.1 / 0.7
    design_cm = 100 * 9.81 * (1 + mu) ** 2 * 0.7 / 701.5  # Den Hartog with the fitted k
    plain = re.sub(r"<[^>]+>", "", html)
    assert f"the fitted stand parameters): {design_cm:.2f} cm" in plain
    assert "Runs used: l020, ref." in plain


@pytest.mark.parametrize(
    ("value", "sigma", "shown"),
    [
        (690.878012, 0.003825, ("690.8780", "0.0038")),
        (3.54315e-4, 2.846e-8, ("3.54315e-04", "2.8e-08")),
        (12345.0, 1234.0, ("12300", "1200")),
        (1.0, None, ("1", "–")),
    ],
)
def test_a_fitted_value_is_written_to_the_precision_of_its_uncertainty(
    value: float, sigma: float | None, shown: tuple[str, str]
) -> None:
    from pipeline.report.details import with_uncertainty

    assert with_uncertainty(value, sigma) == shown


def test_the_fitted_table_says_when_its_uncertainties_are_lower_bounds(tmp_path: Path) -> None:
    import json

    campaign, layout = build_store(write_campaign(tmp_path), fitted=True)
    path = layout.fitted_parameters(campaign.id)
    doc = json.loads(path.read_text())
    doc["uncertainty_note"] = "lower bounds: they leave out the table noise"
    path.write_text(json.dumps(doc))
    plain = re.sub(r"<[^>]+>", "", render_html(drawn_context(campaign, layout)))
    assert "Uncertainties: lower bounds: they leave out the table noise." in plain


def test_the_fitted_table_of_a_campaign_without_a_stand_shows_the_fitted_values() -> None:
    from pipeline.report.details import fitted_table

    doc = {"stand": {"frame_mass_kg": 2.5}, "uncertainty": {"frame_mass_kg": 0.01}}
    table = fitted_table(doc, None)  # [stand] removed from the campaign after the fit
    assert table is not None
    assert [c.text for c in table.rows[0]] == ["frame_mass_kg", "2.500", "0.010", "–"]


def test_sample_rate_coercion_is_warned(store) -> None:  # noqa: F811
    from pipeline.store import read_raw_run, write_run

    campaign, layout = store
    path = layout.raw_run(campaign.id, "ref")
    raw = read_raw_run(path)
    raw.meta["sample_rate_hz"] = {"requested": 1024.0, "actual": 1000.0}
    write_run(path, raw.time_s, raw.channels, raw.channel_meta, raw.meta, replace=True)
    plain = re.sub(r"<[^>]+>", "", render_html(drawn_context(campaign, layout)))
    assert re.search(r"ref, recording:\s*sample rate coerced from 1024 Hz to 1000 Hz", plain)


def test_an_ingested_files_rate_is_said_in_its_own_words(store) -> None:  # noqa: F811
    """A foreign file's header rate is no driver's coercion: its warnings are the "ingest"
    group's, and they say which rate is used."""
    from html import unescape

    from pipeline.report.details import _recording_warnings
    from pipeline.store import read_raw_run, write_run

    campaign, layout = store
    path = layout.raw_run(campaign.id, "ref")
    raw = read_raw_run(path)
    raw.meta["sample_rate_hz"] = {"requested": 1706.4846416382252, "actual": 1652.892561983471}
    raw.meta["source"] = {"kind": "ingest", "file": "shaker.lvm", "format": "lvm"}
    write_run(path, raw.time_s, raw.channels, raw.channel_meta, raw.meta, replace=True)
    html = render_html(drawn_context(campaign, layout))
    plain = unescape(re.sub(r"<[^>]+>", "", html))
    said = "the file's header gives 1706.48 Hz; the time column's 1652.89 Hz is used"
    assert re.search(r"ref, ingest:\s*" + re.escape(said), plain)
    assert "coerced" not in plain and "ref, recording" not in plain
    lvm = (
        "frame: the header's Delta_X gives 1706.48 Hz but the time column steps at 1652.89 Hz; "
        "the time column is trusted"
    )
    assert _recording_warnings({**raw.meta, "warnings": [lvm]}) == []  # not said twice


def test_activation_study_shows_each_activation_time(shared_context) -> None:  # noqa: F811
    study = shared_context["study"]
    assert [e.key for e in study] == ["study-th", "study-spectra"]
    for entry in study:
        assert "t0 = 0 s" in entry.svg and "t0 = 2 s" in entry.svg
    assert "dashed: the activation time t0" in study[0].caption


def test_report_does_not_depend_on_where_the_project_lives(store, tmp_path: Path) -> None:  # noqa: F811
    import shutil

    from pipeline.config import load_campaign
    from pipeline.layout import Layout

    campaign, layout = store
    moved = tmp_path / "elsewhere" / "project"
    shutil.copytree(layout.root, moved)
    html = render_html(drawn_context(campaign, layout))
    other = load_campaign(moved / "campaigns" / "demo.toml")
    assert render_html(drawn_context(other, Layout(moved))) == html
    assert str(layout.root) not in html


def test_a_failing_part_is_stated_and_the_rest_renders(shared_store, monkeypatch) -> None:  # noqa: F811
    from pipeline.report import sections

    def broken(*args, **kwargs):
        raise ValueError("no such window")

    monkeypatch.setattr(sections, "overlay_entry", broken)
    campaign, layout = shared_store
    html = render_html(drawn_context(campaign, layout))
    plain = re.sub(r"<[^>]+>", "", html)
    assert (
        "The model-against-measurement figure could not be made (ValueError: no such window)."
        in plain
    )
    assert 'id="fig-spectra"' in html and 'id="table-headline"' in html


def test_source_date_epoch_overrides_the_recorded_time(shared_store, monkeypatch) -> None:  # noqa: F811
    from pipeline.report.inputs import load_inputs, source_date_epoch

    inputs = load_inputs(*shared_store)
    monkeypatch.delenv("SOURCE_DATE_EPOCH", raising=False)
    assert source_date_epoch(inputs) == 1741083630  # the fixture's start time, 2025-03-04T10:20:30Z
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")
    assert source_date_epoch(inputs) == 1700000000


def test_a_damaged_table_stops_the_report(store) -> None:  # noqa: F811
    """Stated inside a report, a damaged table is a hole a reader may not notice: refused."""
    from pipeline.errors import DataError

    campaign, layout = store
    path = layout.metrics(campaign.id)
    path.write_bytes(b"PAR1 not really parquet")
    with pytest.raises(DataError, match=f"{re.escape(str(path))}: damaged metrics table"):
        drawn_context(campaign, layout)


def test_raw_hashes_come_from_the_manifest_while_the_file_is_unchanged(
    store,  # noqa: F811
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The provenance table's SHA-256 of each raw run: what `aptmd run` recorded in the
    manifest for the file's size and modification time, without reading the file again; once
    the file changes, read again."""
    import hashlib
    import os

    from pipeline import incremental
    from pipeline.incremental import Manifest
    from pipeline.report.inputs import load_inputs

    campaign, layout = store
    manifest = Manifest(layout.manifest(campaign.id))
    raws = [layout.raw_run(campaign.id, run.id) for run in campaign.runs]
    for raw in raws:
        manifest.file_hash(raw)
    manifest.save()
    real = {raw: hashlib.sha256(raw.read_bytes()).hexdigest() for raw in raws}

    def no_reading(path: Path) -> str:
        raise AssertionError(f"{path} was read again")

    monkeypatch.setattr(incremental, "sha256_file", no_reading)
    assert {item.raw_path: item.raw_sha256 for item in load_inputs(campaign, layout).runs} == real
    read = []
    monkeypatch.setattr(incremental, "sha256_file", lambda path: read.append(path) or "new")
    changed = raws[0]
    os.utime(changed, ns=(0, changed.stat().st_mtime_ns + 1))  # touched: maybe rewritten
    hashes = [item.raw_sha256 for item in load_inputs(campaign, layout).runs]
    assert read == [changed] and hashes == ["new", *(real[raw] for raw in raws[1:])]


def test_a_dollar_in_a_label_shows_as_typed_in_captions(tmp_path: Path) -> None:
    """Captions are HTML text, not matplotlib text: '$' needs no escape there."""
    text = CAMPAIGN_TOML.replace('label = "l = 2 cm"', 'label = "l = 2 cm, $5 cable"')
    campaign, layout = build_store(write_campaign(tmp_path, text))
    html = render_html(drawn_context(campaign, layout))
    captions = re.findall(r"<figcaption[^>]*>(.*?)</figcaption>", html, flags=re.S)
    assert any("Run l020 (l = 2 cm, $5 cable)" in c for c in captions), captions
    assert not any(r"\$" in c for c in captions)
