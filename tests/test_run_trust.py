"""What `aptmd run` and the report trust: a recording waiting in a journal is finalised (or the
campaign fails naming it), a live one is left alone, a changed raw file is never taken as up to
date, a report is never drawn from results of other raw files, and a standalone stage command
records its steps so that `aptmd run` does not redo them."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import write_campaign
from test_acquire_journal import ScriptedSource
from typer.testing import CliRunner

from pipeline.acquire.base import Chunk
from pipeline.acquire.journal import JournalWriter, journal_lock, write_manifest
from pipeline.acquire.recorder import _new_manifest
from pipeline.cli import app
from pipeline.config import load_campaign
from pipeline.layout import Layout
from pipeline.store import read_raw_run, write_run

pytestmark = pytest.mark.slow
runner = CliRunner()


def aptmd(root: Path, *args: str) -> tuple[int, str, str]:
    result = runner.invoke(app, ["--root", str(root), *args])
    return result.exit_code, result.stdout, result.stderr


def run_json(root: Path) -> tuple[int, dict]:
    code, out, _ = aptmd(root, "run", "--json")
    return code, json.loads(out)


def statuses(doc: dict) -> dict[str, str]:
    (campaign,) = doc["campaigns"]
    return {s["key"]: s["status"] for s in campaign["steps"]}


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("built")
    write_campaign(root)
    code, doc = run_json(root)
    assert code == 0 and doc["ok"], doc
    return root


def copy_root(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst, symlinks=True)
    return dst


def killed_recording(root: Path, run_id: str, seconds: int = 3) -> np.ndarray:
    """Leave run ``run_id``'s journal as an aptmd killed while recording leaves it."""
    campaign = load_campaign(root / "campaigns" / "demo.toml")
    run = campaign.run(run_id)
    rng = np.random.default_rng(3)
    chunks = [Chunk(rng.standard_normal((2, 500))) for _ in range(2 * seconds)]
    source = ScriptedSource(campaign, chunks, rate_hz=1000.0, total=4000)
    folder = Layout(root).journal_dir(campaign.id, run.id)
    folder.mkdir(parents=True)
    manifest = _new_manifest(campaign, run, source, replace=False, note="")
    manifest["meta"]["start_time"] = source.start()
    write_manifest(folder, manifest)
    with JournalWriter(folder, 2) as writer:
        for chunk in chunks:
            writer.append(chunk.data)
    return np.concatenate([c.data for c in chunks], axis=1)


def test_a_recording_waiting_in_a_journal_is_finalised_and_reported(tmp_path: Path) -> None:
    root = tmp_path / "r"
    write_campaign(root)
    expected = killed_recording(root, "l020")
    code, doc = run_json(root)
    assert code == 0 and doc["ok"], doc
    steps = statuses(doc)
    assert steps["recover/l020"] == "done" and "acquire/l020" not in steps
    layout = Layout(root)
    raw = read_raw_run(layout.raw_run("demo", "l020"))
    assert raw.meta["status"] == "partial"
    np.testing.assert_array_equal(raw.channels["frame"], expected[1])
    assert not layout.journal_dir("demo", "l020").exists()
    assert steps["clean/l020"] == steps["report"] == "done"
    html = layout.report_html("demo").read_text(encoding="utf-8")
    assert "Run l020: the recording is partial." in html


def test_a_recording_in_progress_is_left_alone_with_a_word(tmp_path: Path) -> None:
    root = tmp_path / "r"
    write_campaign(root)
    killed_recording(root, "l020")
    folder = Layout(root).journal_dir("demo", "l020")
    with journal_lock(folder):  # as the recording process holds it
        before = {p.name: p.read_bytes() for p in folder.iterdir()}
        code, doc = run_json(root)
        _, out, _ = aptmd(root, "run")
    assert code == 0, doc
    steps = statuses(doc)
    assert steps["acquire/l020"] == "blocked" and "recover/l020" not in steps
    assert "clean/l020" not in steps and steps["clean/ref"] in ("done", "skipped")
    assert "demo: acquire/l020       blocked  a recording is in progress" in out
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before
    assert not Layout(root).raw_run("demo", "l020").exists()


def test_a_journal_that_cannot_be_finalised_fails_the_campaign_naming_it(tmp_path: Path) -> None:
    root = tmp_path / "r"
    write_campaign(root)
    folder = Layout(root).journal_dir("demo", "l020")
    folder.mkdir(parents=True)
    (folder / "manifest.json").write_text("{ cut short")
    code, _, err = aptmd(root, "run")
    assert code == 1
    assert f"Error: demo: recover/l020: {folder}: a recording waits there" in err
    assert "aptmd acquire demo --recover" in err and "Traceback" not in err
    assert folder.exists()  # nothing recorded is lost


def test_a_raw_file_changed_in_place_is_never_up_to_date(built: Path, tmp_path: Path) -> None:
    """One flipped byte, the modification time kept: the steps that read the file run again
    (or fail on it); none is skipped as up to date."""
    root = copy_root(built, tmp_path / "r")
    path = Layout(root).raw_run("demo", "l020")
    st = path.stat()
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x01
    path.write_bytes(bytes(data))
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))
    _, doc = run_json(root)
    steps = statuses(doc)  # the file is refused where it is read, or its steps run again
    reading = [k for k in steps if k.endswith("/l020") or "/" not in k]
    assert reading and all(steps[k] != "skipped" for k in reading if k != "campaign-figures")
    assert doc["ok"] is False or steps["clean/l020"] == "done"


def test_a_report_refuses_results_of_another_raw_file(built: Path, tmp_path: Path) -> None:
    """`aptmd acquire --replace` (here: the raw file written again) and then `aptmd report`:
    the metrics are those of the old recording, so the report refuses, naming the step."""
    root = copy_root(built, tmp_path / "r")
    layout = Layout(root)
    path = layout.raw_run("demo", "l020")
    raw = read_raw_run(path)
    changed = {k: v * 1.01 for k, v in raw.channels.items()}
    write_run(path, raw.time_s, changed, raw.channel_meta, raw.meta, replace=True)
    html = layout.report_html("demo").read_bytes()
    code, _, err = aptmd(root, "report", "demo")
    assert code == 1
    assert "does not follow from the raw files and code as they are now" in err
    assert "changed: l020.parquet" in err and "`aptmd run demo`" in err
    assert layout.report_html("demo").read_bytes() == html  # nothing written
    assert aptmd(root, "run")[0] == 0
    assert aptmd(root, "report", "demo")[0] == 0


def test_a_standalone_process_then_aptmd_run_redoes_nothing_it_did(tmp_path: Path) -> None:
    root = tmp_path / "r"
    write_campaign(root)
    for command in (("acquire", "demo", "--yes"), ("simulate", "demo"), ("process", "demo")):
        code, _, err = aptmd(root, *command)
        assert code == 0, err
    code, doc = run_json(root)
    assert code == 0
    steps = statuses(doc)
    redone = {k for k, v in steps.items() if v == "done"}
    assert redone == {"figures/ref", "figures/l020", "campaign-figures", "report"}, steps


def test_a_standalone_command_beside_aptmd_run_leaves_the_manifest_to_it(tmp_path: Path) -> None:
    """While an aptmd run holds the campaign's lock, ``aptmd process`` does its work but does
    not write the manifest the run will save (one would lose the other's records); it says so,
    and records once the lock is free."""
    from filelock import FileLock

    root = tmp_path / "r"
    write_campaign(root)
    assert aptmd(root, "acquire", "demo", "--yes")[0] == 0
    manifest = Layout(root).manifest("demo")
    with FileLock(Layout(root).lock("demo")):
        code, _, err = aptmd(root, "process", "demo")
    assert code == 0, err
    assert "another aptmd process holds campaign 'demo' (an aptmd run" in err
    assert not manifest.exists()
    assert aptmd(root, "process", "demo")[0] == 0
    assert "clean/l020" in json.loads(manifest.read_text())["steps"]


def flip_in_place(path: Path, offset: int | None = None) -> None:
    """One flipped bit, the modification time kept."""
    st = path.stat()
    data = bytearray(path.read_bytes())
    data[len(data) // 2 if offset is None else offset] ^= 0x10
    path.write_bytes(bytes(data))
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))


def test_a_derived_file_changed_in_place_is_rebuilt(built: Path, tmp_path: Path) -> None:
    """A cleaned run, a simulation and the PDF, each with one bit flipped and the mtime
    kept: `aptmd run` rebuilds each (the same bytes again) and leaves the raw files alone."""
    root = copy_root(built, tmp_path / "r")
    layout = Layout(root)
    damaged = [layout.clean_run("demo", "l020"), layout.sim_run("demo", "ref"),
               layout.report_pdf("demo")]  # fmt: skip
    before = {p: p.read_bytes() for p in damaged}
    raws = {p: p.read_bytes() for p in layout.raw_dir("demo").glob("*.parquet")}
    for path in damaged:
        flip_in_place(path)
    code, doc = run_json(root)
    assert code == 0 and doc["ok"], doc
    (campaign,) = doc["campaigns"]
    reasons = {s["key"]: (s["status"], s["reason"]) for s in campaign["steps"]}
    for key, name in (("clean/l020", "l020.parquet"), ("simulate/ref", "ref.parquet"),
                      ("report", "report.pdf")):  # fmt: skip
        assert reasons[key] == ("done", f"output changed since it was written: {name}"), key
    assert {p: p.read_bytes() for p in damaged} == before
    assert {p: p.read_bytes() for p in raws} == raws
    assert statuses(run_json(root)[1])["clean/l020"] == "skipped"


def test_verify_rebuilds_a_damaged_file_whose_stat_is_unchanged(
    built: Path, tmp_path: Path
) -> None:
    """Bit rot on the disk keeps every stat field: a plain `aptmd run` cannot see it without
    reading the bytes (it trusts the hash cached by stat); `aptmd run --verify` reads them."""
    from pipeline.incremental import Manifest, _stat

    root = copy_root(built, tmp_path / "r")
    layout = Layout(root)
    aptmd(root, "run")  # the copy's new inodes are hashed once
    path = layout.clean_run("demo", "ref")
    before = path.read_bytes()
    flip_in_place(path)
    manifest = Manifest(layout.manifest("demo"))
    manifest._hashes[str(path)].update(_stat(path.stat()))  # as if the stat had not changed
    manifest.save()
    assert statuses(run_json(root)[1])["clean/ref"] == "skipped"
    code, out, err = aptmd(root, "run", "--verify")
    assert code == 0, err
    assert "clean/ref          done     output changed since it was written: ref.parquet" in out
    assert path.read_bytes() == before


def test_a_damaged_raw_file_fails_run_and_report_naming_it(built: Path, tmp_path: Path) -> None:
    """Exit status 1 for both (so that a timer notices), one `Error:` line naming the raw file
    and what to do (restore it or record it again: no step of `aptmd run` can mend it)."""
    root = copy_root(built, tmp_path / "r")
    layout = Layout(root)
    raw = layout.raw_run("demo", "l020")
    html = layout.report_html("demo").read_bytes()
    flip_in_place(raw)
    for command in (("run",), ("report", "demo")):
        code, _, err = aptmd(root, *command)
        assert code == 1, command
        (line,) = err.strip().splitlines()
        assert line.startswith("Error: ") and f"{raw}: damaged or changed raw run file" in line
        assert "restore the file from a backup, or record or ingest the run again" in line
    assert layout.report_html("demo").read_bytes() == html
    code, doc = run_json(root)
    assert code == 1 and doc["ok"] is False
    steps = statuses(doc)
    assert "failed" in {steps.get("clean/l020"), steps.get("simulate/l020")}


LONG_ID = "l020-" + "x" * 235  # accepted before ids were limited; 240 characters


def journal_under_long_id(root: Path) -> tuple[Path, np.ndarray]:
    """A journal as an aptmd killed while recording a run with a 240-character id left it,
    written by the journal module (the id can name the folder, not the raw file's temporary
    file)."""
    import dataclasses

    campaign = load_campaign(root / "campaigns" / "demo.toml")
    run = dataclasses.replace(campaign.run("l020"), id=LONG_ID)
    rng = np.random.default_rng(5)
    chunks = [Chunk(rng.standard_normal((2, 500))) for _ in range(5)]
    source = ScriptedSource(campaign, chunks, rate_hz=1000.0, total=4000)
    folder = Layout(root).raw_dir("demo") / ".journal" / LONG_ID
    folder.mkdir(parents=True)
    manifest = _new_manifest(campaign, run, source, replace=False, note="")
    manifest["meta"]["start_time"] = source.start()
    write_manifest(folder, manifest)
    with JournalWriter(folder, 2) as writer:
        for chunk in chunks:
            writer.append(chunk.data)
    return folder, np.concatenate([c.data for c in chunks], axis=1)


def check_recovered(root: Path, folder: Path, expected: np.ndarray) -> Path:
    from pipeline.config_rules import shortened_id

    short = shortened_id(LONG_ID)
    assert len(short) <= 64 and short.startswith("l020-xxx")
    raw = read_raw_run(Layout(root).raw_run("demo", short))
    np.testing.assert_array_equal(raw.channels["table"], expected[0])
    np.testing.assert_array_equal(raw.channels["frame"], expected[1])
    assert raw.meta["run"] == short and raw.meta["recorded_run_id"] == LONG_ID
    assert raw.meta["status"] == "partial"
    assert any(f"recovered under the run id {short!r}" in w for w in raw.meta["warnings"])
    assert not folder.exists()
    return raw.path


def test_acquire_recover_keeps_a_journal_of_an_over_long_id_under_a_stated_name(
    tmp_path: Path,
) -> None:
    from pipeline.config_rules import shortened_id

    root = tmp_path / "r"
    write_campaign(root)
    folder, expected = journal_under_long_id(root)
    code, out, err = aptmd(root, "acquire", "demo", "--recover")
    assert code == 0, err
    path = check_recovered(root, folder, expected)
    short = shortened_id(LONG_ID)
    assert f"{short}: partial, 2,500 samples per channel -> {path}" in out + err
    assert f"add a run with id = {short!r}" in err and "Traceback" not in out + err


def test_aptmd_run_recovers_a_journal_of_an_over_long_id_and_says_so(tmp_path: Path) -> None:
    """The campaign no longer declares the id (it could not load with it): the recording is
    recovered, the campaign fails once naming the file and the fix, then runs clean."""
    root = tmp_path / "r"
    write_campaign(root)
    folder, expected = journal_under_long_id(root)
    code, _, err = aptmd(root, "run")
    assert code == 1
    (line,) = err.strip().splitlines()
    path = check_recovered(root, folder, expected)
    assert line.startswith("Error: demo: recover/") and f"{path}: recovered a recording" in line
    assert "add a run with id = " in line
    assert aptmd(root, "run")[0] == 0


def test_aptmd_run_recovers_it_into_the_run_renamed_as_the_error_suggests(tmp_path: Path) -> None:
    """The campaign's id shortened as the load error suggests: recovered and processed."""
    from pipeline.config_rules import id_problem, shortened_id

    root = tmp_path / "r"
    short = shortened_id(LONG_ID)
    problem = id_problem(LONG_ID)
    assert problem is not None and repr(short) in problem[1]
    write_campaign(root)
    folder, expected = journal_under_long_id(root)
    toml = (root / "campaigns" / "demo.toml").read_text().replace('id = "l020"', f'id = "{short}"')
    (root / "campaigns" / "demo.toml").write_text(toml)
    code, doc = run_json(root)
    assert code == 0 and doc["ok"], doc
    steps = statuses(doc)
    assert steps[f"recover/{short}"] == "done" and f"acquire/{short}" not in steps
    assert steps[f"clean/{short}"] == "done"
    check_recovered(root, folder, expected)


def test_a_journal_killed_before_its_first_sample_leaves_the_run_to_record(
    tmp_path: Path,
) -> None:
    """Killed between the journal's creation and the first read: nothing to recover, so the
    same `aptmd run` records the run (its steps used to fail on a raw file never written)."""
    root = tmp_path / "r"
    write_campaign(root)
    campaign = load_campaign(root / "campaigns" / "demo.toml")
    source = ScriptedSource(campaign, [], rate_hz=1000.0, total=4000)
    folder = Layout(root).journal_dir("demo", "l020")
    folder.mkdir(parents=True)
    write_manifest(folder, _new_manifest(campaign, campaign.run("l020"), source, replace=False,
                                         note=""))  # fmt: skip
    JournalWriter(folder, 2).close()
    code, doc = run_json(root)
    assert code == 0 and doc["ok"], doc
    steps = statuses(doc)
    assert steps["recover/l020"] == steps["clean/l020"] == steps["report"] == "done"
    assert read_raw_run(Layout(root).raw_run("demo", "l020")).meta["status"] == "complete"
    assert not folder.exists()
