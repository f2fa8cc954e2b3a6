"""Benchmark of the process stage.

1. A 100 s, 2-channel, 12.8 kHz run processed end to end (read, clean, every metric, spectra,
   cleaned file written) by ``pipeline.stages.process.process_run``, against a plain pandas
   implementation of the same steps (rolling median and rank filters via pandas) timed in the
   same process; their outlier flags must agree. Target: at least 3x faster and under 1 s.
2. A one-hour, 3-channel run processed in streaming fashion in a fresh process; its peak
   resident memory is printed (target: under 1 GiB).

Usage: ``uv run python benchmarks/process.py [--skip-hour]``
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

from common import STAND_TOML  # isort: skip (first: BLAS on one thread)
import numpy as np

FS = 12800.0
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
duration_s = {duration}
{channels}
[[runs]]
id = "l020"
length_m = 0.02
excitation_hz = 5.0
"""
)
CHANNEL = '\n[[acquisition.channels]]\nname = "{name}"\nrole = "{role}"\n'


def write_campaign(root: Path, duration_s: float, roles: list[tuple[str, str]]) -> Path:
    channels = "".join(CHANNEL.format(name=n, role=r) for n, r in roles)
    path = root / "campaigns" / "bench.toml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(CAMPAIGN.format(duration=duration_s, channels=channels))
    return path


def synth_block(t: np.ndarray, names: list[str], rng: np.random.Generator) -> dict:
    """Table sine, frame response-like sine, noise and spikes (0.5 per s per channel)."""
    out = {"time_s": t}
    for k, name in enumerate(names):
        amp = 0.383 if k == 0 else 1.8 / k
        x = amp * np.sin(2 * np.pi * 5.01 * t + 0.7 * k) + 0.02 * rng.standard_normal(t.size)
        spikes = rng.random(t.size) < 0.5 / FS
        x[spikes] += rng.choice([-9.81, 9.81], int(spikes.sum()))
        out[name] = x
    return out


def write_raw(root: Path, duration_s: float, roles: list[tuple[str, str]]) -> tuple:
    from pipeline.config import load_campaign
    from pipeline.layout import Layout
    from pipeline.store import RunWriter, channel_metadata, run_metadata

    campaign = load_campaign(write_campaign(root, duration_s, roles))
    layout = Layout(root)
    run = campaign.run("l020")
    meta = run_metadata(
        campaign, run, source={"kind": "virtual"}, status="complete", requested_hz=FS,
        actual_hz=FS, start_time=None, warnings=[],
    )  # fmt: skip
    cmeta = {c.name: channel_metadata(c) for c in campaign.acquisition.channels}
    names = [n for n, _ in roles]
    rng = np.random.default_rng(0)
    n_total = round(duration_s * FS)
    block = 1 << 20
    with RunWriter(layout.raw_run("bench", "l020"), names, cmeta, meta) as writer:
        for start in range(0, n_total, block):
            t = np.arange(start, min(n_total, start + block)) / FS
            writer.write(synth_block(t, names, rng))
    return campaign, layout, run


def pandas_process(path: Path, specs: dict, f_hz: float) -> dict:
    """The same steps with pandas: rolling median and rank filters, metrics, spectra.
    ``specs``: each channel's cleaning spec (as stored in the clean file's metadata)."""
    import pandas as pd
    from scipy.signal import welch

    df = pd.read_parquet(path)
    out = {}
    for name in [c for c in df.columns if c != "time_s"]:
        spec = specs[name]
        window, threshold = spec["window_samples"], spec["threshold"]
        floor, floor_z, rough = spec["floor"], spec["floor_z"], spec["roughness_window"]
        h, q = window // 2, (window // 2 + 1) // 2
        x = df[name].to_numpy()
        s = pd.Series(np.pad(x, h, mode="symmetric"))
        roll = s.rolling(window, center=True)
        med = roll.median().to_numpy()[h:-h]
        lo = roll.quantile((h - q) / (window - 1), interpolation="lower").to_numpy()[h:-h]
        hi = roll.quantile((h + q) / (window - 1), interpolation="lower").to_numpy()[h:-h]
        dev = np.abs(x - med)
        bound = np.maximum(threshold * 1.4826 * np.minimum(hi - med, med - lo), floor)
        cand = np.flatnonzero(dev > bound)
        padded = s.to_numpy()
        wins = padded[cand[:, None] + np.arange(window)]
        mad = np.median(np.abs(wins - med[cand, None]), axis=1)
        flagged = cand[dev[cand] > np.maximum(threshold * 1.4826 * mad, floor)]
        # and beyond the local roughness: robust sigma of the second differences
        xp = np.pad(x, 1, mode="symmetric")
        d2 = pd.Series(np.pad(np.abs(xp[:-2] - 2 * xp[1:-1] + xp[2:]), rough // 2,
                              mode="symmetric"))  # fmt: skip
        r = rough // 2
        sigma = d2.rolling(rough, center=True).median().to_numpy()[r:-r] * 1.4826 / np.sqrt(6)
        flags = np.zeros(x.size, dtype=bool)
        flags[flagged[dev[flagged] > floor_z * sigma[flagged]]] = True
        y = pd.Series(np.where(flags, med, x))
        cycle = (np.arange(y.size) * f_hz / FS).astype(np.int64)
        peaks = y.abs().groupby(cycle).max()
        env = y.abs().rolling(round(FS / f_hz), center=True, min_periods=1).max()
        tail = y.iloc[-round(20 * FS) :].to_numpy()
        spec = np.abs(np.fft.rfft(tail * np.hanning(tail.size)))
        t = np.arange(tail.size) / FS
        design = np.column_stack([np.ones_like(t), np.cos(2 * np.pi * f_hz * t),
                                  np.sin(2 * np.pi * f_hz * t)])  # fmt: skip
        fit = np.linalg.lstsq(design, tail, rcond=None)[0]
        out[name] = {
            "flags": flags,
            "peak": float(y.abs().max()),
            "rms": float(np.sqrt((y**2).mean())),
            "steady": float(peaks.iloc[-100:].median()),
            "env_max": float(env.max()),
            "welch": welch(y.to_numpy(), fs=FS, nperseg=round(10 * FS))[1],
            "spectrum": spec,
            "fit": fit,
        }
    # written as durably as aptmd writes its clean files (temporary file, fsync, rename)
    from pipeline.atomic import atomic_path

    with atomic_path(path.with_name("pandas_clean.parquet")) as tmp:
        df.assign(**{f"{k}_outlier": v["flags"] for k, v in out.items()}).to_parquet(tmp)
    return out


def bench_filter() -> None:
    """The Hampel filter against one scipy.ndimage median filter on 1.28 M samples."""
    from scipy import ndimage

    from pipeline.signal import hampel

    rng = np.random.default_rng(1)
    x = synth_block(np.arange(round(100 * FS)) / FS, ["table"], rng)["table"]
    best_h = best_m = np.inf
    for _ in range(5):
        t0 = time.perf_counter()
        hampel(x, 25, 3.0)
        t1 = time.perf_counter()
        ndimage.median_filter(x, size=25, mode="reflect")
        t2 = time.perf_counter()
        best_h, best_m = min(best_h, t1 - t0), min(best_m, t2 - t1)
    print(f"Hampel filter (exact MAD), 1.28 M samples, w = 25: {best_h:.3f} s; one "
          f"ndimage.median_filter: {best_m:.3f} s ({best_h / best_m:.1f}x)")  # fmt: skip


def bench_100s() -> None:
    from pipeline.stages.process import process_run
    from pipeline.store import read_raw_run

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        campaign, layout, run = write_raw(root, 100.0, [("table", "table"), ("frame", "frame")])
        raw = layout.raw_run("bench", "l020")
        clean = layout.clean_run("bench", "l020")
        ours, ours_cpu = [], []
        for _ in range(5):
            t0, c0 = time.perf_counter(), time.process_time()
            data = process_run(campaign, run, raw, clean)
            ours.append(time.perf_counter() - t0)
            ours_cpu.append(time.process_time() - c0)
        specs = read_raw_run(clean).meta["processing"]["cleaning"]
        theirs, theirs_cpu = [], []
        for _ in range(3):
            t0, c0 = time.perf_counter(), time.process_time()
            ref = pandas_process(raw, specs, data.excitation_hz)
            theirs.append(time.perf_counter() - t0)
            theirs_cpu.append(time.process_time() - c0)
        cleaned = read_raw_run(clean)
        for name in ("table", "frame"):
            spec = cleaned.meta["processing"]["cleaning"][name]
            print(f"  {name}: cleaning spec: window {spec['window_samples']}, threshold "
                  f"{spec['threshold']:.3g}, floor {spec['floor']:.3g} m/s^2")  # fmt: skip
            same = np.array_equal(cleaned.channels[f"{name}_outlier"], ref[name]["flags"])
            print(f"  {name}: outliers {int(ref[name]['flags'].sum())}, flags identical: {same}")
        best, base = min(ours), min(theirs)
        print(f"100 s x 2 channels at 12.8 kHz, end to end: aptmd {best:.3f} s (best of 5; "
              f"CPU {min(ours_cpu):.3f} s), pandas {base:.3f} s (best of 3; CPU "
              f"{min(theirs_cpu):.3f} s): {base / best:.1f}x faster")  # fmt: skip
        cpu, cpu_base = min(ours_cpu), min(theirs_cpu)
        for what, a, b in (("wall", best, base), ("CPU", cpu, cpu_base)):
            ok = a < 1.0 and b / a >= 3.0
            print(f"  target (< 1 s and >= 3x), {what} time: {'met' if ok else 'NOT met'} "
                  f"({a:.3f} s, {b / a:.1f}x)")  # fmt: skip
        print("  (wall time includes fsync and waiting for the CPU on a shared machine)")


HOUR_CHILD = """
import resource, sys, time
from pathlib import Path
from pipeline.config import load_campaign
from pipeline.stages.process import process_run
root = Path(sys.argv[1])
c = load_campaign(root / "campaigns" / "bench.toml")
t0 = time.perf_counter()
d = process_run(c, c.run("l020"), root / "raw/bench/l020.parquet",
                root / "processed/bench/clean/l020.parquet")
dt = time.perf_counter() - t0
# VmHWM is this process's own peak; ru_maxrss would give the parent's when that was larger
# (Linux keeps the high-water mark of the memory that execve replaces)
status = Path("/proc/self/status")
hwm = [l.split()[1] for l in status.read_text().splitlines() if l.startswith("VmHWM")]
rss = int(hwm[0]) / 1024 if hwm else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(f"{d.samples} samples x 3 channels in {dt:.1f} s; peak RSS {rss:.0f} MiB")
"""


def bench_hour() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        t0 = time.perf_counter()
        roles = [("table", "table"), ("frame", "frame"), ("pendulum", "pendulum")]
        write_raw(root, 3600.0, roles)
        size = (root / "raw/bench/l020.parquet").stat().st_size / 2**20
        print(f"one hour, 3 channels: raw file {size:.0f} MiB written in "
              f"{time.perf_counter() - t0:.1f} s")  # fmt: skip
        out = subprocess.run(
            [sys.executable, "-c", textwrap.dedent(HOUR_CHILD), str(root)],
            capture_output=True, text=True, check=True,
        )  # fmt: skip
        print("  streamed: " + out.stdout.strip())
        child = float(out.stdout.split("peak RSS")[1].split()[0])
        print(f"  target (peak memory < 1024 MiB): {'met' if child < 1024 else 'NOT met'}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--skip-hour", action="store_true", help="only the 100 s benchmark")
    args = parser.parse_args()
    bench_filter()
    bench_100s()
    if not args.skip_hour:
        bench_hour()


if __name__ == "__main__":
    main()
