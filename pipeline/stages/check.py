"""``aptmd run --check``: regenerate every report from the committed data and compare."""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from pipeline.config import load_campaign
from pipeline.layout import Layout
from pipeline.report.render import pdf_source_id
from pipeline.stages.run import run_pipeline


def check_reports(
    campaign_paths: Iterable[Path], root: Path, **options: Any
) -> tuple[list[str], list[str]]:
    """Regenerate every report in a temporary root from the same campaign files and raw data;
    return, for each campaign, the first committed output (processed files in the order they
    were written, then the HTML report, then the PDF) that differs from what the data and code
    produce, and notes.

    The HTML must be identical byte for byte. A PDF whose bytes differ passes, with a note,
    when it was drawn from the identical HTML (its document id says so). The fonts ship with
    the package and no installed font is used, so what can differ is the software that drew
    it: other versions of WeasyPrint, pydyf or fontTools (an install not made from the lock
    file), or of the system's Pango and HarfBuzz, which lay out its text.
    """
    import tempfile

    layout = Layout(root)
    problems, notes = [], []
    remove_abandoned_scratch(Path(tempfile.gettempdir()))
    with tempfile.TemporaryDirectory(prefix=f"{SCRATCH_PREFIX}{os.getpid()}-") as tmp:
        scratch = Layout(Path(tmp))
        paths = [Path(p) for p in campaign_paths]
        for path in paths:
            cid = load_campaign(path).id
            for src in sorted(layout.raw_dir(cid).glob("*.parquet")):
                _link_or_copy(src, scratch.raw_run(cid, src.stem))
            fitted = layout.fitted_parameters(cid)
            if fitted.exists():
                scratch.processed_dir(cid).mkdir(parents=True, exist_ok=True)
                shutil.copy2(fitted, scratch.fitted_parameters(cid))
        for result in run_pipeline(paths, scratch.root, force=True, **options):
            if result.status != "ok":
                problems.append(f"{result.id}: could not regenerate ({result.error})")
                continue
            first = _first_difference(layout, scratch, result.id)
            if first:
                problems.append(first)
                continue
            for made in (scratch.report_html(result.id), scratch.report_pdf(result.id)):
                committed = layout.reports_dir(result.id) / made.name
                if not committed.exists():
                    problems.append(f"{committed}: no committed report to check")
                    continue
                ours, theirs = made.read_bytes(), committed.read_bytes()
                if ours == theirs:
                    continue
                if made.suffix == ".pdf" and pdf_source_id(theirs) == pdf_source_id(ours):
                    notes.append(
                        f"{committed}: drawn from the same HTML report by other versions of "
                        "WeasyPrint, pydyf, fontTools or the system's Pango and HarfBuzz (its "
                        "bytes differ; its content does not)"
                    )
                else:  # the first that differs: the PDF is drawn from the HTML
                    problems.append(f"{committed}: differs from what the data and code produce")
                    break
    return problems, notes


SCRATCH_PREFIX = "aptmd-check-"
"""The scratch root of a check is ``aptmd-check-<pid>-<random>`` in the temporary folder."""


def remove_abandoned_scratch(folder: Path) -> list[Path]:
    """Remove the scratch roots that checks killed outright (SIGKILL, the out-of-memory
    killer, a power cut) left in ``folder``: those whose process is gone, owned by this user.
    Each holds a regenerated copy of a campaign's processed files (hundreds of MB for a
    campaign of 100 s runs), which nothing else would ever remove. Return those removed.
    (POSIX only: on Windows ``os.kill`` would end the process it asks about.)"""
    removed: list[Path] = []
    if os.name != "posix":
        return removed
    for scratch in folder.glob(f"{SCRATCH_PREFIX}*-*"):
        pid = scratch.name[len(SCRATCH_PREFIX) :].partition("-")[0]
        try:
            if not pid.isdigit() or _alive(int(pid)) or scratch.lstat().st_uid != os.getuid():
                continue
        except OSError:  # removed meanwhile by its own check or another one
            continue
        if scratch.is_dir() and not scratch.is_symlink():
            shutil.rmtree(scratch, ignore_errors=True)
            removed.append(scratch)
    return removed


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def _first_difference(layout: Layout, scratch: Layout, cid: str) -> str | None:
    """The first processed output, in the order they were written, whose committed copy
    differs from the one regenerated (None when all that are committed agree). Parquet files
    are compared by their columns (their metadata names library versions)."""
    import pyarrow.parquet as pq

    folder = scratch.processed_dir(cid)
    made = [
        p
        for p in folder.rglob("*")
        if p.is_file()
        and not any(part.startswith(".") for part in p.relative_to(folder).parts)
        and p.name != "manifest.json"
        and p != scratch.fitted_parameters(cid)
    ]
    for path in sorted(made, key=lambda p: p.stat().st_mtime_ns):
        committed = layout.processed_dir(cid) / path.relative_to(folder)
        if not committed.exists():
            continue
        if path.suffix == ".parquet":
            same = (
                pq.read_table(path)
                .replace_schema_metadata()
                .equals(pq.read_table(committed).replace_schema_metadata())
            )
        else:
            same = path.read_bytes() == committed.read_bytes()
        if not same:
            return f"{committed}: differs from what the data and code produce"
    return None


def _link_or_copy(src: Path, dst: Path) -> None:
    dst.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)
