"""Reports that state only what the data supports: foreign recordings without a stand or an
acquisition, free-decay headlines, grouped warnings, virtual-stand labels, expected values."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import CAMPAIGN_TOML, REAL_DATA, write_campaign
from test_report_fixtures import (  # noqa: F401
    drawn_context,
    shared_context,
    shared_html,
    shared_store,
)
from test_report_html import tables_of
from typer.testing import CliRunner

from pipeline.cli import app
from pipeline.config import load_campaign
from pipeline.layout import Layout
from pipeline.report.headline import headline_reduction
from pipeline.report.render import render_html
from pipeline.store import write_run, write_table

REPO = Path(__file__).resolve().parents[1]
IITGN = REPO / "campaigns" / "iitgn-free-decay.toml"


def plain(html: str) -> str:
    import html as markup

    return re.sub(r"\s+", " ", markup.unescape(re.sub(r"<[^>]+>", " ", html)))


@pytest.mark.parametrize(
    ("row", "expected"),
    [
        ({"reduction_steady_pct": 60.0, "reduction_peak_pct": 50.0}, ("steady amplitude", 60.0)),
        ({"reduction_steady_pct": math.nan, "reduction_peak_pct": 25.5}, ("peak", 25.5)),
        ({"response_kind": "free_decay", "damping_change_pct": 120.0,
          "reduction_settling_pct": 40.0, "reduction_peak_pct": 25.5}, ("damping ratio", 120.0)),
        ({"response_kind": "free_decay", "damping_change_pct": math.nan,
          "reduction_settling_pct": 40.0, "reduction_peak_pct": 25.5}, ("settling time", 40.0)),
        ({"response_kind": "free_decay", "reduction_peak_pct": 25.5}, ("peak", 25.5)),
        ({"response_kind": "forced", "damping_change_pct": 120.0}, None),
        ({}, None),
    ],
)  # fmt: skip
def test_the_headline_falls_back_in_order(row: dict, expected: tuple | None) -> None:
    head = headline_reduction(row)
    assert (None if head is None else (head.basis, head.value_pct)) == expected


FOREIGN = """\
[campaign]
id = "decay"
title = "Free decays"

[[runs]]
id = "without"
label = "without TMD"
source = "without.csv"
columns = { frame = "a" }

[[runs]]
id = "with"
label = "with TMD"
reference = "without"
source = "with.csv"
columns = { frame = "a" }
"""


def _decay_store(tmp_path: Path) -> tuple:
    """A foreign free-decay campaign: raw runs of damped sines and a metrics table with the
    free-decay columns (built here, as the process stage writes them)."""
    campaign = load_campaign(write_campaign(tmp_path, FOREIGN, "decay"))
    layout = Layout(tmp_path)
    t = np.arange(0, 8, 0.01)
    for run, zeta in (("without", 0.02), ("with", 0.05)):
        a = np.exp(-zeta * 2 * np.pi * 3 * t) * np.sin(2 * np.pi * 3 * t)
        meta = {"campaign": "decay", "run": run, "status": "complete",
                "source": {"kind": "ingest", "file": f"{run}.csv"},
                "sample_rate_hz": {"requested": 100.0, "actual": 100.0}}  # fmt: skip
        path = layout.raw_run("decay", run)
        path.parent.mkdir(parents=True, exist_ok=True)
        write_run(path, t, {"frame": a}, {"frame": {"unit": "m/s^2", "role": "frame"}}, meta)
    rows = []
    for run, zeta, peak in (("without", 0.02, 1.0333), ("with", 0.05, 0.7699)):
        rows.append({
            "run": run, "channel": "frame", "role": "frame", "sample_rate_hz": 100.0,
            "peak_m_s2": peak, "steady_amplitude_m_s2": math.nan,
            "reference": "without" if run == "with" else None,
            "reduction_peak_pct": 25.49 if run == "with" else math.nan,
            "reduction_steady_pct": math.nan, "response_kind": "free_decay",
            "natural_frequency_hz": 3.05, "natural_frequency_hz_std": 0.01,
            "damping_ratio_logdec": zeta, "damping_ratio_logdec_std": 0.001,
            "damping_ratio_envelope": zeta * 1.01, "damping_ratio_envelope_std": 0.002,
            "settling_time_s": 5.0 if run == "without" else 2.0,
            "settling_time_resolution_s": 0.05,
            "damping_change_pct": 150.0 if run == "with" else math.nan,
            "reduction_settling_pct": 60.0 if run == "with" else math.nan,
            "warnings": "irregular sampling: resampled; by linear interpolation | frame: envelope: "
            "6.2 samples per cycle | frame: envelope: 6.2 samples per cycle",
        })  # fmt: skip
    metrics = pd.DataFrame(rows)
    write_table(layout.metrics("decay"), metrics, {"campaign": "decay"})
    return campaign, layout, metrics


def test_a_free_decay_report_states_damping_and_agrees_with_table_1(tmp_path: Path) -> None:
    campaign, layout, _ = _decay_store(tmp_path)
    html = render_html(drawn_context(campaign, layout))
    text = plain(html)
    assert "it raises the frame's damping ratio by 150.0 %" in text
    assert "by 150.0 % (ζ 0.0202 → 0.0505, envelope fit)" in text
    assert "its settling time falls by 60.0 %; its peak falls by 25.5 %" in text
    rows = tables_of(html)["table-headline"]
    header = [c[0] for c in rows[0]]
    for title in ("Damping change (%)", "Settling reduction (%)", "Peak reduction (%)"):
        assert title in header
    by_run = {r[0][0]: dict(zip(header, (c[0] for c in r), strict=True)) for r in rows[1:]}
    assert by_run["with"]["Damping change (%)"] == "150.0"  # the summary's number
    assert by_run["with"]["Damping ratio, log. decrement (-)"] == "0.0500 ± 0.0010"
    assert by_run["with"]["Settling time (s)"] == "2.00 ± 0.05"
    # nothing the campaign did not give: no model, no lengths, no excitation, no acquisition
    absent = (
        "Steady frame amplitude", "Length (cm)", "Excitation", "Model error", "Backend",
        "Sample rate", "Planned duration", "Design length", "Model against experiment",
        "Fitted parameters", "Equations", "Response against pendulum length", "virtual stand",
        "Simulated data",
    )  # fmt: skip
    for words in absent:
        assert words not in text, words
    assert "No model: the campaign file has no [stand]" in text
    assert "Channels (from the runs' columns) frame (frame; without: 'a', with: 'a')" in text
    assert "Settling band (default) 5 % of the peak (free decay)" in text
    # runs against their reference on one plot
    assert 'id="fig-comparison"' in html
    assert "of each run (blue) over that of its reference (grey)" in text
    assert "with against without" in text
    # warnings: one bullet per run and stage, a repeated message counted, ";" kept inside one
    bullets = re.findall(r"<li><code>(\w+)</code>, (\w+)", html)
    assert bullets == [("without", "processing"), ("with", "processing")]
    assert "resampled; by linear interpolation" in text
    assert "frame: envelope: 6.2 samples per cycle (×2)" in text


def test_a_time_history_caption_names_what_is_drawn(tmp_path: Path) -> None:
    campaign, layout, _ = _decay_store(tmp_path)
    context = drawn_context(campaign, layout)
    caption = context["time_histories"][0].caption
    assert "frame (blue) acceleration, measured" in caption
    assert "table" not in caption and "dashed" not in caption and "grey" not in caption


def test_the_virtual_stand_is_labelled_simulated(shared_html) -> None:  # noqa: F811
    html, text = shared_html, plain(shared_html)
    assert 'id="simulated"' in html
    assert "Every run of this report was recorded from aptmd's virtual stand" in text
    assert "Measured (blue)" not in text and "measured frame" not in text
    assert "frame, virtual stand" in html  # the time histories' legends
    assert "Frame spectra, virtual stand" in html
    assert "acceleration, simulated by the virtual stand" in text


def test_expected_values_are_compared(tmp_path: Path) -> None:
    expected = 'expected_peak_m_s2 = 0.7\nexpected_note = "paper, Fig. 6"\n'
    text = FOREIGN.replace('reference = "without"\n', 'reference = "without"\n' + expected)
    campaign = load_campaign(write_campaign(tmp_path, text, "decay"))
    _, layout, _ = _decay_store(tmp_path / "store")
    layout = Layout(tmp_path / "store")
    html = render_html(drawn_context(campaign, layout))
    rows = tables_of(html)["table-expected"]
    assert [c[0] for c in rows[0]] == [
        "Run", "Setting", "Expected peak (m/s²)", "Expected: source", "Peak, measured (m/s²)",
        "Difference (%)",
    ]  # fmt: skip
    assert [c[0] for c in rows[1]] == ["with", "with TMD", "0.70", "paper, Fig. 6", "0.77", "10.0"]


def test_console_table_shows_the_headline_and_its_basis(tmp_path: Path) -> None:
    from pipeline.cli.process import _print_summary

    _, _, metrics = _decay_store(tmp_path)
    import contextlib
    import io

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        _print_summary(metrics)
    text = out.getvalue()
    assert "red. %" in text and "zeta +" in text and "150.0" in text
    assert "steady" not in text  # no steady amplitude anywhere: the column is left out
    forced = metrics.drop(columns=["response_kind", "damping_change_pct"])
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        _print_summary(forced)
    assert "25.5" in out.getvalue() and re.search(r"red\. %[^\n]*\n[^\n]*peak", out.getvalue())


@pytest.mark.skipif(
    not (REAL_DATA / "csv" / "iitgn_tmd_model_with_tmd.csv").exists(),
    reason=f"real recordings not present at {REAL_DATA}",
)
def test_iitgn_campaign_ingests_processes_and_reports_first_try(tmp_path: Path) -> None:
    """The shipped campaign, from a fresh root: ingest, process, report (the sources resolve
    relative to the campaign file, in the checkout)."""
    runner = CliRunner()
    root = ["--root", str(tmp_path)]
    for command in (["ingest"], ["process"], ["report", "--format", "html"]):
        result = runner.invoke(app, [*root, *command[:1], str(IITGN), *command[1:]])
        assert result.exit_code == 0, result.output
    out = runner.invoke(app, [*root, "process", str(IITGN)]).output
    assert re.search(r"red\. %[^\n]*\n[^\n]*peak", out)  # the headline's basis, in its heading
    assert re.search(r"with\s+frame\s+[\d.]+\s+[\d.]+", out)
    html = (tmp_path / "reports" / "iitgn-free-decay" / "report.html").read_text()
    text = plain(html)
    assert "Run with (with TMD) against without (without TMD (reference))" in text
    assert "Backend" not in text and "Sample rate" not in text and "virtual" not in text
    assert "No model: the campaign file has no [stand]" in text
    assert 'id="fig-comparison"' in html
    metrics = pd.read_parquet(tmp_path / "processed" / "iitgn-free-decay" / "metrics.parquet")
    head = headline_reduction(metrics.set_index("run").loc["with"].to_dict())
    assert head is not None and f"by {head.value_pct:+.1f} %" in text  # summary = Table 1
    # the envelope fit's +7 % is within the estimates' uncertainty and the logarithmic
    # decrement moves the other way: the summary does not claim a damping increase
    assert "its damping ratio differs by +" in text and "raises the frame's damping" not in text
    assert "these records show no clear change in damping" in text
    assert "its peak falls by 28.9 % (a free decay's peak is set by how far it was released" in text
    for command in ("simulate", "fit", "tune"):
        result = runner.invoke(app, [*root, command, str(IITGN)])
        assert result.exit_code == 1, command
        assert "stand is missing: the campaign has no [stand]" in result.output


@pytest.mark.parametrize(
    ("direction", "value", "verb", "past"),
    [("reduction", 40.9, "reduces", "falls"), ("reduction", -40.9, "raises", "rises"),
     ("increase", 7.2, "raises", "rises"), ("increase", -7.2, "reduces", "falls")],
)  # fmt: skip
def test_a_negative_change_is_said_the_other_way(
    direction: str, value: float, verb: str, past: str
) -> None:
    """ "its peak falls by -40.9 %" says the opposite of what happened: the verb carries the
    direction, the number its size."""
    from pipeline.report.headline import Headline

    head = Headline("reduction_peak_pct", "peak", direction, value)
    assert (head.verb, head.verb_past, head.magnitude_pct) == (verb, past, abs(value))


def test_damping_change_within_the_uncertainty_is_not_claimed() -> None:
    from pipeline.report.headline import damping_evidence

    ref = {"damping_ratio_envelope": 0.0281, "damping_ratio_envelope_std": 0.0010,
           "damping_ratio_logdec": 0.0289}  # fmt: skip
    close = {"damping_ratio_envelope": 0.0302, "damping_ratio_envelope_std": 0.0011,
             "damping_ratio_logdec": 0.0286}  # fmt: skip
    shown, note = damping_evidence(close, ref)
    assert not shown
    assert "within twice" in note and "the other way" in note
    clear = {"damping_ratio_envelope": 0.0600, "damping_ratio_envelope_std": 0.0012,
             "damping_ratio_logdec": 0.0590}  # fmt: skip
    assert damping_evidence(clear, ref) == (True, "")


def test_settling_summary_names_the_damper_runs_that_never_settle(tmp_path: Path) -> None:
    """ "every damper run settles within ..." only when every one does; the others are named."""
    from conftest import CAMPAIGN_TOML

    from pipeline.report.tables import transient_summary

    text = CAMPAIGN_TOML + '\n[[runs]]\nid = "l050"\nlength_m = 0.05\nexcitation_hz = 5.0\n'
    campaign = load_campaign(write_campaign(tmp_path, text))
    rows = [{"run": "ref", "role": "frame", "settling_time_s": 3.0},
            {"run": "l020", "role": "frame", "settling_time_s": 1.5},
            {"run": "l050", "role": "frame", "settling_time_s": 2.5}]  # fmt: skip
    summary = transient_summary(campaign, pd.DataFrame(rows))
    assert summary is not None and summary["unsettled"] == [] and summary["max_s"] == 2.5
    rows[2]["settling_time_s"] = float("nan")
    summary = transient_summary(campaign, pd.DataFrame(rows))
    assert summary is not None
    assert (summary["count"], summary["unsettled"], summary["max_s"]) == (1, ["l050"], 1.5)


def test_recordings_made_elsewhere_show_no_backend_even_with_an_acquisition_block(
    tmp_path: Path,
) -> None:
    """A foreign campaign that declares [acquisition] for its channels' sensitivities: the
    report names the channels, not a backend ("virtual", the default) or a planned rate and
    duration that no recording followed."""
    from pipeline.report.context import _settings
    from pipeline.report.inputs import ReportInputs

    block = (
        "[acquisition]\nsample_rate_hz = 100\nduration_s = 400\n\n[[acquisition.channels]]\n"
        'name = "frame"\nrole = "frame"\nsensitivity_mv_per_g = 100.0\n\n[[runs]]'
    )
    text = FOREIGN.replace("[[runs]]", block, 1).replace('columns = { frame = "a" }\n', "")
    campaign = load_campaign(write_campaign(tmp_path, text, "decay"))
    rows = dict(_settings(campaign, ReportInputs(campaign, Layout(tmp_path), [])))
    assert "Backend" not in rows and "Sample rate" not in rows and "Planned duration" not in rows
    assert rows["Channels"].startswith("frame (frame, 100 mV/g")
    campaign = load_campaign(write_campaign(tmp_path, CAMPAIGN_TOML))  # aptmd records its runs
    rows = dict(_settings(campaign, ReportInputs(campaign, Layout(tmp_path), [])))
    assert rows["Backend"] == "virtual" and rows["Sample rate"] == "1000 Hz"


def test_the_settling_band_is_stated_only_for_responses_that_settle(tmp_path: Path) -> None:
    """Ambient records (wind, white noise) have no settling time: the settings name no band;
    a campaign with a forced run and a free decay states the basis of each."""
    from pipeline.report.context import _settings
    from pipeline.report.inputs import ReportInputs

    campaign = load_campaign(write_campaign(tmp_path, FOREIGN, "decay"))

    def settling(*kinds: str) -> str | None:
        metrics = pd.DataFrame({"run": ["without", "with"][: len(kinds)], "role": "frame",
                                "response_kind": list(kinds)})  # fmt: skip
        inputs = ReportInputs(campaign, Layout(tmp_path), [], metrics=metrics)
        return dict(_settings(campaign, inputs)).get("Settling band (default)")

    assert settling("ambient", "ambient") is None
    assert settling("free_decay", "ambient") == "5 % of the peak (free decay)"
    assert settling("forced", "free_decay") == (
        "5 % of the steady amplitude, of the peak for a free decay"
    )


def test_the_spectra_reach_past_the_peaks_the_caption_names(tmp_path: Path) -> None:
    """A hammer test without excitation or stand whose frame peaks at 19.8 and 21.1 Hz: the
    spectrum is drawn to 1.5 times the highest peak, not cut at the 10 Hz floor."""
    from pipeline.report.inputs import ReportInputs
    from pipeline.report.spectra_view import table_spectra

    campaign = load_campaign(write_campaign(tmp_path, FOREIGN, "decay"))
    f = np.arange(0.0, 100.0, 0.25)
    psd = {"channel": "frame", "kind": "psd", "frequency_hz": f, "value": 1 / (1 + (f - 20) ** 2)}
    spectra = pd.concat(pd.DataFrame({"run": run, **psd}) for run in ("without", "with"))
    metrics = pd.DataFrame(
        {"run": ["without", "with"], "role": "frame", "psd_peak_1_hz": [19.76, 19.8],
         "psd_peak_2_hz": [21.13, np.nan]}
    )  # fmt: skip
    inputs = ReportInputs(campaign, Layout(tmp_path), [], metrics=metrics, spectra=spectra)
    (_, f_hz, _), _ = table_spectra(inputs)
    assert f_hz.max() == pytest.approx(1.5 * 21.13, abs=0.25)
    inputs.metrics = None  # no measured peaks: the floor
    assert table_spectra(inputs)[0][1].max() == 10.0


def test_a_small_nonzero_plus_minus_is_never_shown_as_zero() -> None:
    from pipeline.report.headline import _pm

    assert _pm(0.4395, 0.0015, 2).text == "0.4395 ± 0.0015"  # the shaker shock's settling time
    assert _pm(2.0, 0.05, 2).text == "2.00 ± 0.05"  # wide enough: as before
    assert _pm(0.44, 0.0, 2).text == "0.44 ± 0.00"  # a stated zero stays zero
    assert _pm(0.0281, 0.00004, 4).text == "0.028100 ± 0.000040"
    assert _pm(1.5, 3e-13, 2).text == "1.500000000 ± 3.0e-13"
    assert _pm(None, 0.1, 2).text == "–" and _pm(1.0, None, 2).text == "1.00"


def test_milli_g_accelerations_keep_three_significant_figures(tmp_path: Path) -> None:
    from pipeline.report.headline import headline_table
    from pipeline.report.tables import column_digits

    assert column_digits([4.806, 1.876], 2) == 2  # the stand's m/s²: as before
    assert column_digits([0.00309, 0.0402], 2) == 5  # an ambient footbridge's
    assert column_digits([0.0, None, float("nan")], 2) == 2 and column_digits([1e-12], 2) == 6
    campaign = load_campaign(write_campaign(tmp_path, FOREIGN, "decay"))
    metrics = pd.DataFrame(
        {"run": ["without", "with"], "role": "frame", "peak_m_s2": [0.0030884, 0.0402]}
    )
    table = headline_table(campaign, metrics)
    peaks = [row[table.columns.index("Peak frame accel. (m/s²)")].text for row in table.rows]
    assert peaks == ["0.00309", "0.04020"]


def test_a_change_that_follows_the_drive_is_said_to(tmp_path: Path) -> None:
    """The shaker's sine with and without a shock: the frame's steady amplitude and peak rise
    by 3.0 and 40.9 % because the table's rise by 3.2 and 42.3 %; against the drive they do
    not change. A drive within 1 % of the reference's is not mentioned."""
    from pipeline.report.headline import comparisons

    campaign = load_campaign(write_campaign(tmp_path, FOREIGN, "decay"))

    def metrics(table_with: tuple[float, float]) -> pd.DataFrame:
        return pd.DataFrame(
            {"run": ["without", "without", "with", "with"],
             "role": ["table", "frame", "table", "frame"],
             "steady_amplitude_m_s2": [6.2472, 6.7584, table_with[0], 6.9624],
             "peak_m_s2": [6.5977, 6.9126, table_with[1], 9.7423],
             "reduction_steady_pct": [np.nan, np.nan, np.nan, -3.02],
             "reduction_peak_pct": [np.nan, np.nan, np.nan, -40.94]}
        )  # fmt: skip

    (shaker,) = comparisons(campaign, metrics((6.4485, 9.3863)))
    assert shaker["headline"].basis == "steady amplitude"
    assert shaker["drive_note"] == (
        "the table's steady amplitude rises by 3.2 % as well: against the drive, the frame's "
        "changes by -0.2 %"
    )
    ((peak, note),) = shaker["others"]
    assert peak.basis == "peak" and "table's peak rises by 42.3 %" in note and "-0.9 %" in note
    (steady_drive,) = comparisons(campaign, metrics((6.2472 * 1.009, 6.5977 * 0.995)))
    assert steady_drive["drive_note"] == "" and steady_drive["others"][0][1] == ""
    (no_table,) = comparisons(campaign, metrics((np.nan, np.nan)))
    assert no_table["drive_note"] == ""


def test_the_steady_window_says_which_runs_it_covers_whole(tmp_path: Path) -> None:
    from pipeline.report.context import _settings
    from pipeline.report.inputs import ReportInputs

    text = FOREIGN.replace(
        'columns = { frame = "a" }', 'columns = { frame = "a" }\nexcitation_hz = 5.0'
    )
    campaign = load_campaign(write_campaign(tmp_path, text, "decay"))
    metrics = pd.DataFrame(
        {"run": ["without", "with"], "role": "frame", "duration_s": [7.49, 60.0]}
    )
    inputs = ReportInputs(campaign, Layout(tmp_path), [], metrics=metrics)
    settings = dict(_settings(campaign, inputs))
    assert settings["Steady window (default)"] == "last 20 s (the whole run where shorter: without)"
