"""Where every file lives: the only module that knows the folder layout under the root.

```
campaigns/<id>.toml
raw/<id>/<run>.parquet                     written once, never modified
raw/<id>/.journal/<run>/                   acquisition journal while a run records
processed/<id>/clean/<run>.parquet         cleaned signals with outlier flags
processed/<id>/sim/<run>.parquet           simulated matching cases
processed/<id>/studies/<kind>/...          simulation-only studies
processed/<id>/metrics.parquet|.csv, errors.parquet, spectra.parquet, fitted_parameters.json
processed/<id>/manifest.json               what each stage consumed (incremental runs)
processed/<id>/summaries/<run>.json, <run>.steady.parquet  a run's measurements, for the tables
processed/<id>/figures/<run>.json, <run>.<figure>.svg, campaign.json  report figures
reports/<id>/report.html, report.pdf
```
Every id is validated again here, so no path can escape the root.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from pipeline.config import validate_id


@dataclass(frozen=True)
class Layout:
    root: Path

    def __post_init__(self) -> None:
        object.__setattr__(self, "root", Path(self.root).resolve())

    @property
    def campaigns_dir(self) -> Path:
        return self.root / "campaigns"

    def raw_dir(self, cid: str) -> Path:
        return self.root / "raw" / validate_id(cid, "campaign id")

    def raw_run(self, cid: str, rid: str) -> Path:
        return self.raw_dir(cid) / f"{validate_id(rid, 'run id')}.parquet"

    def journal_dir(self, cid: str, rid: str) -> Path:
        return self.raw_dir(cid) / ".journal" / validate_id(rid, "run id")

    def processed_dir(self, cid: str) -> Path:
        return self.root / "processed" / validate_id(cid, "campaign id")

    def clean_run(self, cid: str, rid: str) -> Path:
        return self.processed_dir(cid) / "clean" / f"{validate_id(rid, 'run id')}.parquet"

    def run_summary(self, cid: str, rid: str) -> tuple[Path, Path]:
        """What processing one run produced for the campaign tables: the summary (JSON) and
        the cleaned steady window (Parquet)."""
        folder = self.processed_dir(cid) / "summaries"
        rid = validate_id(rid, "run id")
        return folder / f"{rid}.json", folder / f"{rid}.steady.parquet"

    def figures_dir(self, cid: str) -> Path:
        """The report's figures drawn ahead of it: a folder per run (``runs/<run>``) and one for
        the campaign's tables (``campaign``)."""
        return self.processed_dir(cid) / "figures"

    def run_figures(self, cid: str, rid: str) -> Path:
        """The folder of one run's report figures: ``<key>.svg`` files and their description,
        ``figures.json``."""
        return self.figures_dir(cid) / "runs" / validate_id(rid, "run id")

    def campaign_figures(self, cid: str) -> Path:
        """The folder of the campaign figures drawn from its tables (as a run's)."""
        return self.figures_dir(cid) / "campaign"

    def sim_run(self, cid: str, rid: str) -> Path:
        return self.processed_dir(cid) / "sim" / f"{validate_id(rid, 'run id')}.parquet"

    def study_dir(self, cid: str, kind: str) -> Path:
        return self.processed_dir(cid) / "studies" / validate_id(kind, "study kind")

    def metrics(self, cid: str) -> Path:
        return self.processed_dir(cid) / "metrics.parquet"

    def errors(self, cid: str) -> Path:
        return self.processed_dir(cid) / "errors.parquet"

    def spectra(self, cid: str) -> Path:
        return self.processed_dir(cid) / "spectra.parquet"

    def fitted_parameters(self, cid: str) -> Path:
        return self.processed_dir(cid) / "fitted_parameters.json"

    def manifest(self, cid: str) -> Path:
        return self.processed_dir(cid) / "manifest.json"

    def lock(self, cid: str) -> Path:
        return self.processed_dir(cid) / ".lock"

    def reports_dir(self, cid: str) -> Path:
        return self.root / "reports" / validate_id(cid, "campaign id")

    def report_html(self, cid: str) -> Path:
        return self.reports_dir(cid) / "report.html"

    def report_pdf(self, cid: str) -> Path:
        return self.reports_dir(cid) / "report.pdf"
