"""The Python API for notebooks and scripts: one campaign's data, as pandas DataFrames.

>>> import pipeline
>>> camp = pipeline.open_campaign("paper-5hz", root=".")        # doctest: +SKIP
>>> camp.run("l020").clean["frame"].plot()                      # doctest: +SKIP

:func:`open_campaign` reads the campaign file as ``aptmd`` does and returns a
:class:`CampaignData`; its runs (:class:`RunData`) give the raw, cleaned and simulated signals
with their metadata, and the campaign gives the metrics, error and spectra tables and the report
paths. Nothing is computed here: the stages (``aptmd run`` or the commands one by one) write
what this reads, and a missing piece is an :class:`~pipeline.errors.AptmdError` naming the file
and the command that makes it, the same error the command line prints.
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Mapping
from functools import cached_property
from pathlib import Path
from typing import Any

from pipeline.config import Campaign, Run, load_campaign, resolve_campaign
from pipeline.errors import ConfigError, DataError
from pipeline.layout import Layout


def open_campaign(campaign: str | Path, root: str | Path | None = None) -> CampaignData:
    """Open a campaign's data for reading.

    Parameters
    ----------
    campaign : str or path
        A campaign file, or a campaign id under ``root/campaigns/`` (as the ``CAMPAIGN``
        argument of the commands).
    root : str or path, optional
        The project root holding ``campaigns/``, ``raw/``, ``processed/``, ``reports/``.
        Default: the folder above the campaign file's ``campaigns/`` folder when a file is
        given there, else the current directory (as ``aptmd --root``).

    Returns
    -------
    CampaignData

    Raises
    ------
    pipeline.errors.ConfigError
        The campaign file is missing or invalid (the message names the file, key and fix).
    """
    if root is None:
        given = Path(campaign)
        root = given.resolve().parent.parent if given.parent.name == "campaigns" else Path.cwd()
    root = Path(root)
    return CampaignData(load_campaign(resolve_campaign(campaign, root)), Layout(root))


def _frame(run_file: Any) -> Any:
    """A run file as a DataFrame indexed by ``time_s``; metadata in ``.attrs``."""
    import pandas as pd

    frame = pd.DataFrame(run_file.channels, index=pd.Index(run_file.time_s, name="time_s"))
    frame.attrs["aptmd"] = run_file.meta
    frame.attrs["channels"] = run_file.channel_meta
    return frame


def _need(path: Path, what: str, command: str) -> Path:
    if not path.exists():
        raise DataError(f"{path}: no {what} yet; run `{command}` first")
    return path


class RunData:
    """One run of a campaign: its settings and its signals.

    Each signal is a DataFrame indexed by ``time_s`` (seconds from the run start), one float
    column per channel in SI units (m/s^2); ``.attrs["aptmd"]`` holds the run's metadata
    document (status, rates, source, warnings, versions) and ``.attrs["channels"]`` each
    channel's (unit, role, sensitivity...). Signals are read once per object.
    """

    def __init__(self, campaign: CampaignData, run: Run) -> None:
        self.campaign = campaign
        self.config = run

    def __repr__(self) -> str:
        return f"<RunData {self.campaign.id}/{self.id}: {self.label or 'no label'}>"

    @property
    def id(self) -> str:
        return self.config.id

    @property
    def label(self) -> str:
        return self.config.label

    @property
    def length_m(self) -> float | None:
        return self.config.length_m

    @property
    def excitation_hz(self) -> float | None:
        return self.config.excitation_hz

    @property
    def raw_path(self) -> Path:
        return self.campaign.layout.raw_run(self.campaign.id, self.id)

    @property
    def has_raw(self) -> bool:
        return self.raw_path.exists()

    @cached_property
    def raw(self) -> Any:
        """The recorded signals (``raw/<campaign>/<run>.parquet``)."""
        from pipeline.store import read_raw_run

        cid = self.campaign.id
        how = f"aptmd ingest {cid}" if self.config.source else f"aptmd acquire {cid}"
        return _frame(read_raw_run(_need(self.raw_path, "raw run", how)))

    @cached_property
    def clean(self) -> Any:
        """The cleaned signals, with a boolean ``<channel>_outlier`` column per channel."""
        from pipeline.store import read_raw_run

        path = self.campaign.layout.clean_run(self.campaign.id, self.id)
        return _frame(read_raw_run(_need(path, "cleaned run", f"aptmd process {self.campaign.id}")))

    @cached_property
    def simulated(self) -> Any:
        """The model's matching case: the measured channels' columns (the frame's absolute
        acceleration) and the model states (``x_m``, ``phi_rad``, ...)."""
        from pipeline.stages.simulation_files import require_stand
        from pipeline.store import read_raw_run

        require_stand(self.campaign.config, "it simulates nothing, and run "
                      f"{self.id!r} has no simulated matching case")  # fmt: skip
        if not self.config.has_damper_setting:
            raise ConfigError(
                f"{self.campaign.config.path}: run {self.id!r} has no damper setting (no length_m "
                "and pendulum is not 'absent' or 'locked'), so `aptmd simulate` makes no matching "
                "case for it; a run with length_m, or with pendulum = 'absent' or 'locked', has one"
            )
        path = self.campaign.layout.sim_run(self.campaign.id, self.id)
        how = f"aptmd simulate {self.campaign.id}"
        return _frame(read_raw_run(_need(path, "simulated matching case", how)))

    @property
    def metrics(self) -> Any:
        """This run's rows of the campaign's metrics table (one per channel)."""
        table = self.campaign.metrics
        return table[table["run"] == self.id].reset_index(drop=True)


class CampaignData(Mapping[str, RunData]):
    """A campaign's data: a mapping of run id to :class:`RunData`, in the campaign's order,
    with the campaign's tables and reports. Tables are read once per object."""

    def __init__(self, config: Campaign, layout: Layout) -> None:
        self.config = config
        self.layout = layout
        self._runs = {run.id: RunData(self, run) for run in config.runs}

    def __repr__(self) -> str:
        return f"<CampaignData {self.id}: {len(self)} runs under {self.layout.root}>"

    def __getitem__(self, run_id: str) -> RunData:
        return self.run(run_id)

    def __iter__(self) -> Iterator[str]:
        return iter(self._runs)

    def __len__(self) -> int:
        return len(self._runs)

    @property
    def id(self) -> str:
        return self.config.id

    @property
    def title(self) -> str:
        return self.config.title

    @property
    def runs(self) -> list[RunData]:
        """The runs, in the campaign file's order."""
        return list(self._runs.values())

    def run(self, run_id: str) -> RunData:
        """One run by id (a :class:`~pipeline.errors.ConfigError` names the known ones)."""
        if run_id not in self._runs:
            self.config.run(run_id)  # raises, listing the runs
        return self._runs[run_id]

    def _table(self, path: Path, what: str, command: str) -> Any:
        from pipeline.store import read_table

        return read_table(_need(path, what, f"{command} {self.id}"))

    @cached_property
    def metrics(self) -> Any:
        """One row per run and channel: peaks, steady amplitude, reductions, settling time,
        measured excitation, transmissibility, model error (see the metric definitions)."""
        return self._table(self.layout.metrics(self.id), "metrics table", "aptmd process")

    @cached_property
    def errors(self) -> Any:
        """Model-vs-experiment error per run and interval."""
        return self._table(self.layout.errors(self.id), "error table", "aptmd process")

    @cached_property
    def spectra(self) -> Any:
        """Amplitude spectra and Welch PSDs per run and channel."""
        return self._table(self.layout.spectra(self.id), "spectra table", "aptmd process")

    @cached_property
    def fitted(self) -> dict[str, Any] | None:
        """The fitted stand parameters (``aptmd fit``), or None before a fit."""
        path = self.layout.fitted_parameters(self.id)
        return json.loads(path.read_text(encoding="utf-8")) if path.exists() else None

    @property
    def report_paths(self) -> dict[str, Path]:
        """The report files written so far: ``{"html": ..., "pdf": ...}`` (those present)."""
        paths = {"html": self.layout.report_html(self.id), "pdf": self.layout.report_pdf(self.id)}
        return {kind: path for kind, path in paths.items() if path.exists()}
