"""The report's figures, section by section. A run's signals are read in one pass, row group by
row group, and only what the figures draw is kept (the envelope of the whole run, the samples
of the windows drawn in detail), so memory does not grow with the length of a run.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, ParamSpec, TypeVar

import numpy as np

from pipeline.report import figures as fg
from pipeline.report import signals
from pipeline.report.headline import setting_text
from pipeline.report.inputs import ReportInputs, RunInputs, data_origin, read_reduced, run_origins
from pipeline.report.svg import figure_svg
from pipeline.store import run_time_bounds

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from pipeline.config import Campaign, Run

P = ParamSpec("P")
T = TypeVar("T")

DETAIL_S = 1.0
TRANSIENT_MIN_S = 2.0
TRANSIENT_MAX_S = 10.0
OVERLAY_S = 1.0


@dataclass
class FigureEntry:
    key: str
    title: str
    caption: str
    svg: str = ""
    number: int = 0
    axis_labels: list[tuple[str, str]] = field(default_factory=list)
    rows: bool = False  # several images, one per row, that may break across pages


def plain(text: str) -> str:
    """Text for a matplotlib label: a literal '$' must not start mathtext."""
    return text.replace("$", r"\$")


def _label(ax: Axes, which: str) -> str:
    """The axes' label, or that of an axes sharing the axis (stacked rows, side-by-side
    panels on one scale), where the label is written once."""
    own = ax.get_xlabel() if which == "x" else ax.get_ylabel()
    if own:
        return own
    group = ax.get_shared_x_axes() if which == "x" else ax.get_shared_y_axes()
    labels = [a.get_xlabel() if which == "x" else a.get_ylabel() for a in group.get_siblings(ax)]
    return next((text for text in labels if text), "")


def render(key: str, title: str, caption: str, fig: Figure) -> FigureEntry:
    labels = [(_label(ax, "x"), _label(ax, "y")) for ax in fig.axes]
    return FigureEntry(key, title, caption, figure_svg(fig, key), axis_labels=labels)


def safely(
    missing: list[str], what: str, build: Callable[P, T], *args: P.args, **kwargs: P.kwargs
) -> T | None:
    """Build one part of the report; a failure becomes a statement in the report, not a crash
    (the rest of the report is still worth having)."""
    try:
        return build(*args, **kwargs)
    except MemoryError:  # no fault of the part: the report is not written with a hole
        raise
    except Exception as exc:  # any failure of one part: stated, the other parts go on
        missing.append(f"The {what} could not be made ({type(exc).__name__}: {exc}).")
        return None


def _setting_suffix(run: Run) -> str:
    text = setting_text(run)
    return f" ({text})" if text else ""


def channel_name(campaign: Campaign, role: str) -> str | None:
    channel = campaign.channel_for_role(role)
    return channel.name if channel else None


@dataclass
class RunFigures:
    """What the report keeps of one run's signals once they are read: its time-history figure
    and its row of the model-against-measurement figure. Plain data, drawn in a step of its
    own (:mod:`pipeline.report.figure_files`) and kept as files."""

    run_id: str
    time_history: FigureEntry | None = None
    overlay: FigureEntry | None = None
    frame: fg.Trace | None = None  # the frame signal as reduced, for the comparison figure
    origin: str = "measured"  # "measured" (a recording) | "virtual stand" (simulated data)
    missing: list[str] = field(default_factory=list)  # what could not be drawn, and why
    length: FigureEntry | None = None  # the recorded cable length, when it moved


def run_label(run: Run) -> str:
    """A short legend label: the run id and its damper setting."""
    if run.pendulum in ("absent", "locked"):
        return plain(f"{run.id} ({run.pendulum})")
    if getattr(run, "policy", None) is not None:
        return plain(f"{run.id} ({run.policy})")
    return plain(f"{run.id} ({100 * run.length_m:g} cm)" if run.length_m else run.id)


def _traces(
    campaign: Campaign, path: Path, spans: list[tuple[float, float]], origin: str = ""
) -> tuple[fg.Trace | None, fg.Trace | None]:
    """The table and frame signals of a run file, reduced in one pass: the envelope of the
    whole run and the samples inside ``spans`` (or, for a short run, all of them)."""
    names = [channel_name(campaign, "table"), channel_name(campaign, "frame")]
    data = read_reduced(path, [n for n in names if n], spans, fg.BAND_BINS, fg.BAND_MIN_SAMPLES)
    if data is None:
        return None, None

    def trace(role: str, name: str | None) -> fg.Trace | None:
        reduction = data.get(name) if name else None
        if reduction is None:
            return None
        label = f"{role}, {origin}" if origin else role
        return fg.Trace(label, *reduction.kept(), band=reduction.band())

    return trace("table", names[0]), trace("frame", names[1])


LENGTH_POINTS = 2000  # a cable length is slow: this many samples draw it faithfully


def _length_entry(campaign: Campaign, run: Run, path: Path, origin: str) -> FigureEntry | None:
    """The figure of a run's recorded cable length, when it has a length channel whose
    length moved (by more than the still-cable tolerance of the matching case)."""
    import pyarrow.parquet as pq

    from pipeline.stages.measured_length import STILL_M

    name = channel_name(campaign, "length")
    if name is None:
        return None
    try:
        table = pq.read_table(path, columns=["time_s", name])
    except Exception:  # no such column (recorded before the channel was declared)
        return None
    t, length = (table.column(c).to_numpy() for c in ("time_s", name))
    if length.size < 2 or np.ptp(length) <= 2 * STILL_M:
        return None
    step = max(1, length.size // LENGTH_POINTS)
    trace = fg.Trace(f"cable length, {origin}", t[::step], length[::step])
    fig = fg.styled(fg.cable_length_figure, trace, getattr(run, "policy", None))
    caption = (
        f"Cable length of run {run.id} as its length sensor ({name}) recorded it"
        + (f", retuned by the {run.policy} policy" if getattr(run, "policy", None) else "")
        + f"; from {100 * length[0]:.2f} cm to {100 * length[-1]:.2f} cm (every {step}th "
        "sample drawn). The matching case is driven by this length, smoothed and "
        "differentiated (Savitzky-Golay)."
    )
    return render(f"len-{run.id}", f"Cable length, run {run.id}", caption, fig)


def reduce_run(
    campaign: Campaign,
    item: RunInputs,
    settling_s: float | None,
    settling_from_s: float | None = None,
) -> RunFigures:
    """Read one run (cleaned if processed, else raw) and its simulation; build its figures
    (its PSD is the process stage's, in the spectra table). ``settling_from_s``: where the
    settling time starts (a free decay's onset), by default the activation."""
    run = item.run
    out = RunFigures(run.id)
    path = item.signal_path
    if path is None:
        return out
    try:
        start_s, end_s = run_time_bounds(path)
    except Exception:  # unreadable: the report states the run's problem (run_inputs)
        return out
    out.origin = origin = data_origin(item.raw_meta)
    act = min(max(run.activation_s, start_s), end_s)
    onset = None if settling_from_s is None else min(max(settling_from_s, start_s), end_s)
    span = min(max(TRANSIENT_MIN_S, 1.5 * (settling_s or 0.0)), TRANSIENT_MAX_S)
    begin = act if onset is None else onset
    transient = (max(begin - 0.1 * span, start_s), min(begin + span, end_s))
    steady = (max(end_s - DETAIL_S, start_s), end_s)
    overlay = _overlay_spans(run, start_s, end_s)
    table, frame = _traces(campaign, path, [transient, steady, *overlay], origin)
    if table is None and frame is None:
        return out
    released = run.activation_s > start_s  # a release after the start: its line is drawn
    fig = fg.styled(
        fg.time_history_figure,
        table,
        frame,
        activation_s=act,
        settling_time_s=settling_s,
        transient_s=transient,
        steady_s=steady,
        activation_line=released,
        transient_from_s=onset,
    )
    caption = _time_history_caption(item, table, frame, settling_s, released, path, onset)
    out.time_history = render(f"th-{run.id}", f"Time histories, run {run.id}", caption, fig)
    out.length = _length_entry(campaign, run, path, origin)
    if frame is not None:
        out.frame = frame
        out.overlay = _overlay(campaign, item, frame, overlay)
    return out


def _signal_kind(item: RunInputs, path: Path) -> str:
    """What the drawn signal is: raw, cleaned, or passed through unchanged by the cleaning
    (the specs the process stage stored in the clean file say which)."""
    if path != item.clean_path:
        return "raw (not yet cleaned)"
    processing = item.processing
    if processing.get("measured") is False:
        return "recorded (too short to clean or measure)"
    stored = processing.get("cleaning") or {}
    if stored and not any(spec.get("applied", True) for spec in stored.values()):
        return "recorded (outlier removal not applied)"
    return "cleaned"


def _time_history_caption(
    item: RunInputs,
    table: fg.Trace | None,
    frame: fg.Trace | None,
    settling_s: float | None,
    released: bool,
    path: Path,
    onset_s: float | None = None,
) -> str:
    """What the time-history figure draws: its channels, how, and the marks on it."""
    run = item.run
    drawn = [
        f"{name} ({colour})"
        for trace, name, colour in ((table, "table", "grey"), (frame, "frame", "blue"))
        if trace is not None
    ]
    origin = (
        "simulated by the virtual stand"
        if data_origin(item.raw_meta) != "measured"
        else ("measured")
    )
    kind = _signal_kind(item, path)
    long = any(t is not None and t.band is not None for t in (table, frame))
    how = "as a min/max envelope over the whole run" if long else "every sample of the run"
    start = f"the release at {run.activation_s:g} s" if released else "the start"
    later = onset_s is not None and onset_s > max(run.activation_s, 0.0) + 1e-9
    if later:
        start = f"the decay's onset at {onset_s:.3g} s"
    text = (
        f"Run {run.id}{_setting_suffix(run)}: {' and '.join(drawn)} "
        f"acceleration, {origin}, {kind} signal, {how}"
    )
    if released:
        text += f"; dashed line: the release (activation) at {run.activation_s:g} s"
    if settling_s:
        text += f"; shaded: the transient, {settling_s:.2f} s"
        if later:
            text += f" from the decay's onset at {onset_s:.3g} s"
    return text + f". Middle: the first seconds after {start}; right: the last {DETAIL_S:g} s."


def _rate_of(time_s: np.ndarray) -> float:
    """The sample rate of a time column without a recorded one (median interval)."""
    return 1.0 / float(np.median(np.diff(time_s))) if time_s.size > 1 else 1.0


def _overlay_spans(run: Run, start_s: float, end_s: float) -> list[tuple[float, float]]:
    """The overlay's windows: the first and the last seconds after the activation."""
    start = max(run.activation_s, start_s)
    return [(start, start + OVERLAY_S), (max(end_s - OVERLAY_S, start), end_s + 1e-9)]


def _overlay(
    campaign: Campaign, item: RunInputs, measured: fg.Trace, spans: list[tuple[float, float]]
) -> FigureEntry | None:
    """The run's row of the model-against-measurement figure: measured and simulated frame
    signal over the overlay windows."""
    if item.sim_meta is None:
        return None
    _, sim = _traces(campaign, item.sim_path, spans)
    if sim is None:
        return None
    run = item.run
    pairs = [
        (
            fg.Trace(
                data_origin(item.raw_meta), *signals.window(measured.time_s, measured.values, a, b)
            ),
            fg.Trace("model", *signals.window(sim.time_s, sim.values, a, b)),
        )
        for a, b in spans
    ]
    fig = fg.styled(fg.overlay_row_figure, run_label(run), pairs)
    return render(f"overlay-{run.id}", f"Model against measurement, run {run.id}", "", fig)


def overlay_entry(runs: list[RunFigures]) -> FigureEntry | None:
    """One figure: model over measurement, one row per run with a simulated matching case."""
    rows = [r.overlay for r in runs if r.overlay is not None]
    if not rows:
        return None
    origins = {getattr(r, "origin", "measured") for r in runs if r.overlay is not None}
    origin = origins.pop() if len(origins) == 1 else "measured or virtual stand"
    recorded = "recorded by the virtual stand" if origin == "virtual stand" else origin
    caption = (
        f"Frame acceleration of the run, {recorded} (blue), and of the model's matching case "
        f"(orange), one row per run: the first {OVERLAY_S:g} s after the activation (left) and "
        f"the last {OVERLAY_S:g} s of the run (right). The model is driven by the run's "
        f"{'' if origin == 'virtual stand' else 'measured '}table acceleration."
    )
    return FigureEntry(
        "overlays",
        "Model against measurement",
        caption,
        "".join(row.svg for row in rows),
        axis_labels=[labels for row in rows for labels in row.axis_labels],
        rows=True,
    )


def campaign_origin(inputs: ReportInputs) -> str:
    """Where the campaign's run data come from: "measured", "virtual stand", or both."""
    origins = set(run_origins(inputs).values())
    if len(origins) == 1:
        return origins.pop()
    return "measured and virtual stand" if origins else "measured"


def comparison_entry(campaign: Campaign, runs: list[RunFigures]) -> FigureEntry | None:
    """Each run with a reference drawn over its reference on shared axes (with and without
    the damper, tuned and detuned), one row per run."""
    by_id = {r.run_id: r for r in runs}
    pairs, names = [], []
    for run in campaign.runs:
        if run.reference is None:
            continue
        mine, ref = by_id.get(run.id), by_id.get(run.reference)
        if mine is None or ref is None or mine.frame is None or ref.frame is None:
            continue
        reference = campaign.run(run.reference)
        pairs.append(
            (
                fg.Trace(f"{run_label(reference)}, reference", ref.frame.time_s,
                         ref.frame.values, ref.frame.band),
                fg.Trace(run_label(run), mine.frame.time_s, mine.frame.values, mine.frame.band),
            )
        )  # fmt: skip
        names.append(f"{plain(run.id)} against {plain(reference.id)}")
    if not pairs:
        return None
    long = any(t.band is not None for pair in pairs for t in pair)
    fig = fg.styled(fg.comparison_figure, pairs, DETAIL_S if long else None)
    origins = {by_id[r.run_id].origin for r in runs if r.frame is not None}
    origin = origins.pop() if len(origins) == 1 else "measured or virtual stand"
    of = "recorded by the virtual stand" if origin == "virtual stand" else origin
    how = "as min/max envelopes over the whole run" if long else "every sample"
    caption = (
        f"Frame acceleration ({of}) of each run (blue) over that of its reference (grey), on "
        f"shared axes, {how}: {'; '.join(names)}."
    )
    if long:
        caption += f" Right: the last {DETAIL_S:g} s in full detail."
    return render("comparison", "Runs against their reference", caption, fig)
