"""Read-only folders and a full disk: one ``Error:`` line naming the path and the fix, exit 1,
nothing half-written. Real read-only mounts and a small tmpfs where the machine allows (root
with mount), else the same errors raised by the system calls, patched."""

from __future__ import annotations

import contextlib
import errno
import os
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest
from conftest import CAMPAIGN_TOML, write_campaign
from test_process_stage import make_runs
from typer.testing import CliRunner

from pipeline.cli import app

runner = CliRunner()


def _mount(*args: str) -> bool:
    if os.geteuid() != 0:
        return False
    return subprocess.run(["mount", *args], capture_output=True).returncode == 0


@contextlib.contextmanager
def read_only(folder: Path) -> Iterator[None]:
    """``folder`` mounted read-only (a bind mount) for the block; skips where it cannot be."""
    folder.mkdir(parents=True, exist_ok=True)
    if not _mount("--bind", str(folder), str(folder)):
        pytest.skip("cannot bind-mount here (needs root and mount)")
    try:
        if not _mount("-o", "remount,ro,bind", str(folder)):
            pytest.skip("cannot remount read-only here")
        yield
    finally:
        subprocess.run(["umount", "--lazy", str(folder)], check=True)


@contextlib.contextmanager
def small_disk(folder: Path, size: str, options: str = "") -> Iterator[Path]:
    """A tmpfs of ``size`` mounted at ``folder`` for the block; skips where it cannot be."""
    folder.mkdir(parents=True)
    if not _mount("-t", "tmpfs", "-o", f"size={size}{options}", "tmpfs", str(folder)):
        pytest.skip("cannot mount a tmpfs here (needs root and mount)")
    try:
        yield folder
    finally:
        import gc

        gc.collect()  # files a failed command left open (in its traceback's frames)
        subprocess.run(["umount", "--lazy", str(folder)], check=True)


def run(root: Path, *args: str):
    return runner.invoke(app, ["--root", str(root), *args])


def one_error(result) -> str:
    assert result.exit_code == 1, result.output
    assert "Traceback" not in result.output
    (line,) = result.stderr.strip().splitlines()
    assert line.startswith("Error: ")
    return line


def temporaries(root: Path) -> list[Path]:
    return sorted(root.rglob(".*.tmp"))


@pytest.mark.parametrize("command", ["process", "simulate", "run"])
def test_a_read_only_processed_folder_is_one_error_line(tmp_path: Path, command: str) -> None:
    make_runs(tmp_path)
    (tmp_path / "processed" / "demo").mkdir(parents=True)
    with read_only(tmp_path / "processed"):
        line = one_error(run(tmp_path, command, "demo"))
    where = "Error: demo: simulate/ref: " if command == "run" else "Error: "
    assert f"{where}{tmp_path / 'processed' / 'demo'}" in line
    assert "Read-only file system" in line and "mounted read-only: remount it" in line
    assert not any((tmp_path / "processed").rglob("*.parquet"))


def test_a_read_only_reports_folder_is_one_error_line(tmp_path: Path) -> None:
    make_runs(tmp_path)
    (tmp_path / "reports").mkdir()
    with read_only(tmp_path / "reports"):
        line = one_error(run(tmp_path, "report", "demo", "--format", "html"))
    assert line.startswith(f"Error: {tmp_path / 'reports' / 'demo'}")
    assert "Read-only file system" in line
    assert not any((tmp_path / "reports").rglob("report.*"))


def test_a_permission_error_names_the_folder_and_the_fix(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """As a user without write permission meets it (root is never refused by chmod)."""
    make_runs(tmp_path)
    from pipeline import atomic

    real = atomic._create

    def refused(tmp: Path) -> None:
        if "processed" in str(tmp):
            raise PermissionError(errno.EACCES, "Permission denied", str(tmp.parent))
        real(tmp)

    monkeypatch.setattr(atomic, "_create", refused)
    line = one_error(run(tmp_path, "process", "demo"))
    assert "processed/demo/clean/ref.parquet: cannot write it (Permission denied); make it" in line
    assert "writable for you, or use another --root" in line
    assert temporaries(tmp_path) == []


@pytest.mark.parametrize(("command", "size"), [("simulate", "200k"), ("process", "150k")])
def test_a_full_disk_is_one_error_line_and_leaves_nothing_half_written(
    tmp_path: Path, command: str, size: str
) -> None:
    make_runs(tmp_path / "src")
    with small_disk(tmp_path / "disk", size) as root:
        write_campaign(root)
        (root / "raw").mkdir()
        subprocess.run(["cp", "-r", str(tmp_path / "src" / "raw" / "demo"), str(root / "raw")],
                       check=True)  # fmt: skip
        line = one_error(run(root, command, "demo"))
        assert "cannot write it (" in line and "No space left on device" in line
        assert "the disk is full: free disk space, then run the command again" in line
        assert line.startswith(f"Error: {root / 'processed' / 'demo'}")
        assert temporaries(root) == []


def test_a_full_disk_in_a_report_is_one_error_line(tmp_path: Path) -> None:
    make_runs(tmp_path / "src", sims=True)
    with small_disk(tmp_path / "disk", "400k") as root:
        write_campaign(root)
        for folder in ("raw", "processed"):
            subprocess.run(["cp", "-r", str(tmp_path / "src" / folder), str(root)], check=True)
        subprocess.run(["dd", "if=/dev/zero", f"of={root / 'filler'}", "bs=1k", "count=2000"],
                       capture_output=True)  # fmt: skip
        line = one_error(run(root, "report", "demo", "--format", "html"))
        assert "No space left on device" in line and "free disk space" in line
        assert temporaries(root) == []
        assert not (root / "reports" / "demo" / "report.html").exists()


def test_a_full_disk_simulated_names_the_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Where no tmpfs can be mounted: pyarrow's own ENOSPC error (no errno, no path)."""
    import pyarrow.parquet as pq

    make_runs(tmp_path)
    real_init = pq.ParquetWriter.__init__

    def full(self, where, *args, **kwargs):
        if "/sim/" in str(where):
            raise OSError("Error writing bytes to file. Detail: [errno 28] No space left on device")
        real_init(self, where, *args, **kwargs)

    monkeypatch.setattr(pq.ParquetWriter, "__init__", full)
    line = one_error(run(tmp_path, "simulate", "demo"))
    assert line.startswith(f"Error: {tmp_path / 'processed' / 'demo' / 'sim' / 'ref.parquet'}: ")
    assert "the disk is full: free disk space" in line
    assert temporaries(tmp_path) == []


def test_a_one_row_csv_in_process_is_one_error_line(tmp_path: Path) -> None:
    text = CAMPAIGN_TOML + (
        '\n[[runs]]\nid = "one"\npendulum = "absent"\nsource = "../rec/one.csv"\n'
        'units = { table = "g", frame = "g" }\n'
    )
    write_campaign(tmp_path, text)
    (tmp_path / "rec").mkdir()
    (tmp_path / "rec" / "one.csv").write_text("time_s,table,frame\n0.0,0.1,0.2\n")
    ingested = run(tmp_path, "ingest", "demo", "--run", "one")
    if ingested.exit_code == 1:  # refused at ingest: one line too
        one_error(ingested)
        return
    line = one_error(run(tmp_path, "process", "demo"))
    assert "one.parquet" in line


@pytest.mark.parametrize("size", ["300k", "1m"])
def test_a_full_disk_in_aptmd_run_is_one_error_line_then_it_completes(
    tmp_path: Path, size: str
) -> None:
    """The whole example of the tests on a small tmpfs: one line naming the file and the fix
    (not the exception's type), nothing half-written; grown, the same disk completes."""
    with small_disk(tmp_path / "disk", size) as root:
        write_campaign(root)
        line = one_error(run(root, "run"))
        assert "No space left on device" in line and "free disk space" in line, line
        assert "OSError" not in line and f"{root}/" in line
        assert temporaries(root) == [] and not list(root.rglob(".journal"))
        assert _mount("-o", "remount,size=20m", str(root))
        result = run(root, "run")
        assert result.exit_code == 0, result.output
        assert (root / "reports" / "demo" / "report.pdf").exists()


@pytest.mark.slow
def test_aptmd_run_with_nothing_to_do_succeeds_beside_a_read_only_processed_folder(
    tmp_path: Path,
) -> None:
    """Every step up to date: nothing to write, so a read-only processed/ (an archive, a
    mounted snapshot) is no error; a step that must write fails in one line naming its file
    (not a temporary one), and the manifest on disk stays as it was."""
    make_runs(tmp_path)
    assert run(tmp_path, "run", "demo").exit_code == 0
    manifest = tmp_path / "processed" / "demo" / "manifest.json"
    run(tmp_path, "run", "demo")  # settles the file-hash cache
    before = manifest.read_bytes()
    with read_only(tmp_path / "processed"):
        for jobs in ("1", "2"):
            result = run(tmp_path, "run", "demo", "--jobs", jobs)
            assert result.exit_code == 0, result.output
            assert "demo: up to date" in result.stdout and result.stderr == ""
        campaign = tmp_path / "campaigns" / "demo.toml"
        text = campaign.read_text()
        campaign.write_text(text.replace("[processing]", "[processing]\nsettling_band = 0.06"))
        line = one_error(run(tmp_path, "run", "demo"))
        assert "processed/demo/clean/" in line and ".parquet: cannot write it" in line, line
        assert ".tmp" not in line and "mounted read-only: remount it" in line
    assert manifest.read_bytes() == before
    assert temporaries(tmp_path) == []


@pytest.mark.parametrize(
    "raised",
    [
        MemoryError(),
        ImportError("/x/_generator.so: failed to map segment from shared object"),
    ],
    ids=["MemoryError", "a library that could not be loaded"],
)
def test_memory_running_out_is_one_line_saying_so(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, raised: Exception
) -> None:
    """Under a memory limit (``ulimit -v``) every command ended in a traceback: a bare
    ``MemoryError``, or an ``ImportError`` of a library that could not be mapped."""
    import pipeline.store

    def versions() -> dict[str, str]:
        raise raised

    monkeypatch.setattr(pipeline.store, "package_versions", versions)
    result = runner.invoke(app, ["--root", str(tmp_path), "version"])
    assert result.exit_code == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: out of memory ("), result.stderr
    assert "ulimit -v" in lines[0] and "Traceback" not in result.output


def test_a_step_that_runs_out_of_memory_says_so() -> None:
    """``aptmd run`` said ``Error: demo: acquire/ref: MemoryError:``, with no word of what
    happened or what to do."""
    from pipeline.stages.run import _failure

    message = _failure(MemoryError())
    assert message.startswith("out of memory (MemoryError)") and "ulimit -v" in message


def test_a_table_read_out_of_memory_is_not_called_damaged(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The report called a table that could not be read for want of memory "damaged" and
    advised deleting it (``damaged spectra table, unreadable (ArrowMemoryError: malloc of
    size 2048 failed); aptmd will not use it; delete it and rebuild it``)."""
    import pyarrow as pa

    import pipeline.report.inputs
    from pipeline.report.inputs import _table

    path = tmp_path / "spectra.parquet"
    path.write_bytes(b"PAR1")

    def read_table(_path: Path) -> None:
        raise pa.ArrowMemoryError("malloc of size 2048 failed")

    monkeypatch.setattr(pipeline.report.inputs, "read_table", read_table)
    with pytest.raises(MemoryError):
        _table(path, [], "spectra table", "run aptmd process")


def test_a_report_part_that_runs_out_of_memory_stops_the_report() -> None:
    """A part of the report that fails is stated in the report, which is still written (exit
    0); memory running out is no fault of the part, and wrote a report with a hole."""
    from pipeline.report.sections import safely

    def build() -> None:
        raise MemoryError

    missing: list[str] = []
    with pytest.raises(MemoryError):
        safely(missing, "metrics table", build)
    assert missing == []


def test_a_file_system_without_free_inodes_is_named_as_such(tmp_path: Path) -> None:
    """A file system out of inodes (many small files, ``nr_inodes``) refuses a new file with
    "No space left on device", and the error advised freeing disk space where `df` shows
    plenty."""
    from pipeline.atomic import write_json_atomic
    from pipeline.errors import os_error_message

    with small_disk(tmp_path / "disk", "1m", ",nr_inodes=8") as disk:
        with pytest.raises(OSError) as caught:
            for i in range(10):
                write_json_atomic(disk / "processed" / f"{i}.json", {"i": i})
        message = os_error_message(caught.value)
        assert caught.value.errno == errno.ENOSPC and str(disk) in message
        assert "no file entries (inodes) left" in message and "df -i" in message
        assert not list(disk.rglob(".*.tmp"))


def test_a_temporary_file_dated_in_the_future_is_stale(tmp_path: Path) -> None:
    """A killed writer's temporary file is removed once it is older than a live writer's can
    be; one dated in the future (the clock set back since) was kept for good."""
    import time

    from pipeline.atomic import STALE_AFTER_S, remove_stale_temporaries

    now = time.time()
    dated = {"future": now + 100 * 365 * 86400, "old": now - 2 * STALE_AFTER_S, "live": now}
    for name, when in dated.items():
        tmp = tmp_path / f".{name}.parquet.deadbeef.tmp"
        tmp.write_bytes(b"x" * 10)
        os.utime(tmp, (when, when))
    assert remove_stale_temporaries(tmp_path) == (2, 20)
    assert [p.name for p in tmp_path.iterdir()] == [".live.parquet.deadbeef.tmp"]


@pytest.mark.parametrize("fails", ["manifest", "journal file"])
def test_a_journal_refused_before_its_first_byte_leaves_the_run_to_record(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, fails: str
) -> None:
    """A file system out of inodes (or full) refused the journal's manifest or its journal
    file: the journal folder stayed without it, and every later ``aptmd run`` failed on it
    ("a recording waits there and could not be finalised ... nothing was recorded"), for good.
    """
    import pipeline.acquire.recorder as recorder

    write_campaign(tmp_path)

    def refused(*args: object, **kwargs: object) -> None:
        raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path / "x"))

    target = "write_manifest" if fails == "manifest" else "JournalWriter"
    with monkeypatch.context() as patched:
        patched.setattr(recorder, target, refused)
        result = run(tmp_path, "acquire", "demo", "--run", "ref")
    assert result.exit_code == 1
    journal = tmp_path / "raw" / "demo" / ".journal" / "ref"
    assert journal.is_dir() and not (journal / "journal.bin").exists()
    result = run(tmp_path, "run", "demo", "--jobs", "1")
    assert result.exit_code == 0, result.output
    assert (tmp_path / "raw" / "demo" / "ref.parquet").exists()
    assert not (tmp_path / "raw" / "demo" / ".journal").exists()
