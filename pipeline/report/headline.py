"""The report's headline: each run's reduction against its reference (with the basis it rests
on), Table 1 with only the columns the campaign has, and the comparison with expected values.

The summary, Table 1 and the console table of ``aptmd process`` take their reductions from
:func:`headline_reduction`, so the three always agree. Its order: the steady amplitude, else the
peak, for a forced response; the damping ratio, else the settling time, else the peak, for a
free decay (a release or an impact, ``response_kind = "free_decay"``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from pipeline.report.tables import (
    DASH,
    Cell,
    Table,
    column_digits,
    frame_rows,
    num_cell,
    number,
    table_rows,
    text_cell,
)

if TYPE_CHECKING:
    import pandas as pd

    from pipeline.config import Campaign, Run

# (metrics column, what it measures, the direction a good damper moves it)
FORCED_BASES = (
    ("reduction_steady_pct", "steady amplitude", "reduction"),
    ("reduction_peak_pct", "peak", "reduction"),
)
FREE_DECAY_BASES = (
    ("damping_change_pct", "damping ratio", "increase"),
    ("reduction_settling_pct", "settling time", "reduction"),
    ("reduction_peak_pct", "peak", "reduction"),
)


@dataclass(frozen=True)
class Headline:
    """A run's headline change against its reference: ``value_pct`` of ``basis``."""

    column: str
    basis: str
    direction: str  # "reduction" (1 - run / reference) | "increase" (run / reference - 1)
    value_pct: float

    @property
    def _up(self) -> bool:
        """True when the run's metric is above its reference's."""
        return (self.direction == "increase") == (self.value_pct >= 0)

    @property
    def verb(self) -> str:
        """ "reduces" or "raises": the run's change against its reference, whichever way it
        went (a negative reduction raises), to be read with :attr:`magnitude_pct`."""
        return "raises" if self._up else "reduces"

    @property
    def verb_past(self) -> str:
        """ "falls" or "rises", as :attr:`verb`."""
        return "rises" if self._up else "falls"

    @property
    def magnitude_pct(self) -> float:
        """The size of the change in percent (its direction is in the verb)."""
        return abs(self.value_pct)

    @property
    def text(self) -> str:
        """E.g. "25.5 % peak reduction", "120.0 % damping ratio increase"."""
        return f"{self.value_pct:.1f} % {self.basis} {self.direction}"


def is_free_decay(row: dict[str, Any]) -> bool:
    return str(row.get("response_kind") or "") == "free_decay"


def headline_reduction(row: dict[str, Any]) -> Headline | None:
    """The first reduction the row has, in the order of the module's docstring (None: none)."""
    for column, basis, direction in FREE_DECAY_BASES if is_free_decay(row) else FORCED_BASES:
        value = number(row.get(column))
        if value is not None:
            return Headline(column, basis, direction, value)
    return None


def best_lengths(campaign: Campaign, metrics: pd.DataFrame | None) -> list[dict[str, Any]]:
    """Per nominal excitation frequency, the fixed-length damper run with the largest headline
    reduction (:func:`headline_reduction`: steady, else peak, ...);
    runs with a policy are not fixed lengths."""
    frames = frame_rows(metrics, campaign)
    best: dict[float | None, dict[str, Any]] = {}
    for run in campaign.runs:
        row = frames.get(run.id)
        if row is None or run.length_m is None or run.pendulum != "free":
            continue
        if getattr(run, "policy", None) is not None:
            continue  # retuned while it ran: its length_m is where the cable started
        head = headline_reduction(row)
        if head is None:
            continue
        current = best.get(run.excitation_hz)
        if current is None or head.value_pct > current["reduction_pct"]:
            best[run.excitation_hz] = {
                "run": run,
                "row": row,
                "reduction_pct": head.value_pct,
                "basis": head.basis,
                "headline": head,
            }
    return [best[k] for k in sorted(best, key=lambda k: (k is None, k or 0.0))]


def setting_text(run: Run) -> str | None:
    """The run's label, else its pendulum setting; None for foreign data without a label (its
    damper setting is not known, so "free" would be a guess)."""
    return run.label or (run.pendulum if run.has_damper_setting else None)


def headline_of(row: dict[str, Any], column: str) -> Headline | None:
    """The row's change in one of the headline columns (None when it has no value)."""
    for col, basis, direction in FREE_DECAY_BASES + FORCED_BASES:
        value = number(row.get(col))
        if col == column and value is not None:
            return Headline(col, basis, direction, value)
    return None


def _pm(value: object, std: object, digits: int) -> Cell:
    """A value with its standard deviation (or range) as "0.85 ± 0.02"; a dash when absent.

    A nonzero ± too small for ``digits`` decimals is never shown as zero: both then get the
    decimals of its second significant digit ("0.4400 ± 0.0015", not "0.44 ± 0.00")."""
    x, s = number(value), number(std)
    if x is None:
        return Cell(DASH, None, numeric=True)
    if s is None:
        return Cell(f"{x:.{digits}f}", x, numeric=True)
    if s != 0 and math.isfinite(s) and float(f"{s:.{digits}f}") == 0:
        digits = 1 - math.floor(math.log10(abs(s)))
        if digits > 9:  # far below the value's own resolution: the ± in exponent form
            return Cell(f"{x:.9f} ± {s:.1e}", x, numeric=True)
    return Cell(f"{x:.{digits}f} ± {s:.{digits}f}", x, numeric=True)


def _length_text(run: Run) -> Cell:
    if run.pendulum in ("absent", "locked"):
        return Cell(f"{run.pendulum}")
    if getattr(run, "policy", None) is not None:  # where the cable started: then retuned
        start = f"from {100 * run.length_m:.1f}, " if run.length_m else ""
        return Cell(f"{start}retuned")
    return num_cell(run.length_m, 1, 100.0)


def _measured_hz(frame: dict[str, Any], table: dict[str, Any]) -> float | None:
    return number(table.get("excitation_hz_measured")) or number(
        frame.get("excitation_hz_measured")
    )


# Metric columns: (title, metrics column, decimals, the column of its ± value or None); each is
# shown when some run has a value in it.
METRIC_COLUMNS = (
    ("Peak frame accel. (m/s²)", "peak_m_s2", 2, None),
    ("Steady frame amplitude (m/s²)", "steady_amplitude_m_s2", 2, None),
    ("Transmissibility (-)", "transmissibility", 3, "transmissibility_std"),
    ("Natural frequency (Hz)", "natural_frequency_hz", 3, "natural_frequency_hz_std"),
    ("Damping ratio, log. decrement (-)", "damping_ratio_logdec", 4, "damping_ratio_logdec_std"),
    ("Damping ratio, envelope fit (-)", "damping_ratio_envelope", 4, "damping_ratio_envelope_std"),
    ("Peak reduction (%)", "reduction_peak_pct", 1, None),
    ("Steady reduction (%)", "reduction_steady_pct", 1, None),
    ("Damping change (%)", "damping_change_pct", 1, None),
    ("Settling reduction (%)", "reduction_settling_pct", 1, None),
    ("Settling time (s)", "settling_time_s", 2, "settling_time_resolution_s"),
)


def _columns(campaign: Campaign, frames: dict[str, dict[str, Any]]) -> list[tuple[str, Any, str]]:
    """(title, cell builder (run, frame row, table row) -> Cell, when the column is shown)."""

    def metric(column: str, digits: int, std: str | None) -> Any:
        if std is None:
            return lambda run, f, t: num_cell(f.get(column), digits)
        return lambda run, f, t: _pm(f.get(column), f.get(std), digits)

    def excitation(run: Run, f: dict[str, Any], t: dict[str, Any]) -> Cell:
        return num_cell(_measured_hz(f, t), 3)

    out = [
        ("Run", lambda run, f, t: text_cell(run.id), "always"),
        ("Setting", lambda run, f, t: text_cell(setting_text(run)), "always"),
        ("Length (cm)", lambda run, f, t: _length_text(run), "setting"),
        ("Excitation, nominal (Hz)", lambda run, f, t: num_cell(run.excitation_hz, 2), "excited"),
        ("Excitation, measured (Hz)", excitation, "excited"),
    ]
    for title, column, digits, std in METRIC_COLUMNS:
        when = "always" if column == "peak_m_s2" else column
        if column.endswith("_m_s2"):  # an ambient record's accelerations can be milli-g
            digits = column_digits((f.get(column) for f in frames.values()), digits)
        out.append((title, metric(column, digits, std), when))
    out.append(("Model error (%)", metric("model_error_pct", 1, None), "model"))
    return out


def _shown(
    campaign: Campaign, when: str, frames: dict[str, dict[str, Any]], tables: dict[str, Any]
) -> bool:
    if when == "always":
        return True
    if when == "setting":
        return any(r.has_damper_setting for r in campaign.runs)
    if when == "excited":
        return any(r.excitation_hz for r in campaign.runs) or any(
            _measured_hz(frames.get(r.id, {}), tables.get(r.id, {})) for r in campaign.runs
        )
    if when == "model":
        return bool(campaign.simulates)
    return any(number(row.get(when)) is not None for row in frames.values())


def headline_table(
    campaign: Campaign, metrics: pd.DataFrame | None, origin: str = "measured"
) -> Table:
    """One row per run: the setting and the frame's metrics against the reference, with only
    the columns that apply to the campaign (a column no run has a value in is left out);
    ``origin`` says where the data come from (measured, virtual stand)."""
    frames, tables = frame_rows(metrics, campaign), table_rows(metrics)
    columns = [c for c in _columns(campaign, frames) if _shown(campaign, c[2], frames, tables)]
    rows = []
    for run in campaign.runs:
        f, t = frames.get(run.id, {}), tables.get(run.id, {})
        rows.append([build(run, f, t) for _, build, _ in columns])
    titles = [title for title, _, _ in columns]
    title = "Runs and their frame-acceleration metrics"
    if origin != "measured":
        title += f" ({origin})"
    return Table("headline", title, titles, rows, _note(titles, origin))


def _note(titles: list[str], origin: str = "measured") -> str:
    parts = [f"Frame channel, {origin}."]
    if "Peak reduction (%)" in titles or "Steady reduction (%)" in titles:
        parts.append("Reductions are 1 − metric(run) / metric(reference).")
    if "Steady frame amplitude (m/s²)" in titles:
        parts.append("The steady amplitude is the median per-cycle peak in the steady window.")
    if "Transmissibility (-)" in titles:
        parts.append(
            "Transmissibility: frame/table amplitude at the excitation frequency, ± its "
            "standard deviation from the two sine fits."
        )
    if "Damping change (%)" in titles:
        parts.append("Damping change: ζ(run) / ζ(reference) − 1.")
    if any(t.startswith("Damping ratio") or t.startswith("Natural") for t in titles):
        parts.append("Free-decay estimates are given ± their standard deviation.")
    if "Settling time (s)" in titles:
        parts.append(
            "The settling time (the paper's transient time) runs from the activation (or the "
            "run start; for a free decay, from its onset, where the response first leaves the "
            "band) to the last exit of the settling band, ± its time resolution where stated."
        )
    if "Model error (%)" in titles:
        parts.append("The model error is the frame-amplitude error of the simulated matching case.")
    parts.append("A dash: not measured or not applicable.")
    return " ".join(parts)


def comparisons(campaign: Campaign, metrics: pd.DataFrame | None) -> list[dict[str, Any]]:
    """The runs with a reference and a headline change against it, for the summary (runs
    with a length are the best-length statements instead); each change comes with its
    :func:`drive_note`."""
    frames, tables = frame_rows(metrics, campaign), table_rows(metrics)
    out = []
    for run in campaign.runs:
        row = frames.get(run.id)
        if row is None or not run.reference or run.length_m is not None:
            continue
        head = headline_reduction(row)
        if head is None:
            continue
        ref_row = frames.get(run.reference, {})
        damping = damping_evidence(row, ref_row)
        drives = (tables.get(run.id, {}), tables.get(run.reference, {}))
        others = []
        for column, basis, direction in FREE_DECAY_BASES if is_free_decay(row) else FORCED_BASES:
            value = number(row.get(column))
            if column != head.column and value is not None:
                other = Headline(column, basis, direction, value)
                others.append((other, drive_note(other, row, ref_row, *drives)))
        out.append(
            {
                "run": run,
                "reference": campaign.run(run.reference),
                "headline": head,
                "others": others,
                "peak": number(row.get("peak_m_s2")),
                "ref_peak": number(ref_row.get("peak_m_s2")),
                "zeta": number(row.get("damping_ratio_envelope")),
                "ref_zeta": number(ref_row.get("damping_ratio_envelope")),
                "free_decay": is_free_decay(row),
                "damping_shown": damping[0],
                "damping_note": damping[1],
                "drive_note": drive_note(head, row, ref_row, *drives),
            }
        )
    return out


DRIVE_CHANGE_PCT = 1.0
"""A table amplitude that differs from the reference's by more than this is said beside a
forced run's change: the frame follows its drive."""


def drive_note(
    head: Headline,
    row: dict[str, Any],
    ref_row: dict[str, Any],
    table: dict[str, Any],
    ref_table: dict[str, Any],
) -> str:
    """What qualifies a forced run's change in steady amplitude or peak when the table (the
    drive) changed too: the table's own change and the frame's against the drive; "" when
    the drive is the reference's within :data:`DRIVE_CHANGE_PCT`, or is not measured."""
    column = {"reduction_steady_pct": "steady_amplitude_m_s2", "reduction_peak_pct": "peak_m_s2"}
    key = column.get(head.column)
    if key is None:
        return ""
    f, fr, t, tr = (number(r.get(key)) for r in (row, ref_row, table, ref_table))
    if f is None or fr is None or t is None or tr is None or min(fr, t, tr) <= 0:
        return ""
    drive = 100.0 * (t / tr - 1.0)
    if abs(drive) <= DRIVE_CHANGE_PCT:
        return ""
    against = 100.0 * ((f / t) / (fr / tr) - 1.0)
    return (
        f"the table's {head.basis} {'rises' if drive > 0 else 'falls'} by {abs(drive):.1f} % "
        f"as well: against the drive, the frame's changes by {against:+.1f} %"
    )


def damping_evidence(row: dict[str, Any], ref_row: dict[str, Any]) -> tuple[bool, str]:
    """(whether the records show the damping-ratio change, what qualifies it).

    The change is shown when the envelope-fit ratios differ by more than twice their combined
    standard deviation and the logarithmic decrement, where both runs have one, moves the same
    way; otherwise the note says which test it fails, with the numbers."""
    z, zs = number(row.get("damping_ratio_envelope")), number(row.get("damping_ratio_envelope_std"))
    r, rs = (
        number(ref_row.get("damping_ratio_envelope")),
        number(ref_row.get("damping_ratio_envelope_std")),
    )
    if z is None or r is None:
        return False, ""
    notes = []
    if zs is not None and rs is not None:
        combined = (zs**2 + rs**2) ** 0.5
        if abs(z - r) <= 2.0 * combined:
            notes.append(
                f"the difference, {z - r:+.4f}, is within twice the two estimates' combined "
                f"standard deviation (±{combined:.4f})"
            )
    zl, rl = number(row.get("damping_ratio_logdec")), number(ref_row.get("damping_ratio_logdec"))
    if zl is not None and rl is not None and (zl - rl) * (z - r) <= 0:
        notes.append(f"the logarithmic decrement gives ζ {rl:.4f} → {zl:.4f}, the other way")
    if not notes:
        return True, ""
    return False, " and ".join(notes) + ": these records show no clear change in damping"


def expected_table(campaign: Campaign, metrics: pd.DataFrame | None, origin: str) -> Table | None:
    """The runs' peaks beside the expected values the campaign gives (``expected_peak_m_s2``,
    e.g. a paper's measurements), with the difference in percent. ``origin``: what aptmd's
    values are ("measured", "virtual stand")."""
    runs = [(r, r.expected_peak_m_s2) for r in campaign.runs if r.expected_peak_m_s2 is not None]
    if not runs:
        return None
    frames = frame_rows(metrics, campaign)
    rows = []
    for run, expected in runs:
        peak = number(frames.get(run.id, {}).get("peak_m_s2"))
        diff = None if peak is None else 100.0 * (peak / expected - 1.0)
        rows.append(
            [
                text_cell(run.id),
                text_cell(setting_text(run)),
                num_cell(expected, 2),
                text_cell(run.expected_note or None),
                num_cell(peak, 2),
                num_cell(diff, 1),
            ]
        )
    columns = [
        "Run", "Setting", "Expected peak (m/s²)", "Expected: source",
        f"Peak, {origin} (m/s²)", "Difference (%)",
    ]  # fmt: skip
    note = (
        f"Frame peak acceleration from aptmd ({origin}) beside the expected value the campaign "
        "file gives for the run; difference = peak / expected − 1."
    )
    return Table("expected", "Comparison with expected values", columns, rows, note)
