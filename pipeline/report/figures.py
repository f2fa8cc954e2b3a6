"""The report's figures: matplotlib ``Figure`` objects (Agg, no pyplot state).

Every axis carries a label with its unit. Long signals are drawn as min/max envelopes. Their
SVG text comes from :mod:`pipeline.report.svg`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ParamSpec

import numpy as np

from pipeline.report import signals
from pipeline.report.svg import SVG_FONTTYPE
from pipeline.report.typefaces import use_in_matplotlib

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from matplotlib.typing import ColorType, RcKeyType

P = ParamSpec("P")

WIDTH_IN = 6.7
TABLE_COLOUR = "#7f7f7f"
FRAME_COLOUR = "#1f5fa8"
SIM_COLOUR = "#d9661a"
ACCEL = "Acceleration (m/s²)"
TIME = "Time (s)"
STYLE: dict[RcKeyType, Any] = {
    "font.family": "DejaVu Sans",
    "font.size": 8.5,
    "axes.titlesize": 9,
    "axes.labelsize": 8.5,
    "legend.fontsize": 7.5,
    "axes.grid": True,
    "axes.axisbelow": True,
    "grid.color": "#dddddd",
    "grid.linewidth": 0.5,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "lines.linewidth": 0.9,
    "svg.fonttype": SVG_FONTTYPE,
    "svg.hashsalt": "aptmd",
    "path.simplify": True,
    "axes.formatter.useoffset": False,  # 3599.5 s, not 0.5 and "+3.599e3" beside the label
}
BAND_BINS = 400
BAND_MIN_SAMPLES = 16 * BAND_BINS  # fewer: drawn as a line through every bin's extremes
DETAIL_BINS = 150
SPECTRUM_BINS = 600
OVERLAY_ROW_IN = 1.3
LINESTYLES = ("-", "--", "-.", ":")
PALETTE = ("#1f5fa8", "#d9661a", "#2a9d5b", "#a23b72", "#6b4c9a", "#8c6d1f", "#17becf")


@dataclass(frozen=True)
class Trace:
    """A labelled signal to draw: time in s and values in m/s^2. ``band``: its min/max
    envelope when computed already (:class:`~pipeline.report.signals.Reduction`), ``time_s``
    and ``values`` then holding only the samples drawn in detail."""

    label: str
    time_s: np.ndarray
    values: np.ndarray
    band: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None


def new_figure(
    height_in: float,
    ncols: int = 1,
    width_ratios: Sequence[float] | None = None,
    *,
    top_in: float = 0.32,
    bottom_in: float = 0.46,
) -> tuple[Figure, list[Axes]]:
    """A Figure with a row of axes, built without pyplot (no global state).

    Margins are fixed in inches (a constrained layout costs about 3x the drawing time), so every
    figure of the report has the same type size and axis placement.
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(WIDTH_IN, height_in))
    axes = fig.subplots(1, ncols, squeeze=False, width_ratios=width_ratios)[0]
    gap_in = 0.75 if ncols < 3 else 0.25
    fit_margins(fig, 1, ncols, top_in=top_in, bottom_in=bottom_in, gap_in=gap_in)
    return fig, list(axes)


def fit_margins(
    fig: Figure,
    nrows: int = 1,
    ncols: int = 1,
    *,
    top_in: float = 0.32,
    bottom_in: float = 0.46,
    gap_in: float = 0.75,
    hgap_in: float = 0.32,
) -> None:
    """Fixed margins and gaps in inches: room for tick labels, axis labels, titles, legends."""
    width, height = fig.get_size_inches()
    left, right, bottom = 0.62, 0.12, bottom_in
    axes_w = (width - left - right - gap_in * (ncols - 1)) / ncols
    axes_h = (height - bottom - top_in - hgap_in * (nrows - 1)) / nrows
    fig.subplots_adjust(
        left=left / width,
        right=1 - right / width,
        bottom=bottom / height,
        top=1 - top_in / height,
        wspace=gap_in / axes_w,
        hspace=hgap_in / axes_h,
    )


def _legend(ax: Axes, **kwargs: Any) -> None:
    """A legend when the axes hold labelled artists (matplotlib warns otherwise)."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(**kwargs)


def envelope_band(ax: Axes, trace: Trace, colour: str, alpha: float = 0.85) -> None:
    """A filled min/max band for long signals, a peak-keeping line for short ones."""
    band = trace.band
    if band is None and trace.values.size >= BAND_MIN_SAMPLES:
        band = signals.envelope(trace.time_s, trace.values, BAND_BINS)
    if band is None:
        ax.plot(
            *signals.envelope_line(trace.time_s, trace.values, BAND_BINS),
            color=colour,
            label=trace.label,
        )
        return
    ax.fill_between(*band, color=colour, alpha=alpha, linewidth=0, label=trace.label)


def _mark_activation(
    ax: Axes,
    activation_s: float | None,
    settling_time_s: float | None,
    line: bool = True,
    from_s: float | None = None,
) -> None:
    """The activation (a dashed line, when ``line``) and the transient (shaded) from
    ``from_s`` (a free decay's onset), by default from the activation."""
    if activation_s is None:
        return
    if line:
        ax.axvline(activation_s, color="black", linestyle="--", linewidth=0.8, label="activation")
    start = activation_s if from_s is None else from_s
    if settling_time_s is not None and np.isfinite(settling_time_s) and settling_time_s > 0:
        ax.axvspan(
            start,
            start + settling_time_s,
            color="#f2c14e",
            alpha=0.35,
            linewidth=0,
            label=f"transient {settling_time_s:.2f} s",
        )


def _detail(
    ax: Axes, traces: Sequence[tuple[Trace | None, str]], span: tuple[float, float]
) -> None:
    for trace, colour in traces:
        if trace is not None:
            t, v = signals.window(trace.time_s, trace.values, *span)
            ax.plot(*signals.envelope_line(t, v, DETAIL_BINS), color=colour)
    ax.set_xlim(*span)


def time_history_figure(
    table: Trace | None,
    frame: Trace | None,
    *,
    activation_s: float | None = None,
    settling_time_s: float | None = None,
    transient_s: tuple[float, float] | None = None,
    steady_s: tuple[float, float] | None = None,
    activation_line: bool = True,
    transient_from_s: float | None = None,
) -> Figure:
    """Table and frame acceleration over the whole run (envelope) with the activation (a
    dashed line when ``activation_line``) and the transient marked, then the first seconds
    after activation and the last second in full detail (like the paper's Figs 5-8)."""
    fig, (ax, ax_transient, ax_steady) = new_figure(2.4, 3, width_ratios=(2.2, 1.2, 1.0))
    traces = ((frame, FRAME_COLOUR), (table, TABLE_COLOUR))
    for trace, colour in traces:
        if trace is not None:
            envelope_band(ax, trace, colour)
    _mark_activation(ax, activation_s, settling_time_s, activation_line, transient_from_s)
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="upper center", ncols=4, frameon=False)
    if transient_s is not None:
        _detail(ax_transient, traces, transient_s)
        _mark_activation(
            ax_transient, activation_s, settling_time_s, activation_line, transient_from_s
        )
    if steady_s is not None:
        _detail(ax_steady, traces, steady_s)
    ax.set_ylabel(ACCEL)
    for axis in (ax, ax_transient, ax_steady):
        axis.set_xlabel(TIME)
    for axis in (ax_transient, ax_steady):  # same scale as the whole run, labelled there
        axis.sharey(ax)
        axis.tick_params(labelleft=False)
    return fig


def cable_length_figure(recorded: Trace, policy: str | None) -> Figure:
    """A run's recorded cable length (cm) over time: what the length sensor saw the
    actuator produce while the run's policy (if any) retuned it."""
    fig, (ax,) = new_figure(1.9)
    label = recorded.label + (f" (policy {policy})" if policy else "")
    ax.plot(recorded.time_s, 100 * recorded.values, color=FRAME_COLOUR, lw=0.9, label=label)
    ax.set_xlabel(TIME)
    ax.set_ylabel("cable length (cm)")
    ax.legend(loc="upper right", frameon=False)
    return fig


def line_colours(n: int) -> list[ColorType]:
    """Colours for n curves: the palette while it lasts; beyond it a sequential map in the
    curves' order (a length sweep reads from dark to light), so that no two curves share one."""
    if n <= len(PALETTE):
        return list(PALETTE[:n])
    from matplotlib import colormaps

    return [colormaps["viridis"](x) for x in np.linspace(0.0, 0.9, n)]


LEGEND_COLUMNS = 2  # per panel, for the legends below the panels when there are many curves
LEGEND_ROW_IN = 0.155  # at LEGEND_SMALL_PT
LEGEND_SMALL_PT = 6.5


def spectra_figure(
    measured: Sequence[tuple[str, np.ndarray, np.ndarray]],
    model: Sequence[tuple[str, np.ndarray, np.ndarray]],
    excitation_hz: float | None,
    ylabel: str = "Amplitude (m/s²)",
    origin: str = "measured",
) -> Figure:
    """Left: the frame amplitude spectra per run (``origin``: measured, virtual stand); right,
    when there are model curves: the model's transmissibility per configuration, where the
    reference's single resonance splits into two with the damper. More curves than the palette
    has colours get sequential colours and their legends below the panels, where they cover
    no curve."""
    curves = max(len(measured), len(model))
    many = curves > len(PALETTE)
    legend_in = -(-curves // LEGEND_COLUMNS) * LEGEND_ROW_IN + 0.1 if many else 0.0
    panels = 2 if model else 1
    fig, axes = new_figure(2.7 + legend_in, panels, bottom_in=0.46 + legend_in)
    ax = axes[0]
    for (label, f, a), colour in zip(measured, line_colours(len(measured)), strict=True):
        f, a = signals.envelope_line(f, np.maximum(a, 1e-12), SPECTRUM_BINS)
        ax.semilogy(f, a, color=colour, label=label)
    ax.set(xlabel="Frequency (Hz)", ylabel=ylabel, title=f"Frame spectra, {origin}")
    if model:
        ax_model = axes[1]
        for (label, f, t), colour in zip(model, line_colours(len(model)), strict=True):
            ax_model.plot(f, t, color=colour, label=label)
        ax_model.set_ylim(bottom=0.0)
        ax_model.set(
            xlabel="Frequency (Hz)",
            ylabel="|a_frame / a_table| (-)",
            title="Model transmissibility",
        )
    for axis in axes:
        if excitation_hz is not None:
            axis.axvline(excitation_hz, color="black", linestyle=":", linewidth=0.8)
        if many:
            below = {"loc": "upper center", "bbox_to_anchor": (0.5, -0.2), "borderaxespad": 0}
            compact = {"handlelength": 1.4, "columnspacing": 1.0, "fontsize": LEGEND_SMALL_PT}
            _legend(axis, ncols=LEGEND_COLUMNS, frameon=False, **below, **compact)
        else:
            _legend(axis, loc="upper right", frameon=False)
    return fig


def length_figure(
    measured: Sequence[
        tuple[float, float, float | None] | tuple[float, float, float | None, float | None]
    ],
    curve: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
    reference: tuple[float | None, float | None],
    tuned_length_m: float | None,
    origin: str = "measured",
) -> Figure:
    """Transmissibility and reduction against pendulum length: the runs' points (length m,
    frame/table transmissibility, reduction %, and optionally the transmissibility's standard
    deviation, drawn as an error bar), the model over a fine grid, the design length.
    ``origin`` names where the points come from (measured, virtual stand)."""
    fig, (ax, ax_red) = new_figure(2.8, 2, top_in=0.55)
    cm = 100.0
    if curve is not None:
        lengths_m, amplitude, reduction = curve
        ax.plot(lengths_m * cm, amplitude, color=SIM_COLOUR, label="model")
        ax_red.plot(lengths_m * cm, reduction, color=SIM_COLOUR, label="model")
    if measured:
        lengths = np.array([m[0] for m in measured]) * cm
        values = [m[1] for m in measured]
        stds = [m[3] if len(m) > 3 and m[3] is not None else np.nan for m in measured]
        if np.isfinite(stds).any():
            ax.errorbar(lengths, values, yerr=np.nan_to_num(stds), fmt="o", color=FRAME_COLOUR,
                        capsize=2.5, elinewidth=0.8, label=origin)  # fmt: skip
        else:
            ax.plot(lengths, values, "o", color=FRAME_COLOUR, label=origin)
        red = [np.nan if m[2] is None else m[2] for m in measured]
        ax_red.plot(lengths, red, "o", color=FRAME_COLOUR, label=origin)
    ref_measured, ref_model = reference
    if ref_measured is not None:
        ax.axhline(ref_measured, color=FRAME_COLOUR, linestyle="--", label=f"reference, {origin}")
    if ref_model is not None:
        ax.axhline(ref_model, color=SIM_COLOUR, linestyle="--", label="reference, model")
    for axis in (ax, ax_red):
        if tuned_length_m is not None:
            axis.axvline(tuned_length_m * cm, color="black", linestyle=":", label="design length")
        axis.set_xlabel("Pendulum length (cm)")
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="upper center", ncols=5, frameon=False)
    ax.set(ylabel="Frame/table transmissibility (-)")
    ax.set_ylim(bottom=0.0, top=1.12 * max([ax.get_ylim()[1], *[r for r in reference if r]]))
    ax_red.set(ylabel="Reduction against reference (%)")
    ax_red.set_xlim(ax.get_xlim())  # the same lengths on both panels
    reductions = [m[2] for m in measured if m[2] is not None]
    if curve is not None:
        reductions += list(curve[2][np.isfinite(curve[2])])
    if not reductions:
        ax_red.tick_params(axis="y", left=False, labelleft=False)
        ax_red.text(0.5, 0.5, "No reductions:\nno reference run\nto compare with",
                    transform=ax_red.transAxes, ha="center", va="center", color="0.35")  # fmt: skip
    return fig


REFERENCE_COLOUR = "#555555"


def comparison_figure(pairs: Sequence[tuple[Trace, Trace]], detail_s: float | None) -> Figure:
    """Runs against their reference on shared axes, one row per run: the reference (grey)
    and the run (blue) frame acceleration over the whole run (a min/max envelope for long
    signals, every sample for short ones), and with ``detail_s`` the last seconds in full."""
    from matplotlib.figure import Figure

    detail = detail_s is not None
    fig = Figure(figsize=(WIDTH_IN, 0.5 + 1.75 * len(pairs)))
    axes = fig.subplots(len(pairs), 2 if detail else 1, squeeze=False, sharey="row",
                        width_ratios=(2.2, 1.0) if detail else None)  # fmt: skip
    fit_margins(fig, len(pairs), 2 if detail else 1, top_in=0.3, gap_in=0.3, hgap_in=0.75)
    for row, (reference, run) in enumerate(pairs):
        ax = axes[row, 0]
        for trace, colour, alpha in ((reference, REFERENCE_COLOUR, 0.45), (run, FRAME_COLOUR, 0.7)):
            envelope_band(ax, trace, colour, alpha)
        ax.set_ylabel("a (m/s²)")
        ax.set_xlabel(TIME)
        _legend(ax, loc="lower left", bbox_to_anchor=(0.0, 1.0), frameon=False, ncols=2,
                borderaxespad=0.1)  # fmt: skip
        if detail_s is not None:
            ax_detail = axes[row, 1]
            end = max(float(reference.time_s[-1]), float(run.time_s[-1]))
            for trace, colour in ((reference, REFERENCE_COLOUR), (run, FRAME_COLOUR)):
                t_end = float(trace.time_s[-1])
                t, v = signals.window(trace.time_s, trace.values, t_end - detail_s, t_end + 1e-9)
                line = signals.envelope_line(t - t_end + end, v, DETAIL_BINS)
                ax_detail.plot(*line, color=colour)
            ax_detail.set_xlabel(TIME)
            ax_detail.set_title(
                f"last {detail_s:g} s", loc="right", fontsize=STYLE["legend.fontsize"]
            )
            ax_detail.tick_params(labelleft=False)
    return fig


def overlay_row_figure(label: str, windows: Sequence[tuple[Trace, Trace]]) -> Figure:
    """One run's row of the model-against-measurement figure: simulated over measured frame
    acceleration, one panel per window (just after activation, end of the run) on one scale;
    each pair is (measured, simulated), already cut. Rows are drawn one run at a time (in
    parallel under ``aptmd run --jobs``) and stacked by the report."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(WIDTH_IN, OVERLAY_ROW_IN))
    axes = fig.subplots(1, len(windows), squeeze=False, sharey="row")[0]
    fit_margins(fig, 1, len(windows), top_in=0.24, gap_in=0.3)
    titles = (f"{label}: after activation", "end of the run")
    for c, (measured, simulated) in enumerate(windows):
        ax = axes[c]
        for trace, colour in ((measured, FRAME_COLOUR), (simulated, SIM_COLOUR)):
            ax.plot(*signals.envelope_line(trace.time_s, trace.values, DETAIL_BINS), color=colour)
        ax.set_title(titles[min(c, 1)], loc="left", fontsize=STYLE["axes.labelsize"])
        ax.set_xlabel(TIME)
        if c == 0:
            ax.set_ylabel("a (m/s²)")
        else:
            ax.tick_params(labelleft=False)
    return fig


def styled(builder: Callable[P, Figure], *args: P.args, **kwargs: P.kwargs) -> Figure:
    """Call a figure builder under the report's matplotlib style, then thin the ticks."""
    import matplotlib

    use_in_matplotlib()
    with matplotlib.rc_context(STYLE):
        fig = builder(*args, **kwargs)
        for ax in fig.axes:
            _thin_ticks(ax, fig)
    return fig


def _thin_ticks(ax: Axes, fig: Figure) -> None:
    """At most about five labelled ticks per axis and no minor ticks: as readable, and tick
    labels are most of the drawing time and of the SVG's text."""
    from matplotlib.ticker import LogLocator, MaxNLocator, NullLocator

    box = ax.get_position()
    width_in, height_in = fig.get_size_inches()
    sizes = (box.width * width_in, box.height * height_in)
    for axis, scale, size_in in zip(
        (ax.xaxis, ax.yaxis), (ax.get_xscale(), ax.get_yscale()), sizes, strict=True
    ):
        nbins = max(3, min(6, round(2.2 * size_in)))
        if scale == "log":
            axis.set_major_locator(LogLocator(numticks=nbins))
        else:
            axis.set_major_locator(MaxNLocator(nbins=nbins))
        axis.set_minor_locator(NullLocator())
