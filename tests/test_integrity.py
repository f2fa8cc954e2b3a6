"""Raw files carry their own content hash and are verified before they are used."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from test_process_stage import make_runs
from typer.testing import CliRunner

import pipeline.cli.process
import pipeline.cli.simulate  # noqa: F401
from pipeline.cli.app import app
from pipeline.errors import DataError
from pipeline.integrity import CONTENT_HASH_KEY, compute_content_hash, stored_content_hash
from pipeline.store import RunWriter, verify_raw_run, write_run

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
    # another tool's rewrite with other row groups: no stored hash, the same content hash
    pq.write_table(table, tmp_path / "other.parquet", row_group_size=77)
    assert stored_content_hash(tmp_path / "other.parquet") is None
    assert verify_raw_run(tmp_path / "other.parquet") == stored_content_hash(one)


def test_a_flipped_bit_in_a_data_page_is_refused(tmp_path: Path) -> None:
    path = _write(tmp_path / "r.parquet")
    _flip(path, _data_offset(path))
    with pytest.raises(DataError, match=r"r\.parquet: damaged or changed raw run file"):
        verify_raw_run(path)


def test_a_changed_metadata_document_is_refused(tmp_path: Path) -> None:
    path = _write(tmp_path / "r.parquet")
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
