"""Recovering the journals that interrupted recordings left: each is finalised into its raw
run (:func:`~pipeline.acquire.recorder.finalise_journal`), salvaged when it is damaged in its
middle and that is asked (:func:`~pipeline.acquire.salvage.salvage_journal`), or removed when
it never held a sample."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from pipeline.acquire.journal import (
    JOURNAL_NAME,
    MANIFEST_NAME,
    DamagedJournalError,
    journal_lock,
    read_manifest,
)
from pipeline.acquire.recorder import RecordResult, finalise_journal, remove_journal
from pipeline.acquire.salvage import salvage_journal
from pipeline.config_rules import shortened_id
from pipeline.errors import DataError

if TYPE_CHECKING:
    from pipeline.layout import Layout


def pending_journals(layout: Layout, campaign_id: str) -> list[Path]:
    """Journal folders of a campaign left by interrupted recordings, sorted by run id."""
    base = layout.raw_dir(campaign_id) / ".journal"
    if not base.is_dir():
        return []
    return sorted(p for p in base.iterdir() if p.is_dir())


def recovered_run_id(folder: Path) -> str:
    """The run id a journal's recording is recovered under: the journal's own, or, for a
    journal left under an id that can no longer name a file (longer than ids may be, written
    before ids were limited), :func:`~pipeline.config_rules.shortened_id` of it."""
    return shortened_id(folder.name)


def _never_journalled(folder: Path) -> bool:
    """Whether ``folder`` has no journal file and a manifest that is absent or as aptmd wrote
    it (a damaged one is something else, and is kept for a person to look at)."""
    if (folder / JOURNAL_NAME).exists():
        return False
    try:
        read_manifest(folder)
    except DataError:
        return not (folder / MANIFEST_NAME).exists()
    return True


def _nothing_recorded(folder: Path) -> RecordResult:
    """Remove a journal folder whose journal file was never made: the recording was killed,
    or refused by the file system (a full disk, no inodes left), between the folder and its
    first byte; nothing was recorded, and the run is left to record."""
    remove_journal(folder)
    warning = (
        "the recording stopped before its journal file was made (killed, or the disk full): "
        "nothing was recorded, no run written"
    )
    return RecordResult(recovered_run_id(folder), "partial", 0, None, [warning])


def recover_journal(
    layout: Layout, campaign_id: str, folder: Path, *, salvage: bool = False
) -> RecordResult:
    """Finalise one leftover journal of ``campaign_id`` into its raw run (under
    :func:`recovered_run_id`); with ``salvage``, one damaged in its middle too
    (:func:`pipeline.acquire.salvage.salvage_journal`)."""
    if _never_journalled(folder):
        with journal_lock(folder):  # not a recording that is starting (it holds the lock)
            if _never_journalled(folder):
                return _nothing_recorded(folder)
    manifest = read_manifest(folder)
    if manifest.get("campaign") != campaign_id or manifest.get("run") != folder.name:
        raise DataError(
            f"{folder}: the manifest names campaign {manifest.get('campaign')!r} run "
            f"{manifest.get('run')!r}, not {campaign_id!r} / {folder.name!r}; left untouched"
        )
    run_id = recovered_run_id(folder)
    raw_path = layout.raw_run(campaign_id, run_id)
    with journal_lock(folder):
        # a finalisation killed half-way leaves the store's temporary file: drop it
        for stale in raw_path.parent.glob(f".{raw_path.name}.*.tmp"):
            stale.unlink(missing_ok=True)
        if salvage:
            return salvage_journal(folder, raw_path, run_id)
        try:
            return finalise_journal(folder, raw_path, run_id)
        except DamagedJournalError as exc:
            raise DamagedJournalError(
                f"{exc}; `aptmd acquire {campaign_id} --recover --salvage` writes the intact "
                "records before and after the damage into the raw run, stating the gap"
            ) from None
