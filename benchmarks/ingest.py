"""Ingest benchmark: a 100 s, 3-channel, 12.8 kHz TDMS file, end to end against a bare baseline.

The baseline is the least any ingest must do: ``TdmsFile.read`` and one ``pyarrow`` Parquet
write of the same columns (time + 3 channels) with the store's settings. aptmd's ingest adds
the source's sha256, unit conversion, checks (finite data, increasing time), the metadata
documents, block-wise writing with progress, fsync and the atomic rename. Target: at most
1.5x the baseline (best of 7 interleaved runs each).

Then the peak memory, each way in a fresh process: a 300 s CSV export and the same as LVM (143
MiB each) against pandas reading their numbers and writing Parquet (target: at most 1.5x
pandas' own), and an hour-long TDMS
recording (3 channels at 12.8 kHz in one-second segments, as DAQmx logs it: 1.1 GB) against the
bare baseline above: aptmd reads TDMS block by block, so its peak stays bounded (target: under
500 MiB) where reading the file whole needs more than the file's size.

Run: ``uv run python benchmarks/ingest.py [--skip-hour]``.
"""

from __future__ import annotations

import argparse
import contextlib
import subprocess
import sys
import tempfile
import textwrap
import time
from collections.abc import Iterator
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


def write_source(
    path: Path, duration_s: float = DURATION_S, segment_s: float | None = None
) -> None:
    """The recording: one segment, or one per ``segment_s`` seconds."""
    from nptdms import ChannelObject, TdmsWriter

    n = int(RATE_HZ * duration_s)
    step = n if segment_s is None else int(RATE_HZ * segment_s)
    rng = np.random.default_rng(1)
    props = {"wf_increment": 1 / RATE_HZ, "wf_start_offset": 0.0, "unit_string": "g"}
    with TdmsWriter(path) as writer:
        for start in range(0, n, step):
            t = np.arange(start, min(start + step, n)) / RATE_HZ
            writer.write_segment(
                [
                    ChannelObject(
                        "Accel",
                        f"ai{k}",
                        0.04 * np.sin(2 * np.pi * 5 * t + k) + 0.002 * rng.standard_normal(t.size),
                        properties=props if start == 0 else {},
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


@contextlib.contextmanager
def scratch(source_name: str = "rec.tdms", campaign: str = CAMPAIGN) -> Iterator[Path]:
    """A scratch root with the campaign file; yields where its recording goes."""
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "campaigns").mkdir()
        (Path(tmp) / "campaigns" / "bench.toml").write_text(campaign)
        yield Path(tmp) / "campaigns" / source_name


def bench_100s() -> bool:
    """The 100 s recording, aptmd against the bare baseline; True when the target is met."""
    from pipeline.config import load_campaign
    from pipeline.layout import Layout
    from pipeline.stages.ingest import ingest_campaign

    with scratch() as source:
        root = source.parents[1]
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
        return i / b <= 1.5


PEAK = """
import resource, sys, time
from pathlib import Path
sys.path.insert(0, {benchmarks!r})
import ingest
root, source, how = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3]
t0 = time.perf_counter()
if how == "bare" and source.suffix == ".tdms":
    ingest.bare(source, root / "bare.parquet")
elif how == "bare":  # pandas on the numbers alone (an LVM file's headers skipped)
    import pandas as pd
    sep, skip = ingest.TEXT_LAYOUT[source.suffix]
    pd.read_csv(source, sep=sep, skiprows=skip).to_parquet(root / "bare.parquet")
else:
    from pipeline.config import load_campaign
    from pipeline.layout import Layout
    from pipeline.stages.ingest import ingest_campaign
    ingest_campaign(load_campaign(root / "campaigns" / "bench.toml"), Layout(root), replace=True)
dt = time.perf_counter() - t0
# VmHWM is this process's own peak (ru_maxrss may be the parent's, which execve replaced)
hwm = [l.split()[1] for l in Path("/proc/self/status").read_text().splitlines()
       if l.startswith("VmHWM")]
rss = int(hwm[0]) / 1024 if hwm else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(f"{{dt:.1f}} {{rss:.0f}}")
"""


def peaks(root: Path, source: Path) -> dict[str, float]:
    """Peak memory (MiB) of the bare baseline and of aptmd's ingest, each in a fresh process."""
    child = textwrap.dedent(PEAK.format(benchmarks=str(Path(__file__).parent)))
    out = {}
    for how in ("bare", "aptmd"):
        done = subprocess.run(
            [sys.executable, "-c", child, str(root), str(source), how],
            capture_output=True, text=True, check=True,
        )  # fmt: skip
        seconds, out[how] = (float(x) for x in done.stdout.split())
        print(f"  {how:5s}: {seconds:5.1f} s, peak RSS {out[how]:5.0f} MiB")
    return out


def bench_hour() -> bool:
    """The hour-long TDMS recording; True when the target is met."""
    with scratch() as source:
        root = source.parents[1]
        write_source(source, 3600.0, segment_s=1.0)
        print(f"one hour: {source.stat().st_size / 2**20:.0f} MiB TDMS in 3600 segments")
        peak = peaks(root, source)
        print(f"  aptmd / bare peak memory: {peak['aptmd'] / peak['bare']:.2f} "
              f"(target: under 500 MiB)")  # fmt: skip
        return peak["aptmd"] < 500


LVM_HEADER = """LabVIEW Measurement\t
Separator\tTab
Decimal_Separator\t.
X_Columns\tOne
***End_of_Header***\t
Channels\t3\t\t\t
Y_Unit_Label\tg\tg\tg\t
Delta_X\t0.000078125\t0.000078125\t0.000078125\t
***End_of_Header***\t
"""


TEXT_LAYOUT = {".csv": (",", 0), ".lvm": ("\t", LVM_HEADER.count("\n"))}  # sep, header lines


def bench_text(fmt: str) -> bool:
    """A 300 s CSV or LVM export against pandas reading its numbers and writing Parquet; True
    when aptmd's peak memory is at most 1.5x pandas' own."""
    columns = 'columns = { table = "ai0", frame = "ai1", pendulum = "ai2" }'
    lines = CAMPAIGN.replace("rec.tdms", f"rec.{fmt}").splitlines()
    text = "\n".join(columns if line.startswith("columns") else line for line in lines) + "\n"
    with scratch(f"rec.{fmt}", text) as source:
        root = source.parents[1]
        n = int(RATE_HZ * 300)
        rng = np.random.default_rng(1)
        t = np.arange(n) / RATE_HZ
        data = [
            0.04 * np.sin(2 * np.pi * 5 * t + k) + 0.002 * rng.standard_normal(n) for k in range(3)
        ]
        sep, _ = TEXT_LAYOUT[source.suffix]
        with open(source, "w") as fh:
            fh.write(LVM_HEADER if fmt == "lvm" else "")
            names = (
                ["X_Value", "ai0", "ai1", "ai2"]
                if fmt == "lvm"
                else ["time (s)", "ai0 (g)", "ai1 (g)", "ai2 (g)"]
            )
            fh.write(sep.join(names) + "\n")
            np.savetxt(fh, np.column_stack([t, *data]), fmt="%.6f", delimiter=sep)
        print(f"300 s {fmt.upper()} export: {source.stat().st_size / 2**20:.0f} MiB, 4 columns")
        peak = peaks(root, source)
        ratio = peak["aptmd"] / peak["bare"]
        print(f"  aptmd / pandas peak memory: {ratio:.2f} (target <= 1.5)")
        return ratio <= 1.5


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--skip-hour", action="store_true", help="only the 100 s benchmark")
    args = parser.parse_args()
    met = bench_100s()
    met = bench_text("csv") and met
    met = bench_text("lvm") and met
    if not args.skip_hour:
        met = bench_hour() and met
    return 0 if met else 1


if __name__ == "__main__":
    sys.exit(main())
