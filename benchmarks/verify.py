"""Verification benchmark: checking that a 100 s raw file (2 channels at 12.8 kHz) is intact.

A raw file is verified each time a stage reads it for processing (``verify_raw_run``). The
baseline is the least any check of every byte must do: the sha256 of the file
(``hashlib.file_digest``). aptmd reads the file once and hashes its bytes (with its stored
digest put back to the placeholder); a file written before files had a file hash is checked by
decoding every value (its content hash), shown for comparison with a plain read of the bytes.
Target: the check at most 1.5x the baseline (best of 9 interleaved runs each; the file is in
the page cache, as it is when a stage has just read or written it).

Run: ``uv run python benchmarks/verify.py``.
"""

from __future__ import annotations

import hashlib
import tempfile
import time
from pathlib import Path

from common import STAND_TOML  # noqa: F401  isort: skip (first: BLAS on one thread)
import numpy as np
import pyarrow.parquet as pq

from pipeline import integrity
from pipeline.store import write_run

RATE_HZ = 12_800.0
DURATION_S = 100.0
REPEATS = 9
TARGET_RATIO = 1.5


def _raw_file(folder: Path) -> Path:
    n = int(RATE_HZ * DURATION_S)
    rng = np.random.default_rng(1)
    t = np.arange(n) / RATE_HZ
    table = 0.383 * np.sin(2 * np.pi * 5.0 * t) + 0.02 * rng.standard_normal(n)
    frame = 2.1 * np.sin(2 * np.pi * 5.0 * t - 0.4) + 0.02 * rng.standard_normal(n)
    meta = {"table": {"unit": "m/s^2", "role": "table"}, "frame": {"unit": "m/s^2"}}
    doc = {"campaign": "bench", "run": "r", "status": "complete"}
    return write_run(folder / "r.parquet", t, {"table": table, "frame": frame}, meta, doc)


def _legacy(path: Path) -> Path:
    """The same file as written before files had a file hash (content hash only)."""
    table = pq.read_table(path)
    content = integrity.stored_content_hash(path)
    out = path.with_name("legacy.parquet")
    table = table.replace_schema_metadata({b"aptmd": table.schema.metadata[b"aptmd"]})
    with pq.ParquetWriter(out, table.schema, compression="zstd") as writer:
        writer.write_table(table, row_group_size=262_144)
        writer.add_key_value_metadata({integrity.CONTENT_HASH_KEY: content})
    return out


def _best(fn: object, runs: dict[str, list[float]], name: str) -> None:
    began = time.perf_counter()
    fn()  # type: ignore[operator]
    runs.setdefault(name, []).append(time.perf_counter() - began)


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = _raw_file(Path(tmp))
        legacy = _legacy(path)
        size_mb = path.stat().st_size / 1e6

        def read() -> None:
            path.read_bytes()

        def sha256() -> None:
            with open(path, "rb") as fh:
                hashlib.file_digest(fh, "sha256")

        def verify() -> None:
            integrity._VERIFIED.clear()  # no cache: every run checks the file again
            integrity.verify_raw_run(path)

        def verify_legacy() -> None:
            integrity._VERIFIED.clear()
            integrity.verify_raw_run(legacy)

        runs: dict[str, list[float]] = {}
        for _ in range(REPEATS):
            _best(sha256, runs, "sha256 of the bytes (baseline)")
            _best(read, runs, "plain read of the bytes")
            _best(verify, runs, "verify_raw_run (file hash)")
            _best(verify_legacy, runs, "verify_raw_run (content hash only)")
        base = min(runs["sha256 of the bytes (baseline)"])
        print(f"100 s raw file, 2 channels at 12.8 kHz: {size_mb:.1f} MB; best of {REPEATS}")
        for name, times in runs.items():
            print(f"  {name:<36} {min(times) * 1e3:7.1f} ms  {min(times) / base:5.2f}x")
        ratio = min(runs["verify_raw_run (file hash)"]) / base
        verdict = "ok" if ratio <= TARGET_RATIO else "MISSED"
        print(f"verify / sha256 of the bytes: {ratio:.2f}x (target <= {TARGET_RATIO}x): {verdict}")


if __name__ == "__main__":
    main()
