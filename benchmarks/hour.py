"""Benchmark: an hour-long run through the whole pipeline in bounded memory.

Writes a one-hour, 3-channel (table, frame, pendulum) 12.8 kHz raw run (the synthetic signals
of ``benchmarks/process.py``), then runs ``aptmd run`` on its campaign in a fresh process,
serially: cleaning, simulation of the matching case, tables, figures and report. Prints each
step's time and the process's peak resident memory (target: under 1 GiB, as for the process
stage alone; a whole run of 46 M samples x 3 channels is 1.1 GB as float64).

Usage: ``uv run python benchmarks/hour.py``
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import common  # noqa: F401  # isort: skip (first: BLAS on one thread)
from process import write_raw

CHILD = """
import io, sys
from contextlib import redirect_stdout
from pathlib import Path
from pipeline.cli import app
out = io.StringIO()
with redirect_stdout(out):
    app(["--root", sys.argv[1], "run", "bench", "--jobs", "1", "--json"], standalone_mode=False)
# VmHWM is this process's own peak (ru_maxrss would give the parent's when that was larger)
status = Path("/proc/self/status").read_text().splitlines()
hwm = next(int(line.split()[1]) for line in status if line.startswith("VmHWM"))
print(hwm / 1024)
print(out.getvalue())
"""


def main() -> None:
    with tempfile.TemporaryDirectory(prefix="aptmd-hour-") as tmp:
        root = Path(tmp)
        started = time.perf_counter()
        write_raw(root, 3600.0, [("table", "table"), ("frame", "frame"), ("pendulum", "pendulum")])
        size = (root / "raw/bench/l020.parquet").stat().st_size / 2**20
        print(f"one hour, 3 channels: raw file {size:.0f} MiB, written in "
              f"{time.perf_counter() - started:.1f} s")  # fmt: skip
        started = time.perf_counter()
        done = subprocess.run(
            [sys.executable, "-c", textwrap.dedent(CHILD), str(root)],
            capture_output=True, text=True, check=True,
        )  # fmt: skip
        seconds = time.perf_counter() - started
        peak, summary = done.stdout.split("\n", 1)
        steps = json.loads(summary)["campaigns"][0]["steps"]
        print(f"aptmd run, serial: {seconds:.1f} s")
        for step in steps:
            print(f"  {step['key']:<16} {step['status']:<8} {step['seconds']:6.1f} s")
        mib = float(peak)
        verdict = "met" if mib < 1024 else "NOT met"
        print(f"peak resident memory {mib:.0f} MiB   (target < 1024 MiB: {verdict})")


if __name__ == "__main__":
    main()
