"""Salvaging a journal damaged in its middle: every intact record reaches the raw run at its
recorded time, the gap is stated, and the journal is kept until (and after) the file is sealed.

The journals are written by the real recorder in a real acquisition process killed with
SIGKILL (once per module; each test works on a copy), then damaged as a disk would damage them.
"""

from __future__ import annotations

import errno
import shutil
import signal
from pathlib import Path

import numpy as np
import pytest
from conftest import write_campaign
from test_acquire_process import LONG, _expected, _start, _wait_for_records
from typer.testing import CliRunner

from pipeline.acquire.journal import (
    FILE_HEADER,
    JOURNAL_NAME,
    RECORD_HEADER,
    JournalWriter,
    read_manifest,
    write_manifest,
)
from pipeline.acquire.salvage import SALVAGED_DIR, plan_salvage
from pipeline.cli import app
from pipeline.config import load_campaign
from pipeline.errors import DataError
from pipeline.integrity import verify_raw_run
from pipeline.layout import Layout
from pipeline.store import read_raw_run

RECORDS = 6


@pytest.fixture(scope="module")
def killed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A root whose run l020 was being recorded when the process was SIGKILLed."""
    root = tmp_path_factory.mktemp("killed")
    write_campaign(root, LONG)
    folder = Layout(root).journal_dir("demo", "l020")
    process = _start(root)
    _wait_for_records(folder, RECORDS, process)
    process.send_signal(signal.SIGKILL)
    process.communicate(timeout=10)
    assert read_manifest(folder)["state"] == "acquiring"
    return root


@pytest.fixture
def root(killed: Path, tmp_path: Path) -> Path:
    copy = tmp_path / "lab"
    shutil.copytree(killed, copy)
    return copy


def _records(folder: Path) -> list[tuple[int, int]]:
    """(byte offset, samples) of each record of a journal, read from the bytes."""
    data = (folder / JOURNAL_NAME).read_bytes()
    at, out = FILE_HEADER.size, []
    while at + RECORD_HEADER.size <= len(data):
        _, channels, samples, _, _ = RECORD_HEADER.unpack_from(data, at)
        size = RECORD_HEADER.size + channels * samples * 8
        if at + size > len(data):
            break
        out.append((at, samples))
        at += size
    return out


def _flip(folder: Path, byte: int) -> None:
    path = folder / JOURNAL_NAME
    data = bytearray(path.read_bytes())
    data[byte] ^= 0x10
    path.write_bytes(bytes(data))


def _cli(root: Path, *args: str):
    return CliRunner().invoke(app, ["--root", str(root), *args])


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.name != "lock"}


@pytest.mark.slow
@pytest.mark.parametrize("where", ["payload", "header", "two records"])
def test_salvage_keeps_every_intact_record_at_its_time(root: Path, where: str) -> None:
    layout = Layout(root)
    folder = layout.journal_dir("demo", "l020")
    records = _records(folder)
    assert len(records) >= RECORDS
    (at2, n2), (_, n3) = records[2], records[3]
    damaged = [2, 3] if where == "two records" else [2]
    if where == "payload":
        _flip(folder, at2 + RECORD_HEADER.size + 100)
    else:
        for i in damaged:  # the record's magic: its header no longer tells its length
            _flip(folder, records[i][0] + 1)
    before = _snapshot(folder)

    refused = _cli(root, "acquire", "demo", "--recover")
    assert refused.exit_code == 1
    (line,) = refused.output.strip().splitlines()
    assert line.startswith("Error: ") and "record 3 (at byte" in line
    assert "aptmd acquire demo --recover --salvage" in line
    assert _snapshot(folder) == before and not layout.raw_run("demo", "l020").exists()

    result = _cli(root, "acquire", "demo", "--recover", "--salvage")
    assert result.exit_code == 0, result.output
    lost = n2 + (n3 if where == "two records" else 0)
    total = sum(n for _, n in records)
    kept = total - lost
    assert f"l020: partial, {kept:,} samples per channel" in result.output
    first = sum(n for _, n in records[:2])
    assert f"gap: {lost} samples per channel lost at t = {first / 1000:.6g}-" in result.output
    raw_path = layout.raw_run("demo", "l020")
    verify_raw_run(raw_path)
    raw = read_raw_run(raw_path)
    assert raw.meta["status"] == "partial"
    assert raw.meta["gaps"] == [
        {
            "after_sample": first,
            "samples_lost": lost,
            "start_s": first / 1000,
            "end_s": (first + lost) / 1000,
            "journal_bytes": [
                at2,
                at2 + sum(RECORD_HEADER.size + 16 * records[i][1] for i in damaged),
            ],
        }
    ]
    index = np.r_[0:first, first + lost : total]  # the samples kept, by their index
    np.testing.assert_array_equal(raw.time_s, index / 1000.0)
    expected = _expected(root, total)
    np.testing.assert_array_equal(raw.channels["table"], expected[0][index])
    np.testing.assert_array_equal(raw.channels["frame"], expected[1][index])
    assert any("salvaged from a journal damaged in its middle" in w for w in raw.meta["warnings"])
    # the journal is kept, byte for byte, beside the raw runs
    assert not folder.exists()
    moved = layout.raw_dir("demo") / SALVAGED_DIR / "l020"
    assert _snapshot(moved) == before
    assert f"the damaged journal is kept in {moved}" in result.output.replace("\n", " ")
    assert (
        "no interrupted recording to recover" in _cli(root, "acquire", "demo", "--recover").output
    )


@pytest.mark.slow
def test_process_measures_the_longest_intact_stretch_of_a_salvaged_run(root: Path) -> None:
    """A real salvaged journal (record 2 damaged): process measures the stretch after the gap
    (the longer one) as a run of its own, with a warning naming it; the cleaned file holds
    that stretch at its recorded times; simulate refuses the run in one line, aptmd run leaves
    it unsimulated with a notice (exit 0), and the report says why it has no matching case."""
    import re

    import pandas as pd

    layout = Layout(root)
    folder = layout.journal_dir("demo", "l020")
    records = _records(folder)
    _flip(folder, records[1][0] + 200)
    assert _cli(root, "acquire", "demo", "--recover", "--salvage").exit_code == 0
    raw = read_raw_run(layout.raw_run("demo", "l020"))
    before = records[0][1]
    lost = records[1][1]
    after = raw.time_s.size - before
    assert after > before  # the longest stretch is the one after the gap
    start_s = (before + lost) / 1000.0

    result = _cli(root, "process", "demo")
    assert result.exit_code == 0, result.output
    said = (
        f"salvaged run with 1 gap(s), {lost} samples per channel lost at t = "
        f"{before / 1000:.6g}-{start_s:.6g} s: measured over its longest intact stretch only, "
        f"t = {start_s:.6g}-{start_s + (after - 1) / 1000:.6g} s ({after} of {raw.time_s.size} "
        "samples per channel kept in the file, stretch 2 of 2); the gaps and the other "
        "stretches were skipped, not interpolated"
    )
    assert said in result.output.replace("\n", " ")
    clean = read_raw_run(layout.clean_run("demo", "l020"))
    np.testing.assert_array_equal(clean.time_s, raw.time_s[before:])  # recorded times kept
    assert not np.any(np.diff(clean.time_s) > 1.5e-3)  # no gap inside
    metrics = pd.read_parquet(layout.metrics("demo")).set_index(["run", "channel"])
    row = metrics.loc[("l020", "frame")]
    assert said in row["warnings"]
    assert np.isfinite(row["steady_amplitude_m_s2"]) and row["steady_amplitude_m_s2"] > 0
    # the same metrics as the stretch's samples written as a run of their own, without gaps
    from pipeline.store import write_run

    alone = root.parent / "alone"
    shutil.copytree(root / "campaigns", alone / "campaigns")
    meta = {k: v for k, v in raw.meta.items() if k != "gaps"}
    write_run(Layout(alone).raw_run("demo", "l020"), raw.time_s[before:],
              {n: v[before:] for n, v in raw.channels.items()}, raw.channel_meta, meta)  # fmt: skip
    assert _cli(alone, "process", "demo").exit_code == 0
    other = pd.read_parquet(Layout(alone).metrics("demo")).set_index(["run", "channel"])
    for key in ("steady_amplitude_m_s2", "peak_m_s2", "excitation_hz", "rms_m_s2"):
        if key in metrics.columns:
            np.testing.assert_allclose(
                metrics[key].to_numpy(dtype=float), other[key].to_numpy(dtype=float), rtol=1e-12
            )

    refused = _cli(root, "simulate", "demo", "--run", "l020")
    assert refused.exit_code == 1
    (line,) = [x for x in refused.output.strip().splitlines() if x.startswith("Error")]
    assert "l020.parquet: the run has 1 gap(s)" in line and "has no matching case" in line
    whole = _cli(root, "simulate", "demo")
    assert (
        "not simulated: l020 (salvaged from a damaged journal and measured over an intact "
        "stretch after a gap" in " ".join(whole.output.split())
    )
    assert not layout.sim_run("demo", "l020").exists()

    ran = _cli(root, "run", "demo")
    assert ran.exit_code == 0, ran.output
    assert re.search(r"simulate/l020 +blocked +salvaged from a damaged journal", ran.output)
    text = re.sub(r"\s+", " ", layout.report_html("demo").read_text())
    assert "its metrics are measured over its longest intact stretch" in text
    assert "it has no simulated matching case: one driven from a stretch after a gap" in text
    assert "measured over its longest intact stretch only, t = " in text  # the warning


@pytest.mark.slow
def test_aptmd_run_names_the_damaged_journal_and_the_salvage(root: Path) -> None:
    folder = Layout(root).journal_dir("demo", "l020")
    _flip(folder, _records(folder)[2][0] + 50)
    before = _snapshot(folder)
    result = _cli(root, "run", "demo")
    assert result.exit_code == 1
    assert "aptmd acquire demo --recover --salvage" in result.output
    assert _snapshot(folder) == before


@pytest.mark.slow
def test_nothing_leaves_the_journal_until_the_raw_file_is_sealed(
    root: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A disk that fills while the salvaged run is written: no raw file, no temporary file,
    the journal as it was; then the salvage completes."""
    from pipeline import store

    layout = Layout(root)
    folder = layout.journal_dir("demo", "l020")
    _flip(folder, _records(folder)[2][0] + 50)
    before = _snapshot(folder)
    real_write = store.RunWriter.write

    def full(self, columns):
        real_write(self, columns)
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(store.RunWriter, "write", full)
    result = _cli(root, "acquire", "demo", "--recover", "--salvage")
    assert result.exit_code == 1
    assert "No space left" in result.output or "disk is full" in result.output
    assert _snapshot(folder) == before
    assert [p.name for p in layout.raw_dir("demo").iterdir()] == [".journal"]
    monkeypatch.undo()
    assert _cli(root, "acquire", "demo", "--recover", "--salvage").exit_code == 0
    assert layout.raw_run("demo", "l020").exists()


@pytest.mark.slow
def test_killed_after_the_seal_the_salvage_only_moves_the_journal(root: Path) -> None:
    layout = Layout(root)
    folder = layout.journal_dir("demo", "l020")
    _flip(folder, _records(folder)[3][0] + 60)
    backup = root.parent / "backup"
    shutil.copytree(folder, backup)
    assert _cli(root, "acquire", "demo", "--recover", "--salvage").exit_code == 0
    sealed = layout.raw_run("demo", "l020").read_bytes()
    shutil.rmtree(layout.raw_dir("demo") / SALVAGED_DIR)
    shutil.copytree(backup, folder)  # as if killed between the seal and the move
    result = _cli(root, "acquire", "demo", "--recover", "--salvage")
    assert result.exit_code == 0, result.output
    assert layout.raw_run("demo", "l020").read_bytes() == sealed
    assert not folder.exists() and (layout.raw_dir("demo") / SALVAGED_DIR / "l020").exists()


def test_salvage_without_recover_is_a_usage_error(tmp_path: Path) -> None:
    write_campaign(tmp_path, LONG)
    result = _cli(tmp_path, "acquire", "demo", "--salvage")
    assert result.exit_code == 2 and "--salvage goes with --recover" in result.output


def test_a_gap_whose_size_is_unknown_is_refused_and_the_journal_kept(campaign_file: Path) -> None:
    """Records of different sizes and a damaged header: the samples after the gap cannot be
    placed in time, so nothing is written."""
    from test_acquire_journal import ScriptedSource, _chunks

    from pipeline.acquire.recorder import _new_manifest
    from pipeline.acquire.recovery import recover_journal

    campaign = load_campaign(campaign_file)
    layout = Layout(campaign_file.parents[1])
    folder = layout.journal_dir("demo", "l020")
    folder.mkdir(parents=True)
    source = ScriptedSource(campaign, _chunks(3), total=1000)
    manifest = _new_manifest(campaign, campaign.run("l020"), source, replace=False, note="")
    write_manifest(folder, manifest)
    with JournalWriter(folder, 2) as writer:
        for size in (7, 5, 9, 7):
            writer.append(np.ones((2, size)))
    _flip(folder, FILE_HEADER.size + RECORD_HEADER.size + 2 * 7 * 8 + 1)  # record 2's magic
    before = _snapshot(folder)
    with pytest.raises(DataError, match="do not tell how many samples they held"):
        plan_salvage(folder)
    with pytest.raises(DataError, match="do not tell how many samples they held"):
        recover_journal(layout, "demo", folder, salvage=True)
    assert _snapshot(folder) == before
    assert not layout.raw_run("demo", "l020").exists()


@pytest.mark.slow
def test_the_report_says_a_run_has_gaps(root: Path) -> None:
    import re

    layout = Layout(root)
    folder = layout.journal_dir("demo", "l020")
    _flip(folder, _records(folder)[2][0] + 50)
    assert _cli(root, "acquire", "demo", "--recover", "--salvage").exit_code == 0
    assert _cli(root, "report", "demo", "--format", "html").exit_code == 0
    text = re.sub(r"\s+", " ", layout.report_html("demo").read_text())
    assert "salvaged from a damaged journal with 1 gap(s)" in text
    assert "its metrics are measured over its longest intact stretch" in text


@pytest.mark.slow
def test_a_salvaged_run_measured_from_its_start_has_its_matching_case(root: Path) -> None:
    """The last record but one damaged: the run is measured over its first stretch, which
    starts where the stand started from rest, as the model does. Its matching case is
    simulated over that stretch, identical to the matching case of the same samples recorded
    as a run of their own, and the report says so."""
    import re

    from pipeline.store import write_run

    layout = Layout(root)
    folder = layout.journal_dir("demo", "l020")
    records = _records(folder)
    _flip(folder, records[-2][0] + 200)
    assert _cli(root, "acquire", "demo", "--recover", "--salvage").exit_code == 0
    raw = read_raw_run(layout.raw_run("demo", "l020"))
    before = sum(n for _, n in records[:-2])
    assert raw.meta["gaps"] and before > raw.time_s.size - before  # the first is the longest

    ran = _cli(root, "run", "demo")
    assert ran.exit_code == 0, ran.output
    assert re.search(r"simulate/l020 +done", ran.output)
    sim = read_raw_run(layout.sim_run("demo", "l020"))
    np.testing.assert_array_equal(sim.time_s, raw.time_s[:before])
    said = [w for w in sim.meta["warnings"] if "simulated over its first intact stretch" in w]
    assert said == [f"salvaged run: simulated over its first intact stretch, t = "
                    f"0-{before / 1000:.6g} s ({before} of {raw.time_s.size} samples), the one "
                    "its metrics are measured over"]  # fmt: skip
    text = re.sub(r"\s+", " ", layout.report_html("demo").read_text())
    assert "over which its matching case is simulated" in text

    alone = root.parent / "alone"  # the stretch's samples as a run without gaps
    shutil.copytree(root / "campaigns", alone / "campaigns")
    meta = {k: v for k, v in raw.meta.items() if k != "gaps"}
    write_run(Layout(alone).raw_run("demo", "l020"), raw.time_s[:before],
              {n: v[:before] for n, v in raw.channels.items()}, raw.channel_meta, meta)  # fmt: skip
    assert _cli(alone, "simulate", "demo", "--run", "l020").exit_code == 0
    whole = read_raw_run(Layout(alone).sim_run("demo", "l020"))
    for name, values in whole.channels.items():
        np.testing.assert_array_equal(sim.channels[name], values)
    import pandas as pd

    # the model comparison as for the same samples recorded whole: this 0.4 s stretch holds
    # too few cycles for the five error windows, which the warnings say for both
    assert _cli(alone, "process", "demo").exit_code == 0
    ours = pd.read_parquet(layout.metrics("demo")).set_index(["run", "channel"])
    theirs = pd.read_parquet(Layout(alone).metrics("demo")).set_index(["run", "channel"])
    for key in ("model_error_pct", "steady_amplitude_m_s2", "peak_m_s2"):
        np.testing.assert_array_equal(ours.loc[("l020", "frame"), key],
                                      theirs.loc[("l020", "frame"), key])  # fmt: skip
    reason = "model error not computed: model error: interval 1 of 5 (0-0.08 s) holds no whole"
    assert reason in ours.loc[("l020", "frame"), "warnings"]
    assert reason in theirs.loc[("l020", "frame"), "warnings"]
