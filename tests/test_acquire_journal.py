"""The journal and the recorder: every journalled chunk reaches the raw run, whatever stops it."""

from __future__ import annotations

import errno
import os
import threading
from pathlib import Path

import numpy as np
import pytest

from pipeline.acquire import journal as journal_module
from pipeline.acquire.base import Chunk
from pipeline.acquire.journal import (
    JOURNAL_NAME,
    JournalWriter,
    iter_journal,
    read_manifest,
    scan_journal,
    write_manifest,
)
from pipeline.acquire.recorder import finalise_journal, record_run
from pipeline.config import load_campaign
from pipeline.errors import DataError, HardwareError, RunExistsError, StageError
from pipeline.layout import Layout
from pipeline.stages.acquire import recover
from pipeline.store import read_raw_run


class ScriptedSource:
    """A source that delivers given chunks, then optionally raises."""

    kind = "virtual"

    def __init__(self, campaign, chunks, *, fail_with=None, rate_hz=100.0, total=None):
        self.channels = campaign.acquisition.channels
        self.requested_rate_hz = self.actual_rate_hz = rate_hz
        self.chunks = list(chunks)
        self.total_samples = total if total is not None else sum(c.samples for c in chunks)
        self.fail_with = fail_with
        self.warnings: list[str] = []
        self.closed = False

    def source_info(self):
        return {"kind": "virtual", "scripted": True}

    def start(self):
        return "2024-01-01T00:00:00+00:00"

    def read(self):
        if self.chunks:
            return self.chunks.pop(0)
        if self.fail_with is not None:
            raise self.fail_with
        return None

    def close(self):
        self.closed = True


def _chunks(n_chunks: int, size: int = 7, channels: int = 2) -> list[Chunk]:
    rng = np.random.default_rng(0)
    return [Chunk(rng.standard_normal((channels, size))) for _ in range(n_chunks)]


@pytest.fixture
def setup(campaign_file: Path):
    campaign = load_campaign(campaign_file)
    return Layout(campaign_file.parents[1]), campaign, campaign.run("l020")


def test_journal_round_trip_and_torn_tail(tmp_path: Path) -> None:
    chunks = _chunks(3)
    with JournalWriter(tmp_path / "j", 2) as writer:
        for i, chunk in enumerate(chunks):
            writer.append(chunk.data, overload_mask=0b10 if i == 1 else 0)
    path = tmp_path / "j" / JOURNAL_NAME
    full = path.read_bytes()
    info = scan_journal(tmp_path / "j")
    assert (info.records, info.samples, info.dropped_bytes) == (3, 21, 0)
    assert info.overload_chunks == [0, 1] and info.overload_first_sample == [None, 7]
    got = np.concatenate(list(iter_journal(tmp_path / "j")), axis=1)
    np.testing.assert_array_equal(got, np.concatenate([c.data for c in chunks], axis=1))
    path.write_bytes(full[:-5])  # a write cut short by a power cut
    info = scan_journal(tmp_path / "j")
    assert (info.records, info.samples) == (2, 14)
    assert info.dropped_bytes == len(full) - 5 - (16 + 2 * (24 + 2 * 7 * 8))
    corrupt = bytearray(full)
    corrupt[-3] ^= 0xFF  # a flipped byte fails the CRC
    path.write_bytes(bytes(corrupt))
    assert scan_journal(tmp_path / "j").records == 2


def test_journal_rejects_foreign_files(tmp_path: Path) -> None:
    (tmp_path / JOURNAL_NAME).write_bytes(b"not a journal at all....")
    with pytest.raises(DataError, match="not an aptmd journal"):
        scan_journal(tmp_path)
    with pytest.raises(DataError, match="no journal manifest"):
        read_manifest(tmp_path)
    with pytest.raises(ValueError, match="state"):
        write_manifest(tmp_path, {"state": "done"})


def test_complete_run_is_exact_and_journal_removed(setup) -> None:
    layout, campaign, run = setup
    chunks = _chunks(5)
    result = record_run(layout, campaign, run, ScriptedSource(campaign, chunks), note="hello")
    assert result.status == "complete" and result.samples == 35
    raw = read_raw_run(layout.raw_run("demo", "l020"))
    expected = np.concatenate([c.data for c in chunks], axis=1)
    np.testing.assert_array_equal(raw.channels["table"], expected[0])
    np.testing.assert_array_equal(raw.channels["frame"], expected[1])
    np.testing.assert_allclose(raw.time_s, np.arange(35) / 100.0, rtol=0, atol=1e-15)
    assert raw.meta["status"] == "complete" and raw.meta["note"] == "hello"
    assert raw.meta["start_time"] == "2024-01-01T00:00:00+00:00"
    assert raw.channel_meta["frame"]["role"] == "frame"
    assert not layout.journal_dir("demo", "l020").parent.exists()


def test_journal_folder_removed_by_another_run_ending_is_made_again(
    setup, monkeypatch: pytest.MonkeyPatch
) -> None:
    # `aptmd run --jobs 2` records two runs at once: one ending removes the then empty
    # .journal/ (remove_journal) just after the other made it and before it made its own folder
    layout, campaign, run = setup
    base = layout.journal_dir("demo", run.id).parent
    real_mkdir = Path.mkdir
    removed = []

    def mkdir(self: Path, *args, **kwargs) -> None:
        real_mkdir(self, *args, **kwargs)
        if self == base and not removed:
            removed.append(True)
            self.rmdir()  # the other worker's remove_journal

    monkeypatch.setattr(Path, "mkdir", mkdir)
    result = record_run(layout, campaign, run, ScriptedSource(campaign, _chunks(2)))
    assert removed and result.status == "complete" and result.samples == 14


def test_journal_folder_removed_by_another_run_ending_at_the_same_time(
    setup, monkeypatch: pytest.MonkeyPatch
) -> None:
    # the other worker's remove_journal takes the emptied .journal/ between this one's two steps
    from pipeline.acquire import recorder

    layout, campaign, run = setup
    real_rmtree = recorder.shutil.rmtree

    def rmtree(path: Path) -> None:
        real_rmtree(path)
        Path(path).parent.rmdir()

    monkeypatch.setattr(recorder.shutil, "rmtree", rmtree)
    result = record_run(layout, campaign, run, ScriptedSource(campaign, _chunks(2)))
    assert result.status == "complete" and result.samples == 14
    assert read_raw_run(layout.raw_run("demo", run.id)).meta["status"] == "complete"
    assert not layout.journal_dir("demo", run.id).parent.exists()


def test_driver_error_mid_run_keeps_what_was_read(setup) -> None:
    layout, campaign, run = setup
    source = ScriptedSource(campaign, _chunks(3), fail_with=HardwareError("boom -200279"), total=70)
    result = record_run(layout, campaign, run, source)
    assert result.status == "partial" and result.samples == 21 and source.closed
    assert isinstance(result.error, HardwareError)
    meta = read_raw_run(layout.raw_run("demo", "l020")).meta
    assert meta["status"] == "partial"
    assert any("boom -200279" in w for w in meta["warnings"])
    assert any("21 of 70 samples" in w for w in meta["warnings"])


def test_stop_event_gives_partial_run(setup) -> None:
    layout, campaign, run = setup
    stop = threading.Event()
    seen = []

    def on_chunk(chunk: Chunk, samples: int) -> None:
        seen.append(samples)
        if samples >= 14:
            stop.set()

    source = ScriptedSource(campaign, _chunks(6))
    result = record_run(layout, campaign, run, source, stop=stop, on_chunk=on_chunk)
    assert seen == [7, 14] and result.status == "partial" and result.samples == 14
    assert "interrupted" in result.stop_reason


def test_full_disk_stops_cleanly(setup, monkeypatch: pytest.MonkeyPatch) -> None:
    layout, campaign, run = setup
    real_write = os.write
    calls = {"n": 0}

    def write(fd: int, data) -> int:
        calls["n"] += 1
        if calls["n"] > 1 + 2 * 2:  # file header, then two chunks (header + payload each)
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_write(fd, data)

    monkeypatch.setattr(journal_module.os, "write", write)
    result = record_run(layout, campaign, run, ScriptedSource(campaign, _chunks(4)))
    assert result.status == "partial" and result.samples == 14
    assert "disk is full" in result.stop_reason
    assert read_raw_run(layout.raw_run("demo", "l020")).time_s.size == 14


def test_existing_run_and_pending_journal_are_refused(setup) -> None:
    layout, campaign, run = setup
    record_run(layout, campaign, run, ScriptedSource(campaign, _chunks(1)))
    refused = ScriptedSource(campaign, _chunks(1))
    with pytest.raises(RunExistsError, match="--replace"):
        record_run(layout, campaign, run, refused)
    assert refused.closed  # the hardware task is released
    record_run(layout, campaign, run, ScriptedSource(campaign, _chunks(2)), replace=True)
    assert read_raw_run(layout.raw_run("demo", "l020")).time_s.size == 14
    layout.journal_dir("demo", "l020").mkdir(parents=True)
    with pytest.raises(StageError, match="--recover"):
        record_run(layout, campaign, run, ScriptedSource(campaign, _chunks(1)), replace=True)


def _killed_journal(layout: Layout, campaign, run, n_chunks: int) -> np.ndarray:
    """Leave a journal as a process killed mid-run would (state 'acquiring')."""
    from pipeline.acquire.recorder import _new_manifest

    source = ScriptedSource(campaign, _chunks(n_chunks), total=1000)
    folder = layout.journal_dir(campaign.id, run.id)
    folder.mkdir(parents=True)
    manifest = _new_manifest(campaign, run, source, replace=False, note="")
    manifest["meta"]["start_time"] = source.start()
    write_manifest(folder, manifest)
    data = []
    with JournalWriter(folder, 2) as writer:
        while (chunk := source.read()) is not None:
            writer.append(chunk.data)
            data.append(chunk.data)
    return np.concatenate(data, axis=1)


def test_recover_finalises_a_killed_recording(setup) -> None:
    layout, campaign, run = setup
    expected = _killed_journal(layout, campaign, run, 4)
    stale = layout.raw_dir("demo") / ".l020.parquet.abc123.tmp"  # a finalisation cut short
    stale.write_bytes(b"PAR1 half a file")
    with open(layout.journal_dir("demo", "l020") / JOURNAL_NAME, "ab") as fh:
        fh.write(b"CHNK\x02\x00")  # a torn record header
    (result,) = recover(layout, campaign)
    assert result.status == "partial" and result.samples == 28
    raw = read_raw_run(layout.raw_run("demo", "l020"))
    np.testing.assert_array_equal(raw.channels["frame"], expected[1])
    assert any("interrupted" in w for w in raw.meta["warnings"])
    assert any("unfinished chunk" in w for w in raw.meta["warnings"])
    assert not stale.exists()
    assert recover(layout, campaign) == []


def test_recover_after_death_between_rename_and_cleanup(setup) -> None:
    layout, campaign, run = setup
    _killed_journal(layout, campaign, run, 2)
    folder = layout.journal_dir("demo", "l020")
    backup = {p.name: p.read_bytes() for p in folder.iterdir()}
    finalise_journal(folder, layout.raw_run("demo", "l020"))
    folder.mkdir(parents=True)
    for name, data in backup.items():
        (folder / name).write_bytes(data)
    before = layout.raw_run("demo", "l020").read_bytes()
    (result,) = recover(layout, campaign)
    assert result.samples == 14 and not folder.exists()
    assert layout.raw_run("demo", "l020").read_bytes() == before


def test_recovered_journal_never_overwrites_another_run(setup) -> None:
    layout, campaign, run = setup
    _killed_journal(layout, campaign, run, 2)
    folder = layout.journal_dir("demo", "l020")
    other = ScriptedSource(campaign, _chunks(1))
    other.start = lambda: "2025-05-05T00:00:00+00:00"  # another recording
    hidden = folder.rename(folder.parent.parent / "hidden")
    record_run(layout, campaign, run, other)
    folder.parent.mkdir(exist_ok=True)
    hidden.rename(folder)
    with pytest.raises(RunExistsError, match=r"journal .* is kept"):
        recover(layout, campaign)
    assert folder.exists()


def test_recover_leaves_a_live_recording_alone(setup) -> None:
    from pipeline.acquire.journal import journal_lock

    layout, campaign, run = setup
    _killed_journal(layout, campaign, run, 2)
    folder = layout.journal_dir("demo", "l020")
    with journal_lock(folder), pytest.raises(StageError, match="another aptmd process"):
        recover(layout, campaign)  # as if the recording process were still alive
    assert folder.exists()
    (result,) = recover(layout, campaign)  # the holder is gone: the lock is free again
    assert result.samples == 14


def test_a_second_recording_during_a_live_one_says_it_is_in_progress(setup) -> None:
    from pipeline.acquire.journal import journal_lock

    layout, campaign, run = setup
    folder = layout.journal_dir("demo", "l020")
    folder.mkdir(parents=True)
    with journal_lock(folder), pytest.raises(StageError, match="is in progress") as info:
        record_run(layout, campaign, run, ScriptedSource(campaign, _chunks(1)))
    assert "interrupted" not in str(info.value)
    with pytest.raises(StageError, match=r"an interrupted recording .* --recover"):
        record_run(layout, campaign, run, ScriptedSource(campaign, _chunks(1)))


def test_a_disk_full_recording_is_recovered_as_disk_full(
    setup, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The disk fills mid-run: neither the manifest nor the raw file can be written; once space
    is freed, --recover says the disk was full, not that the process was killed."""
    from pipeline.acquire import recorder

    layout, campaign, run = setup
    real_write, real_manifest = os.write, recorder.write_manifest
    calls = {"n": 0}

    def write(fd: int, data) -> int:
        calls["n"] += 1
        if calls["n"] > 1 + 2 * 2:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_write(fd, data)

    def manifest(folder, doc) -> None:
        if calls["n"] > 1 + 2 * 2:
            raise OSError(errno.ENOSPC, "No space left on device")
        real_manifest(folder, doc)

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(journal_module.os, "write", write)
    with monkeypatch.context() as m:
        m.setattr(recorder, "write_manifest", manifest)
        m.setattr(recorder, "RunWriter", full)
        with pytest.raises(StageError, match=r"No space left on device\); free disk space"):
            record_run(layout, campaign, run, ScriptedSource(campaign, _chunks(4)))
    monkeypatch.setattr(journal_module.os, "write", real_write)
    (result,) = recover(layout, campaign)
    assert result.status == "partial" and result.samples == 14
    warnings = read_raw_run(layout.raw_run("demo", "l020")).meta["warnings"]
    assert any("the disk was full" in w for w in warnings)
    assert not any("process killed" in w for w in warnings)


@pytest.mark.parametrize("where", ["payload", "header"])
def test_a_journal_damaged_in_its_middle_is_kept_not_cut(setup, where: str) -> None:
    """A flipped bit in the second of four records: the two after it were confirmed on disk,
    so the recovery refuses (naming the record) and keeps the journal, instead of dropping
    them as a torn final write."""
    from pipeline.errors import DataError

    layout, campaign, run = setup
    _killed_journal(layout, campaign, run, 4)
    folder = layout.journal_dir("demo", "l020")
    path = folder / JOURNAL_NAME
    data = bytearray(path.read_bytes())
    record = 24 + 2 * 7 * 8
    data[16 + record + (30 if where == "payload" else 1)] ^= 0x10  # the record's data or magic
    path.write_bytes(bytes(data))
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    with pytest.raises(DataError, match=r"record 2 \(at byte 152\) is damaged and intact"):
        recover(layout, campaign)
    assert {p.name: p.read_bytes() for p in folder.iterdir() if p.name != "lock"} == {
        k: v for k, v in before.items() if k != "lock"
    }
    assert not layout.raw_run("demo", "l020").exists()
