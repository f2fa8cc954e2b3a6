"""Benchmark: the example campaign from empty folders, serial, in CPU time, against a baseline.

Run with ``uv run python benchmarks/example_cpu.py [--baseline CHECKOUT] [--rounds N]``. Each
round runs ``aptmd run`` (serial) on the shipped example campaign from empty raw/, processed/
and reports/ in a fresh process and prints its wall time, its processor time (user + system,
``getrusage`` of the child) and the seconds of each kind of step (``--json``). With
``--baseline`` (another checkout of the project, e.g. ``git worktree add /tmp/base main``) the
same is run with that checkout's package, alternating with this one, so that both are measured
in the same minutes: on a shared machine wall-clock times from different minutes do not
compare, and processor time drifts less (but still grows when other jobs share the caches).
The outputs of both are compared file by file at the end.
"""

from __future__ import annotations

import argparse
import collections
import hashlib
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PROJECT = Path(__file__).resolve().parents[1]
EXAMPLE = PROJECT / "campaigns" / "paper-5hz.toml"


def run_once(package: Path, root: Path) -> tuple[float, float, dict[str, float]]:
    """``aptmd run`` from empty with the package of ``package``; (wall s, CPU s, step kinds' s)."""
    shutil.rmtree(root, ignore_errors=True)
    (root / "campaigns").mkdir(parents=True)
    shutil.copy(EXAMPLE, root / "campaigns")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env.update(PYTHONPATH=str(package), SOURCE_DATE_EPOCH="1700000000")
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-m", "pipeline.cli", "--root", str(root), "run", "--json"],
        check=True, stdout=subprocess.PIPE, text=True, env=env, cwd=package,
    )  # fmt: skip
    wall = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
    kinds: dict[str, float] = collections.defaultdict(float)
    for campaign in json.loads(done.stdout)["campaigns"]:
        for step in campaign["steps"]:
            kinds[step["key"].split("/")[0]] += step["seconds"]
    return wall, cpu, dict(kinds)


def digests(root: Path) -> dict[str, str]:
    """sha256 of every file aptmd wrote (the manifest and lock aside)."""
    out = {}
    for path in sorted(root.rglob("*")):
        rel = path.relative_to(root)
        if path.is_file() and rel.parts[0] in ("raw", "processed", "reports"):
            if path.name not in ("manifest.json", "lock") and not path.name.endswith(".lock"):
                out[str(rel)] = hashlib.sha256(path.read_bytes()).hexdigest()
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", type=Path, help="another checkout, run alternately")
    parser.add_argument("--rounds", type=int, default=2, help="runs of each (default 2)")
    args = parser.parse_args()
    versions = {"this": PROJECT}
    if args.baseline is not None:
        versions = {"baseline": args.baseline.resolve(), **versions}
    best: dict[str, tuple[float, float]] = {}
    with tempfile.TemporaryDirectory(prefix="aptmd-cpu-") as tmp:
        for round_ in range(1, args.rounds + 1):
            for name, package in versions.items():
                load = os.getloadavg()[0]
                wall, cpu, kinds = run_once(package, Path(tmp) / name)
                steps = "  ".join(f"{k} {v:.1f}" for k, v in kinds.items())
                print(f"round {round_}, {name:8s} (load {load:4.1f}): {wall:6.1f} s wall, "
                      f"{cpu:5.1f} s CPU; step seconds: {steps}", flush=True)  # fmt: skip
                old = best.get(name, (float("inf"), float("inf")))
                best[name] = (min(old[0], wall), min(old[1], cpu))
        for name, (wall, cpu) in best.items():
            print(f"best of {args.rounds}, {name}: {wall:.1f} s wall, {cpu:.1f} s CPU")
        if "baseline" in best:
            ratio = best["this"][1] / best["baseline"][1]
            print(f"CPU this / baseline: {ratio:.2f}")
            a, b = digests(Path(tmp) / "baseline"), digests(Path(tmp) / "this")
            differ = sorted(k for k in a.keys() | b.keys() if a.get(k) != b.get(k))
            print(f"files that differ from the baseline's ({len(differ)} of {len(b)}):")
            for key in differ:
                print(f"  {key}")


if __name__ == "__main__":
    main()
