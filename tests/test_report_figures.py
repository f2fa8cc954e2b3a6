"""The report's figures checked by structure: the data drawn, the axes and their labels."""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest

from pipeline.config import load_campaign
from pipeline.report import figures as fg
from pipeline.report import svg as svg_text
from pipeline.report.model_view import _length_curve, main_group, model_view
from pipeline.report.sections import _label
from pipeline.report.study_figures import activation_figure


def test_time_history_band_spans_the_signal_and_marks_activation() -> None:
    fs = 1000.0
    t = np.arange(60_000) / fs
    frame = 4.0 * np.sin(2 * np.pi * 5.0 * t) * (1 - np.exp(-t / 0.3))
    table = 0.4 * np.sin(2 * np.pi * 5.0 * t)
    fig = fg.styled(
        fg.time_history_figure,
        fg.Trace("table", t, table),
        fg.Trace("frame", t, frame),
        activation_s=0.0,
        settling_time_s=1.2,
        transient_s=(0.0, 2.0),
        steady_s=(59.0, 60.0),
    )
    whole, transient, steady = fig.axes
    bands = [c for c in whole.collections if c.get_label() == "frame"]
    vertices = bands[0].get_paths()[0].vertices
    assert vertices[:, 1].max() == pytest.approx(frame.max())
    assert vertices[:, 1].min() == pytest.approx(frame.min())
    assert len(vertices) < 4 * fg.BAND_BINS  # an envelope, not 60 000 points
    assert [ln.get_label() for ln in whole.lines] == ["activation"]
    assert transient.get_xlim() == (0.0, 2.0)
    assert any(p.get_label() == "transient 1.20 s" for p in transient.patches)
    assert steady.get_xlim() == (59.0, 60.0)
    x, _ = steady.lines[0].get_data()
    assert x.min() >= 59.0 and x.max() <= 60.0
    assert whole.get_ylabel() == "Acceleration (m/s²)"
    for ax in fig.axes:
        assert ax.get_xlabel() == "Time (s)"
        assert _label(ax, "y") == "Acceleration (m/s²)"  # written once, on the shared scale


def test_length_curve_reference_matches_the_closed_form_single_degree_of_freedom(
    campaign_file,
) -> None:
    campaign = load_campaign(campaign_file)
    view = model_view(campaign, None, [])
    assert view is not None
    f_hz = 5.0
    (grid, trans, reduction), ref = _length_curve(
        view, main_group(campaign), campaign.run("ref"), f_hz
    )
    s = campaign.stand
    wn = math.sqrt(s.frame_stiffness_n_per_m / s.frame_mass_kg)
    zeta = s.frame_damping_n_s_per_m / (2 * math.sqrt(s.frame_stiffness_n_per_m * s.frame_mass_kg))
    r = 2 * math.pi * f_hz / wn
    expected = math.hypot(1, 2 * zeta * r) / math.hypot(1 - r * r, 2 * zeta * r)
    assert ref == pytest.approx(expected, rel=1e-9)
    assert np.allclose(reduction, 100 * (1 - trans / ref))
    assert grid[0] < view.tuned_length_m < grid[-1]
    mu = s.pendulum_mass_kg / s.frame_mass_kg
    design = s.gravity_m_per_s2 * (1 + mu) ** 2 * s.frame_mass_kg / s.frame_stiffness_n_per_m
    assert view.tuned_length_m == pytest.approx(design, rel=1e-12)
    fitted = {"stand": {**dataclasses.asdict(s), "frame_stiffness_n_per_m": 700.0}}
    assert model_view(campaign, fitted, []).params.frame_stiffness_n_per_m == 700.0


def test_many_spectra_get_their_own_colours_and_legends_below_the_curves() -> None:
    f = np.linspace(0.1, 15.0, 300)
    curves = [(f"l{k:03d} ({k / 10:g} cm)", f, 1.0 / (1.0 + (f - 5.0) ** 2) + k) for k in range(20)]
    fig = fg.spectra_figure(curves, curves[:12], 5.0)
    fig.canvas.draw()
    for ax, n in zip(fig.axes, (20, 12), strict=True):
        colours = {tuple(np.round(matplotlib_rgba(line.get_color()), 6)) for line in ax.lines[:n]}
        assert len(colours) == n  # no colour serves two curves
        legend, box = ax.get_legend().get_window_extent(), ax.get_window_extent()
        assert legend.y1 < box.y0  # below the axes, over none of the curves
        assert len(ax.get_legend().get_texts()) == n
    few = fg.spectra_figure(curves[:4], curves[:4], 5.0)  # the paper's four: inside, palette
    few.canvas.draw()
    assert few.axes[0].lines[1].get_color() == fg.PALETTE[1]
    assert few.axes[0].get_legend().get_window_extent().y1 > few.axes[0].get_window_extent().y0


def matplotlib_rgba(colour: object) -> tuple[float, ...]:
    from matplotlib.colors import to_rgba

    return to_rgba(colour)


def test_reduction_panel_says_why_it_is_empty_and_shares_the_lengths() -> None:
    lengths = np.linspace(0.005, 0.14, 50)
    curve = (lengths, 1.0 + lengths * 50, np.full(lengths.size, np.nan))  # no reference
    measured = [(0.01, 4.0, None), (0.05, 10.0, None)]
    fig = fg.length_figure(measured, curve, (None, None), 0.013)
    ax, ax_red = fig.axes
    assert ax_red.get_xlim() == ax.get_xlim()
    assert [t.get_text() for t in ax_red.texts] == [
        "No reductions:\nno reference run\nto compare with"
    ]
    with_reference = fg.length_figure([(0.01, 4.0, 60.0)], None, (10.0, None), 0.013)
    assert not with_reference.axes[1].texts


def test_compact_path_keeps_the_geometry() -> None:
    d = "M 1.234567 -0.001 L 3 4.005 L 5 6 C 1 2 3 4 5 6 L 7 8 z M 9 9 L 10 10"
    compact = svg_text._compact_path(d)
    assert compact == "M 1.23 0 3 4 5 6 C 1 2 3 4 5 6 L 7 8 z M 9 9 10 10"


def test_every_path_in_a_figure_is_compacted_filled_bands_too() -> None:
    """A filled band (a collection, whose path matplotlib defines with an id) is rounded like a
    line: no coordinate in the SVG keeps matplotlib's six decimals."""
    t = np.linspace(0.0, 100.0, 50_000)
    trace = fg.Trace("frame", t, np.sin(31.4 * t) * np.exp(-t / 30))
    fig = fg.styled(fg.time_history_figure, None, trace)
    svg = svg_text.figure_svg(fig, "th")
    data = re.findall(r'<path\b[^>]*?\sd="([^"]*)"', svg)
    assert any(" L " not in d and len(d) > 2000 for d in data)  # the band is there
    assert not any(re.search(r"\d\.\d{3}", d) for d in data)


def test_svg_is_deterministic_with_prefixed_ids_and_no_date() -> None:
    def build() -> str:
        t = np.linspace(0, 1, 500)
        fig = fg.styled(activation_figure, [fg.Trace("a <b>", t, np.sin(9 * t))], [0.5])
        return svg_text.figure_svg(fig, "fig-x")

    first, second = build(), build()
    assert first == second
    assert first.startswith("<svg") and "<?xml" not in first and "<dc:date>" not in first
    ids = re.findall(r'\bid="([^"]+)"', first)
    assert ids and all(i.startswith("fig-x-") for i in ids)
    assert "a &lt;b&gt;" in first  # text from a campaign stays text


def test_groups_that_carry_only_an_id_are_dropped_and_nothing_else() -> None:
    from pipeline.report.svg import _without_bare_groups

    svg = (
        '<svg xmlns="http://www.w3.org/2000/svg" xmlns:xlink="http://www.w3.org/1999/xlink">'
        '<g id="figure_1"><g id="axes_1" clip-path="url(#p1)"><g id="line2d_1">'
        '<path d="M 0 0 1 1"/></g></g><g id="text_1"><text x="1">Time (s)</text></g>'
        '<use xlink:href="#m1"/></g></svg>'
    )
    out = _without_bare_groups(svg)
    assert 'id="figure_1"' not in out and 'id="line2d_1"' not in out and 'id="text_1"' not in out
    assert '<g id="axes_1" clip-path="url(#p1)"><path d="M 0 0 1 1" /></g>' in out
    assert out.index("<path") < out.index("Time (s)") < out.index('xlink:href="#m1"')
    assert out.startswith('<svg xmlns="http://www.w3.org/2000/svg"')


def test_a_run_read_in_one_pass_draws_what_the_whole_run_draws(
    campaign_file, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The report reads each run row group by row group, keeping only its envelope and the
    windows it draws in detail: the time-history and overlay figures are the ones drawn from
    the whole signals, byte for byte (a 20 s run in row groups of 677 samples, so that the
    envelope's bins straddle them)."""
    from conftest import rewrite_in_row_groups
    from test_report_fixtures import write_raw, write_sim

    from pipeline.layout import Layout
    from pipeline.report import sections
    from pipeline.report.inputs import read_signals, run_inputs

    campaign = load_campaign(campaign_file)
    layout = Layout(campaign_file.parent.parent)
    run = campaign.run("l020")
    t, ch = write_raw(layout, campaign, run, duration_s=20.0)
    write_sim(layout, campaign, run, t, ch)
    for path in (layout.clean_run(campaign.id, run.id), layout.sim_run(campaign.id, run.id)):
        rewrite_in_row_groups(path, 677)
    item = run_inputs(campaign, layout, run)
    streamed = sections.reduce_run(campaign, item, 0.8)

    def whole(campaign, path, spans, origin=""):
        data = read_signals(path, ["table", "frame"])
        labels = {n: f"{n}, {origin}" if origin else n for n in ("table", "frame")}
        return tuple(fg.Trace(labels[n], data.time_s, data.channels[n]) for n in labels)

    monkeypatch.setattr(sections, "_traces", whole)
    expected = sections.reduce_run(campaign, item, 0.8)
    assert streamed.time_history.svg == expected.time_history.svg
    assert streamed.overlay.svg == expected.overlay.svg
    assert "<path" in streamed.time_history.svg


def test_late_times_are_labelled_in_full_not_as_an_offset() -> None:
    """The last second of an hour-long run is labelled 3599.2, 3599.6 ... : no axis carries
    matplotlib's offset text ("+3.599e3"), which sat on the axis label."""
    t = np.arange(0.0, 3600.0, 0.01)
    trace = fg.Trace("frame", t, np.sin(2 * np.pi * 5.0 * t))
    fig = fg.styled(
        fg.time_history_figure, None, trace, activation_s=10.0, settling_time_s=1.2,
        transient_s=(9.8, 12.0), steady_s=(3599.0, 3600.0),
    )  # fmt: skip
    fig.canvas.draw()
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            assert axis.get_offset_text().get_text() == ""
    steady = fig.axes[2]
    assert all(3599.0 <= tick <= 3600.0 for tick in steady.get_xticks()[1:-1])
    assert "3599" in "".join(label.get_text() for label in steady.get_xticklabels())
