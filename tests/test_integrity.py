"""Raw files carry their own content hash and are verified before they are used."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from test_process_stage import make_runs
from typer.testing import CliRunner

import pipeline.cli.process
import pipeline.cli.report
import pipeline.cli.simulate  # noqa: F401
from pipeline.cli.app import app
from pipeline.errors import DataError
from pipeline.integrity import (
    CONTENT_HASH_KEY,
    FILE_HASH_KEY,
    FORMAT_FIELD,
    RUN_FILE_FORMAT,
    ContentHash,
    compute_content_hash,
    stored_content_hash,
)
from pipeline.store import RunWriter, read_raw_run, verify_raw_run, write_run

runner = CliRunner()


def _write(path: Path, n: int = 5000) -> Path:
    rng = np.random.default_rng(3)
    t = np.arange(n) / 1000.0
    chans = {"table": rng.standard_normal(n), "frame": rng.standard_normal(n)}
    meta = {"table": {"unit": "m/s^2", "role": "table"}, "frame": {"unit": "m/s^2"}}
    return write_run(path, t, chans, meta, {"run": "r", "settings": {"length_m": 0.02}})


def _flip(path: Path, offset: int, bit: int = 0x10) -> None:
    """Flip one bit of a file in place, keeping its modification time."""
    st = path.stat()
    data = bytearray(path.read_bytes())
    data[offset] ^= bit
    path.write_bytes(bytes(data))
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))


def _data_offset(path: Path, column: int = 1) -> int:
    """A byte in the middle of a column chunk's data pages."""
    meta = pq.ParquetFile(path).metadata.row_group(0).column(column)
    return meta.data_page_offset + meta.total_compressed_size // 2


def test_the_writer_stores_the_content_hash_in_the_footer(tmp_path: Path) -> None:
    path = _write(tmp_path / "r.parquet")
    stored = stored_content_hash(path)
    assert stored is not None and len(stored) == 64
    assert CONTENT_HASH_KEY in pq.ParquetFile(path).metadata.metadata
    assert verify_raw_run(path) == stored == compute_content_hash(path)


def test_block_writes_and_rewrites_keep_the_content_hash(tmp_path: Path) -> None:
    one = _write(tmp_path / "one.parquet", 1000)
    table = pq.read_table(one)
    with RunWriter(
        tmp_path / "blocks.parquet",
        ["table", "frame"],
        {"table": {"unit": "m/s^2", "role": "table"}, "frame": {"unit": "m/s^2"}},
        {"run": "r", "settings": {"length_m": 0.02}},
    ) as writer:
        for lo in range(0, 1000, 137):
            writer.write({n: table.column(n).to_numpy()[lo : lo + 137] for n in table.column_names})
    assert stored_content_hash(tmp_path / "blocks.parquet") == stored_content_hash(one)
    # another tool's rewrite with other row groups: no stored hash, the same content hash; it
    # keeps the aptmd document, which says that aptmd wrote it with its hashes: refused
    pq.write_table(table, tmp_path / "other.parquet", row_group_size=77)
    assert stored_content_hash(tmp_path / "other.parquet") is None
    assert compute_content_hash(tmp_path / "other.parquet") == stored_content_hash(one)
    with pytest.raises(DataError, match="stripped of its hashes"):
        verify_raw_run(tmp_path / "other.parquet")


def test_a_flipped_bit_in_a_data_page_is_refused(tmp_path: Path) -> None:
    path = _write(tmp_path / "r.parquet")
    _flip(path, _data_offset(path))
    with pytest.raises(DataError, match=r"r\.parquet: damaged or changed raw run file"):
        verify_raw_run(path)


def _unmarked(table: pa.Table) -> pa.Table:
    """The table with the writer's format marker taken out of its aptmd document, as files
    were written before they carried both hashes."""
    doc = json.loads(table.schema.metadata[b"aptmd"])
    assert doc.pop(FORMAT_FIELD) == RUN_FILE_FORMAT
    return table.replace_schema_metadata({b"aptmd": json.dumps(doc, sort_keys=True).encode()})


def _legacy(path: Path, *, content: bool = True) -> Path:
    """Rewrite a run file as files were written before they had a file hash (a content hash
    only, or with ``content=False`` no hash at all), as pyarrow would write it."""
    table = _unmarked(pq.ParquetFile(path).read())
    digest = ContentHash(table.schema)
    digest.update(table.columns)
    path.unlink()
    with pq.ParquetWriter(path, table.schema, compression="zstd") as writer:
        writer.write_table(table)
        if content:
            writer.add_key_value_metadata({CONTENT_HASH_KEY: digest.hexdigest()})
    assert FILE_HASH_KEY not in pq.ParquetFile(path).metadata.metadata
    assert compute_content_hash(path) == digest.hexdigest()
    return path


def test_the_writer_stores_the_file_hash_of_its_own_bytes(tmp_path: Path) -> None:
    import hashlib

    from pipeline.integrity import FILE_HASH_PLACEHOLDER

    path = _write(tmp_path / "r.parquet")
    stored = pq.ParquetFile(path).metadata.metadata[FILE_HASH_KEY]
    data = path.read_bytes()
    assert data.count(stored) == 1
    # an independent check: the sha256 of the bytes with the digest put back to the placeholder
    unsealed = data.replace(stored, FILE_HASH_PLACEHOLDER)
    assert hashlib.sha256(unsealed).hexdigest() == stored.decode()
    assert verify_raw_run(path) == stored_content_hash(path)


@pytest.mark.parametrize("where", ["page", "statistics", "document", "file hash", "magic"])
def test_a_flipped_bit_anywhere_is_refused(tmp_path: Path, where: str) -> None:
    path = _write(tmp_path / "r.parquet")
    data = path.read_bytes()
    md = pq.ParquetFile(path).metadata
    stats_max = md.row_group(0).column(1).statistics.max
    offsets = {
        "page": _data_offset(path),
        "statistics": data.rindex(np.float64(stats_max).tobytes()),  # in the footer
        "document": data.rindex(b'"length_m": 0.02') + len(b'"length_m": 0.0'),
        "file hash": data.rindex(md.metadata[FILE_HASH_KEY]) + 5,
        "magic": 1,
    }
    _flip(path, offsets[where], 0x01)
    with pytest.raises(DataError, match=r"r\.parquet: damaged (or changed )?raw run file"):
        verify_raw_run(path)


def test_a_store_read_of_a_damaged_page_fails_its_checksum(tmp_path: Path) -> None:
    """Every read by the store checks the pages' CRC-32, verified or not."""
    path = _write(tmp_path / "r.parquet")
    assert read_raw_run(path).channels["table"].size == 5000
    _flip(path, _data_offset(path))
    with pytest.raises(DataError, match=r"r\.parquet: cannot read the run .*CRC"):
        read_raw_run(path)


def test_a_file_with_only_a_content_hash_is_still_verified(tmp_path: Path) -> None:
    path = _legacy(_write(tmp_path / "r.parquet"))
    assert verify_raw_run(path) == stored_content_hash(path)
    _flip(path, _data_offset(path))
    with pytest.raises(DataError, match=r"r\.parquet: damaged (or changed )?raw run file"):
        verify_raw_run(path)


def test_a_changed_metadata_document_is_refused(tmp_path: Path) -> None:
    path = _legacy(_write(tmp_path / "r.parquet"))
    data = path.read_bytes()
    at = data.index(b'"length_m": 0.02') + len(b'"length_m": 0.0')
    _flip(path, at, 0x01)  # 0.02 -> 0.03 in the plain copy of the document
    with pytest.raises(DataError, match="two copies of its aptmd metadata"):
        verify_raw_run(path)


@pytest.mark.parametrize("cut", [0.5, 0.99])
def test_a_cut_raw_file_is_refused(tmp_path: Path, cut: float) -> None:
    path = _write(tmp_path / "r.parquet")
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * cut)])
    with pytest.raises(DataError, match=r"r\.parquet: damaged raw run file, unreadable"):
        verify_raw_run(path)


def test_a_raw_path_that_is_not_a_file_is_refused(tmp_path: Path) -> None:
    (tmp_path / "d.parquet").mkdir()
    with pytest.raises(DataError, match="not a regular file"):
        verify_raw_run(tmp_path / "d.parquet")
    with pytest.raises(DataError, match="no such raw run file"):
        verify_raw_run(tmp_path / "none.parquet")


@pytest.mark.parametrize("command", ["process", "simulate"])
def test_process_and_simulate_refuse_a_changed_raw_file(tmp_path: Path, command: str) -> None:
    make_runs(tmp_path)
    raw = tmp_path / "raw" / "demo" / "l020.parquet"
    _flip(raw, _data_offset(raw, 2))
    result = runner.invoke(app, ["--root", str(tmp_path), command, "demo"])
    assert result.exit_code == 1, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.output
    assert lines[0].startswith(f"Error: {raw}: damaged or changed raw run file")
    assert not (tmp_path / "processed" / "demo" / "clean" / "l020.parquet").exists()
    assert not (tmp_path / "processed" / "demo" / "sim" / "l020.parquet").exists()


@pytest.mark.parametrize("kind", ["raw", "clean"])
def test_the_report_refuses_a_changed_run_file(tmp_path: Path, kind: str) -> None:
    """Exit status 1 and one line naming the file and the fix (a report with a hole in it,
    however clearly marked, exits 0 and is published by a timer that no one reads)."""
    from pipeline.stages.process import process_campaign

    campaign, layout, _ = make_runs(tmp_path)
    process_campaign(campaign, layout)
    path = layout.raw_run("demo", "l020") if kind == "raw" else layout.clean_run("demo", "l020")
    _flip(path, _data_offset(path, 2))
    result = runner.invoke(app, ["--root", str(tmp_path), "report", "demo", "--format", "html"])
    assert result.exit_code == 1, result.output
    (line,) = result.stderr.strip().splitlines()
    assert line.startswith(f"Error: {path}: damaged or changed")
    fix = "restore the file from a backup" if kind == "raw" else "rebuild it with `aptmd run`"
    assert fix in line and line.endswith("no report was written")
    assert not layout.report_html("demo").exists()


def test_ingesting_a_changed_aptmd_run_file_is_refused(tmp_path: Path) -> None:
    """A damaged copy is not laundered into a fresh raw file with a new, valid hash."""
    import pipeline.cli.ingest  # noqa: F401  (registers the command)

    make_runs(tmp_path)
    copy = tmp_path / "copy.parquet"
    copy.write_bytes((tmp_path / "raw" / "demo" / "l020.parquet").read_bytes())
    (tmp_path / "raw" / "demo" / "l020.parquet").unlink()
    _flip(copy, _data_offset(copy, 2))
    result = runner.invoke(
        app, ["--root", str(tmp_path), "ingest", "demo", "--run", "l020", str(copy)]
    )
    assert result.exit_code == 1, result.output
    (line,) = result.stderr.strip().splitlines()
    assert line.startswith(f"Error: {copy}: damaged or changed Parquet run file")
    assert not (tmp_path / "raw" / "demo" / "l020.parquet").exists()


def _resave(src: Path, dst: Path, **options) -> None:
    """What a user's script does: read with pyarrow, write again keeping the footer's
    key-value metadata (aptmd's document and both hashes)."""
    pf = pq.ParquetFile(src)
    table = pf.read().replace_schema_metadata(pf.metadata.metadata)
    pq.write_table(table, dst, **options)


@pytest.mark.parametrize("options", [{}, {"compression": "zstd", "row_group_size": 999}])
def test_a_raw_file_saved_again_by_pyarrow_is_refused_as_rewritten(
    tmp_path: Path, options: dict
) -> None:
    """A rewrite is a change of the write-once file, even with every value the same: refused,
    the message saying what happened (not "damaged") and what to do; aptmd run too."""
    make_runs(tmp_path)
    raw = tmp_path / "raw" / "demo" / "l020.parquet"
    original = read_raw_run(raw)
    _resave(raw, raw, **options)
    for command in ("process", "run"):
        result = runner.invoke(app, ["--root", str(tmp_path), command, "demo"])
        assert result.exit_code == 1, result.output
        line = next(x for x in result.stderr.strip().splitlines() if x.startswith("Error: "))
        assert f"{raw}: damaged or changed raw run file: its bytes no longer match" in line
        assert "but its values and metadata still match its content hash" in line
        assert "another program saved it again" in line
        assert "put the original back from a backup" in line
        assert "`aptmd ingest demo --run l020 FILE --replace`" in line
    assert original.meta["run"] == "l020"
    # a changed value is damage, as before (no word of a rewrite)
    other = _write(tmp_path / "other.parquet")
    _flip(other, _data_offset(other, 2))
    with pytest.raises(DataError, match="damaged or changed raw run file") as info:
        verify_raw_run(other)
    assert "saved it again" not in str(info.value)


def test_a_rewritten_copy_can_be_ingested_as_the_run_saying_so(tmp_path: Path) -> None:
    """The way out the message gives: the copy is ingested (its values proven unchanged by
    the content hash), with a warning in the new raw file's metadata."""
    import pipeline.cli.ingest  # noqa: F401  (registers the command)

    make_runs(tmp_path)
    raw = tmp_path / "raw" / "demo" / "l020.parquet"
    original = read_raw_run(raw)
    copy = tmp_path / "copy.parquet"
    _resave(raw, copy)
    result = runner.invoke(
        app, ["--root", str(tmp_path), "ingest", "demo", "--run", "l020", str(copy), "--replace",
              "--yes"],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    assert "saved again by another program" in result.stderr
    again = read_raw_run(raw)
    np.testing.assert_array_equal(again.channels["frame"], original.channels["frame"])
    assert any("saved again by another program" in w for w in again.meta["warnings"])
    verify_raw_run(raw)


def _strip(src: Path, dst: Path, keep: bytes | None = None) -> None:
    """Save a run file again as a plain ``pq.write_table(pq.read_table(src))`` does: the aptmd
    document (in the Arrow schema) survives, the footer's hash keys do not (``keep``: one kept)."""
    pf = pq.ParquetFile(src)
    keys = pf.metadata.metadata
    table = pf.read()
    table = table.replace_schema_metadata({b"aptmd": table.schema.metadata[b"aptmd"]})
    with pq.ParquetWriter(dst, table.schema) as writer:
        writer.write_table(table)
        if keep is not None:
            writer.add_key_value_metadata({keep: keys[keep]})


def test_a_raw_file_stripped_of_its_hashes_is_refused(tmp_path: Path) -> None:
    """A rewrite that drops the hash keys keeps the aptmd document, whose format marker says
    that aptmd wrote the file with both hashes: refused by process and run, one line."""
    make_runs(tmp_path)
    raw = tmp_path / "raw" / "demo" / "l020.parquet"
    assert read_raw_run(raw).meta[FORMAT_FIELD] == RUN_FILE_FORMAT  # today's writer marks it
    _strip(raw, raw)
    assert not {FILE_HASH_KEY, CONTENT_HASH_KEY} & set(pq.ParquetFile(raw).metadata.metadata)
    for command in ("process", "run"):
        result = runner.invoke(app, ["--root", str(tmp_path), command, "demo"])
        assert result.exit_code == 1, result.output
        errors = [x for x in result.stderr.strip().splitlines() if x.startswith("Error: ")]
        assert len(errors) == 1 and "Traceback" not in result.output
        line = errors[0]
        assert f"{raw}: raw run file stripped of its hashes" in line
        assert "lacks aptmd.file_sha256 and aptmd.content_sha256" in line
        assert "`aptmd ingest demo --run l020 SOURCE --replace`" in line
        assert "`aptmd acquire demo --run l020 --replace`" in line
    assert not (tmp_path / "processed" / "demo" / "metrics.parquet").exists()


@pytest.mark.parametrize(
    ("keep", "lacks"),
    [(FILE_HASH_KEY, "aptmd.content_sha256"), (CONTENT_HASH_KEY, "aptmd.file_sha256")],
)
def test_a_raw_file_missing_one_of_its_hashes_is_refused(
    tmp_path: Path, keep: bytes, lacks: str
) -> None:
    path = _write(tmp_path / "r.parquet")
    _strip(path, path, keep)
    with pytest.raises(DataError) as info:
        verify_raw_run(path)
    assert "r.parquet: raw run file stripped of its hashes" in str(info.value)
    assert f"this one lacks {lacks}: another program saved it again" in str(info.value)


def test_an_old_raw_file_without_hashes_is_processed_with_a_warning(tmp_path: Path) -> None:
    """A file without the marker and without hashes (written before aptmd stored them, or
    another program's rewrite of one: no way to tell) is used, and the run's warnings and the
    report say that it could not be checked."""
    make_runs(tmp_path)
    raw = tmp_path / "raw" / "demo" / "l020.parquet"
    _legacy(raw, content=False)
    result = runner.invoke(app, ["--root", str(tmp_path), "process", "demo"])
    assert result.exit_code == 0, result.output
    assert "l020.parquet carries no stored hash" in result.stderr
    import pandas as pd

    metrics = pd.read_parquet(tmp_path / "processed" / "demo" / "metrics.parquet")
    said = metrics.set_index("run").loc["l020", "warnings"]
    assert "l020.parquet carries no stored hash" in " ".join(np.atleast_1d(said).astype(str))
    assert "carries no stored hash" not in " ".join(
        np.atleast_1d(metrics.set_index("run").loc["ref", "warnings"]).astype(str)
    )
    result = runner.invoke(app, ["--root", str(tmp_path), "report", "demo", "--format", "html"])
    assert result.exit_code == 0, result.output
    html = (tmp_path / "reports" / "demo" / "report.html").read_text()
    assert "l020.parquet carries no stored hash" in html


def test_ingesting_a_stripped_aptmd_run_file_is_refused(tmp_path: Path) -> None:
    import pipeline.cli.ingest  # noqa: F401  (registers the command)

    make_runs(tmp_path)
    raw = tmp_path / "raw" / "demo" / "l020.parquet"
    copy = tmp_path / "copy.parquet"
    _strip(raw, copy)
    before = raw.read_bytes()
    result = runner.invoke(
        app, ["--root", str(tmp_path), "ingest", "demo", "--run", "l020", str(copy), "--replace",
              "--yes"],
    )  # fmt: skip
    assert result.exit_code == 1, result.output
    (line,) = result.stderr.strip().splitlines()
    assert f"{copy}: Parquet run file stripped of its hashes" in line
    assert raw.read_bytes() == before
