"""Benchmark: the recording path at 3 channels x 12.8 kHz, as fast as it goes.

Two feeds, both through the same ``record_run`` (journal append + fsync per 0.1 s chunk, then
the journal turned into Parquet row group by row group):

- ``virtual``: the virtual stand generating every chunk (crank table, exact frame response,
  noise, spikes, ADC);
- ``scripted``: a source that hands over a ready chunk (what a driver read costs nothing), so
  the figure is the journal + Parquet path alone.

Each measurement runs in a fresh child process and reports wall time, how many times faster
than real time, and the child's peak resident memory. Targets: at least 50x real time, and
under 500 MiB peak for a one-hour run.

    uv run python benchmarks/acquire.py                 # 100 s runs, then a one-hour run
    uv run python benchmarks/acquire.py --hour-feed none --seconds 30
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from common import STAND_TOML  # isort: skip (first: BLAS on one thread)
import numpy as np

CAMPAIGN = (
    """\
[campaign]
id = "bench"

"""
    + STAND_TOML
    + """
[acquisition]
backend = "virtual"
sample_rate_hz = 12800
duration_s = {duration_s}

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
id = "l020"
length_m = 0.02
excitation_hz = 5.0
"""
)


class ScriptedSource:
    """Hands over the same ready chunk until the run's duration is reached."""

    kind = "virtual"

    def __init__(self, campaign: object, chunk: int) -> None:
        acq = campaign.acquisition  # type: ignore[attr-defined]
        self.channels = acq.channels
        self.requested_rate_hz = self.actual_rate_hz = float(acq.sample_rate_hz)
        self.total_samples = round(acq.duration_s * self.actual_rate_hz)
        self.warnings: list[str] = []
        # distinct blocks, more than a row group's worth, so compression sees real noise
        blocks = -(-300_000 // chunk)
        rng = np.random.default_rng(0)
        self.blocks = rng.standard_normal((blocks, len(self.channels), chunk))
        self.chunk = chunk
        self.done = 0

    def source_info(self) -> dict:
        return {"kind": "virtual", "benchmark": "scripted"}

    def start(self) -> str:
        return "2024-01-01T00:00:00+00:00"

    def read(self):
        from pipeline.acquire.base import Chunk

        if self.done >= self.total_samples:
            return None
        n = min(self.chunk, self.total_samples - self.done)
        block = self.blocks[(self.done // self.chunk) % len(self.blocks), :, :n]
        self.done += n
        return Chunk(block.copy())

    def close(self) -> None:
        return None


def child(feed: str, duration_s: float, folder: Path, chunk_s: float) -> dict:
    """One recording in this process (imports warmed up first); returns the measurements."""
    import pyarrow.parquet  # noqa: F401 - warm the imports the recording path makes lazily
    import scipy.linalg
    import scipy.signal  # noqa: F401

    from pipeline.acquire.recorder import record_run
    from pipeline.acquire.virtual import VirtualSource
    from pipeline.config import load_campaign
    from pipeline.layout import Layout

    path = folder / "campaigns" / "bench.toml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(CAMPAIGN.format(duration_s=duration_s))
    campaign = load_campaign(path)
    run = campaign.run("l020")
    warm = folder / "warm" / "campaigns" / "bench.toml"  # import everything, untimed
    warm.parent.mkdir(parents=True)
    warm.write_text(CAMPAIGN.format(duration_s=1.0))
    warm_campaign = load_campaign(warm)
    record_run(Layout(folder / "warm"), warm_campaign, run, VirtualSource(warm_campaign, run))
    chunk = round(chunk_s * campaign.acquisition.sample_rate_hz)
    if feed == "virtual":
        source = VirtualSource(campaign, run, chunk=chunk)
    else:
        source = ScriptedSource(campaign, chunk)
    fsync_ms = fsync_latency_ms(folder)
    start = time.perf_counter()
    result = record_run(Layout(folder), campaign, run, source)
    wall_s = time.perf_counter() - start
    size = result.path.stat().st_size if result.path is not None else 0
    return {
        "feed": feed,
        "chunk_s": chunk_s,
        "duration_s": duration_s,
        "samples": result.samples,
        "wall_s": round(wall_s, 2),
        "x_real_time": round(duration_s / wall_s, 1),
        "peak_rss_mib": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
        "parquet_mib": round(size / 2**20, 1),
        "status": result.status,
        "fsync_ms": round(fsync_ms, 2),
    }


def fsync_latency_ms(folder: Path, count: int = 50) -> float:
    """Median time to append one 0.1 s chunk (3 x 1280 float64) and fsync it, ms."""
    import os
    import statistics

    payload = os.urandom(3 * 1280 * 8)
    path = folder / "fsync-probe.bin"
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    times = []
    try:
        for _ in range(count):
            start = time.perf_counter()
            os.write(fd, payload)
            os.fsync(fd)
            times.append(time.perf_counter() - start)
    finally:
        os.close(fd)
        path.unlink()
    return 1000 * statistics.median(times)


def measure(feed: str, duration_s: float, chunk_s: float) -> dict:
    with tempfile.TemporaryDirectory(prefix="aptmd-bench-") as folder:
        command = [sys.executable, __file__, "--child", feed, "--seconds", str(duration_s)]
        out = subprocess.run(
            [*command, "--chunk-s", str(chunk_s), folder],
            check=True,
            capture_output=True,
            text=True,
        )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=100.0, help="length of the short runs")
    parser.add_argument(
        "--hour-feed",
        choices=("virtual", "scripted", "none"),
        default="virtual",
        help="feed of the one-hour memory run, 1 s chunks (none: skip it)",
    )
    parser.add_argument("--repeats", type=int, default=3, help="tries per short run (median)")
    parser.add_argument("--chunk-s", type=float, default=0.1, help=argparse.SUPPRESS)
    parser.add_argument("--child", choices=("virtual", "scripted"), help=argparse.SUPPRESS)
    parser.add_argument("folder", nargs="?", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        result = child(args.child, args.seconds, Path(args.folder), args.chunk_s)
        print(json.dumps(result))
        return
    rows = []
    for chunk_s in (0.1, 1.0):
        for feed in ("scripted", "virtual"):
            tries = [measure(feed, args.seconds, chunk_s) for _ in range(args.repeats)]
            tries.sort(key=lambda r: r["x_real_time"])
            rows.append(tries[len(tries) // 2])  # the median try
            rows[-1]["spread"] = f"{tries[0]['x_real_time']}-{tries[-1]['x_real_time']}"
    if args.hour_feed != "none":
        rows.append(measure(args.hour_feed, 3600.0, 1.0))
    print(
        f"{'feed':9} {'chunk s':>7} {'run s':>6} {'wall s':>7} {'x real time':>11} "
        f"{'(spread)':>13} {'fsync ms':>8} {'peak MiB':>9} {'file MiB':>9}"
    )
    for r in rows:
        print(
            f"{r['feed']:9} {r['chunk_s']:7.1f} {r['duration_s']:6.0f} {r['wall_s']:7.2f} "
            f"{r['x_real_time']:11.1f} {r.get('spread', ''):>13} {r['fsync_ms']:8.2f} "
            f"{r['peak_rss_mib']:9.1f} {r['parquet_mib']:9.1f}"
        )
    for chunk_s in (0.1, 1.0):
        slowest = min(r["x_real_time"] for r in rows if r["chunk_s"] == chunk_s)
        verdict = "met" if slowest >= 50 else "NOT met"
        print(f"{chunk_s} s chunks: target >= 50x real time {verdict} (slowest {slowest}x)")
    if args.hour_feed != "none":
        peak = rows[-1]["peak_rss_mib"]
        verdict = "met" if peak < 500 else "NOT met"
        print(f"one-hour run: target peak < 500 MiB {verdict} ({peak} MiB)")


if __name__ == "__main__":
    main()
