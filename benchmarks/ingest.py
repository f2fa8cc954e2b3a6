"""Ingest benchmark: a 100 s, 3-channel, 12.8 kHz TDMS file, end to end against a bare baseline.

The baseline is the least any ingest must do: ``TdmsFile.read`` and one ``pyarrow`` Parquet
write of the same columns (time + 3 channels) with the store's settings. aptmd's ingest adds
the source's sha256, unit conversion, checks (finite data, increasing time), the metadata
documents, block-wise writing with progress, fsync and the atomic rename. Target: at most
1.5x the baseline (best of 7 interleaved runs each). Run: ``uv run python benchmarks/ingest.py``.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

from common import STAND_TOML  # isort: skip (first: BLAS on one thread)
import numpy as np

RATE_HZ = 12_800.0
DURATION_S = 100.0
REPEATS = 7

CAMPAIGN = (
    """\
[campaign]
id = "bench"

"""
    + STAND_TOML
    + """
[acquisition]
sample_rate_hz = 12800
duration_s = 100

[[acquisition.channels]]
name = "table"
role = "table"

[[acquisition.channels]]
name = "frame"
role = "frame"

[[acquisition.channels]]
name = "pendulum"
role = "pendulum"

[[runs]]
id = "r"
source = "rec.tdms"
columns = { table = "/'Accel'/'ai0'", frame = "/'Accel'/'ai1'", pendulum = "/'Accel'/'ai2'" }
"""
)


def write_source(path: Path) -> None:
    from nptdms import ChannelObject, TdmsWriter

    n = int(RATE_HZ * DURATION_S)
    t = np.arange(n) / RATE_HZ
    rng = np.random.default_rng(1)
    props = {"wf_increment": 1 / RATE_HZ, "wf_start_offset": 0.0, "unit_string": "g"}
    with TdmsWriter(path) as writer:
        writer.write_segment(
            [
                ChannelObject(
                    "Accel",
                    f"ai{k}",
                    0.04 * np.sin(2 * np.pi * 5 * t + k) + 0.002 * rng.standard_normal(n),
                    properties=props,
                )
                for k in range(3)
            ]
        )


def bare(source: Path, out: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq
    from nptdms import TdmsFile

    tdms = TdmsFile.read(source)
    columns = {c.name: c[:] for c in tdms["Accel"].channels()}
    n = len(next(iter(columns.values())))
    table = pa.table({"time_s": np.arange(n) / RATE_HZ, **columns})
    pq.write_table(
        table,
        out,
        compression="zstd",
        use_dictionary=False,
        column_encoding=dict.fromkeys(table.column_names, "BYTE_STREAM_SPLIT"),
    )


def main() -> int:
    from pipeline.config import load_campaign
    from pipeline.layout import Layout
    from pipeline.stages.ingest import ingest_campaign

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        source = root / "campaigns" / "rec.tdms"
        source.parent.mkdir()
        (root / "campaigns" / "bench.toml").write_text(CAMPAIGN)
        write_source(source)
        campaign, layout = load_campaign(root / "campaigns" / "bench.toml"), Layout(root)
        bare_s, ingest_s = [], []
        for _ in range(REPEATS):
            start = time.perf_counter()
            bare(source, root / "bare.parquet")
            bare_s.append(time.perf_counter() - start)
            start = time.perf_counter()
            (result,) = ingest_campaign(campaign, layout, replace=True)
            ingest_s.append(time.perf_counter() - start)
            assert result.samples == int(RATE_HZ * DURATION_S)
        size_mb = source.stat().st_size / 1e6
        b, i = min(bare_s), min(ingest_s)  # best of N, as timeit does: least disturbed by load
        print(f"source: {size_mb:.1f} MB TDMS, 3 channels x {int(RATE_HZ * DURATION_S):,} samples")
        print(f"bare npTDMS read + pyarrow write: {b * 1e3:.0f} ms (best of {REPEATS})")
        print(f"aptmd ingest, end to end:        {i * 1e3:.0f} ms (best of {REPEATS})")
        print(f"ratio: {i / b:.2f} (target <= 1.5)")
        return 0 if i / b <= 1.5 else 1


if __name__ == "__main__":
    sys.exit(main())
