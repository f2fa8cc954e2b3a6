"""The figures of the paper's activation-time study: the frame's envelopes per activation
time and their amplitude spectra (the shared drawing helpers: :mod:`pipeline.report.figures`)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.report import signals
from pipeline.report.figures import (
    LINESTYLES,
    PALETTE,
    SPECTRUM_BINS,
    TIME,
    WIDTH_IN,
    Trace,
    envelope_band,
    fit_margins,
    new_figure,
)

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def activation_figure(cases: Sequence[Trace], activation_s: Sequence[float]) -> Figure:
    """The activation-time study: frame acceleration for each activation time (envelopes),
    one row each on a shared scale, the activation time dashed."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(WIDTH_IN, 0.75 + 0.95 * len(cases)))
    axes = fig.subplots(len(cases), 1, sharex=True, sharey=True, squeeze=False)[:, 0]
    fit_margins(fig, len(cases), 1, top_in=0.2)
    for i, (ax, case, t0) in enumerate(zip(axes, cases, activation_s, strict=True)):
        envelope_band(ax, case, PALETTE[i % len(PALETTE)])
        if t0 <= case.time_s[-1]:
            ax.axvline(t0, color="black", linestyle="--", linewidth=0.8)
        ax.set_ylabel("a (m/s²)")
        ax.set_title(case.label, loc="left", fontsize=8)
    axes[-1].set_xlabel(TIME)  # shared by the rows above
    return fig


def activation_spectra_figure(
    spectra: Sequence[tuple[str, np.ndarray, np.ndarray]], excitation_hz: float | None = None
) -> Figure:
    """Frame amplitude spectra of the activation study, one line per activation time: on a
    log scale over the whole band (left), on a linear scale around the excitation (right)."""
    fig, (ax, ax_zoom) = new_figure(2.7, 2, top_in=0.5)
    top = max((float(np.max(a)) for _, _, a in spectra if len(a)), default=1.0)
    span = (0.96 * excitation_hz, 1.04 * excitation_hz) if excitation_hz else None
    for i, (label, f, a) in enumerate(spectra):
        style: dict[str, Any] = {"color": PALETTE[i % len(PALETTE)], "linestyle": LINESTYLES[i % 4]}
        floor = np.maximum(a, top * 1e-10)
        ax.semilogy(*signals.envelope_line(f, floor, SPECTRUM_BINS), label=label, **style)
        near = slice(None) if span is None else (f >= span[0]) & (f <= span[1])
        ax_zoom.plot(f[near], a[near], label=label, **style)  # every bin: the peaks are narrow
    ax.set(xlabel="Frequency (Hz)", ylabel="Amplitude (m/s²)")
    ax.set_ylim(top * 1e-9, top * 3)
    ax_zoom.set(xlabel="Frequency (Hz)", ylabel="Amplitude (m/s²)")
    ax_zoom.set_ylim(0.0, top * 1.1)
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="upper center", ncols=4, frameon=False)
    return fig
