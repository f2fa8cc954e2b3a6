"""Benchmark: ``aptmd run`` end to end, a no-change re-run, and ``--jobs 2`` against serial.

Run with ``uv run python benchmarks/run.py``. In scratch folders (nothing in the project is
touched) it times, each as a fresh ``aptmd`` process as a user or a scheduler would start it:

1. the shipped example campaign from empty raw/, processed/ and reports/ (target: under 30 s);
2. a re-run with nothing changed (target: under 1 s);
3. an 8-run campaign (the example's stand, lengths 1-8 cm) processed from recorded raw runs,
   serial against ``--jobs 2`` (target: at least 1.45x), each the best of 8 runs (``--rounds``):
   the machine's speed drifts from one minute to the next (a virtual machine on a shared
   host), and other load only adds time.
   Serial and parallel runs alternate, and the ratios of the pairs timed back to back are
   shown too.

For the best serial run it shows where the serial time goes: the per-run steps (what ``--jobs``
spreads over two processes), the campaign's single steps (the tables and the figures drawn
from them, the report) and the rest (start-up, planning). From these follows the speed-up
that two processes could reach if they split the per-run steps and the campaign's tables and
figures perfectly (Amdahl's law). A parallel run first waits for its fork server's imports of
the libraries (one core; the serial run pays the same imports inside its first steps), and
its report step runs alone on a worker that has them already; the ceiling counts both. The
parallel run's timeline (from the steps' start times in the summary) shows where its own
time goes.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PROJECT = Path(__file__).resolve().parents[1]
EXAMPLE = PROJECT / "campaigns" / "paper-5hz.toml"
ROUNDS = 8
CAMPAIGN_STEPS = ("process", "campaign-figures")  # the tables, and the figures drawn from them


def user_env() -> dict[str, str]:
    """This environment as on a user's machine, which keeps compiled bytecode (without it every
    start recompiles the imports)."""
    return {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def aptmd(root: Path, *args: str) -> tuple[float, str]:
    """Run one aptmd command in a fresh process; return its wall-clock time in seconds and
    what it printed."""
    started = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-m", "pipeline.cli", "--root", str(root), *args],
        check=True,
        stdout=subprocess.PIPE,
        text=True,
        env=user_env(),
    )
    return time.perf_counter() - started, done.stdout


def import_seconds() -> tuple[float, float]:
    """The fork server's one-time imports of the workers' libraries, and the share of
    WeasyPrint and Jinja2 in them (which a serial run pays in its report step), each measured
    in fresh interpreters as the difference from a bare start."""

    def seconds(code: str) -> float:
        started = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True, env=user_env())
        return time.perf_counter() - started

    def best(code: str) -> float:
        return min(seconds(code) for _ in range(3))

    bare = best("pass")
    return best("import pipeline.stages.worker_imports") - bare, best(
        "import weasyprint, jinja2"
    ) - bare


def step_seconds(summary: str) -> dict[str, float]:
    """Seconds spent in per-run steps, the campaign tables and figures and the report, from
    ``aptmd run --json``."""
    steps = [s for c in json.loads(summary)["campaigns"] for s in c["steps"]]
    return {
        "per_run": sum(s["seconds"] for s in steps if "/" in s["key"]),
        "tables": sum(s["seconds"] for s in steps if s["key"] in CAMPAIGN_STEPS),
        "report": sum(s["seconds"] for s in steps if s["key"] == "report"),
    }


def parallel_timeline(summary: str) -> tuple[float, float, float]:
    """From ``aptmd run --json``: when the first step began, when the last step before the
    report ended, and how long the report took (the campaign's one report step)."""
    steps = [s for c in json.loads(summary)["campaigns"] for s in c["steps"]]
    done = [s for s in steps if s["status"] == "done"]
    before = [s for s in done if s["key"] != "report"]
    report = sum(s["seconds"] for s in done if s["key"] == "report")
    first = min(s["started_s"] for s in done)
    return first, max(s["started_s"] + s["seconds"] for s in before), report


def eight_runs(duration_s: float) -> str:
    """The example campaign with eight damper runs (1-8 cm) and no study."""
    text = EXAMPLE.read_text()
    text = text[: text.index("[[runs]]")]
    text = re.sub(r"duration_s = \d+", f"duration_s = {duration_s:g}", text, count=1)
    text = text.replace('id = "paper-5hz"', 'id = "eight"')
    runs = [
        f'[[runs]]\nid = "l{cm:02d}0"\nlength_m = {cm / 100}\nexcitation_hz = 5.0\n'
        for cm in range(1, 9)
    ]
    return text + "\n".join(runs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--duration",
        type=float,
        default=100.0,
        help="run length of the 8-run campaign in s (default 100)",
    )
    parser.add_argument(
        "--rounds",
        type=int,
        default=ROUNDS,
        help=f"serial and parallel runs of the 8-run campaign, each (default {ROUNDS})",
    )
    args = parser.parse_args()
    os.environ.setdefault("SOURCE_DATE_EPOCH", "1700000000")
    with tempfile.TemporaryDirectory(prefix="aptmd-bench-") as tmp:
        fulls, agains = [], []
        for i in range(args.rounds):  # from empty folders each time; the best of the rounds
            root = Path(tmp) / f"example-{i}"
            (root / "campaigns").mkdir(parents=True)
            shutil.copy(EXAMPLE, root / "campaigns")
            fulls.append(aptmd(root, "run")[0])
            agains.append(aptmd(root, "run")[0])
        full, again = min(fulls), min(agains)
        print(f"example campaign end to end: {full:6.1f} s   (target < 30 s)")
        print(f"no-change re-run:            {again:6.2f} s   (target < 1 s)")

        scratches = {}
        for jobs in ("1", "2"):
            scratch = Path(tmp) / f"eight-{jobs}"
            (scratch / "campaigns").mkdir(parents=True)
            (scratch / "campaigns" / "eight.toml").write_text(eight_runs(args.duration))
            aptmd(scratch, "acquire", "eight", "--yes")  # recorded once, not timed
            scratches[jobs] = scratch
        subprocess.run(["sync"], check=False)  # no write-back of the new raw files in the timings
        pairs = []  # (serial, parallel) runs timed back to back, in alternating order
        for i in range(args.rounds):
            pair = {}
            for jobs in ("1", "2") if i % 2 == 0 else ("2", "1"):
                scratch = scratches[jobs]
                for folder in ("processed", "reports"):
                    shutil.rmtree(scratch / folder, ignore_errors=True)
                pair[jobs] = aptmd(scratch, "run", "--jobs", jobs, "--json")
            pairs.append((pair["1"], pair["2"]))
        preload, weasyprint = import_seconds()
        ratios = sorted(s / p for (s, _), (p, _) in pairs)
        (serial_s, serial_out), (parallel_s, parallel_out) = (
            min((pair[k] for pair in pairs), key=lambda run: run[0]) for k in (0, 1)
        )
        ratio = serial_s / parallel_s
        serial = step_seconds(serial_out)
        per_run, tables = serial["per_run"], serial["tables"]
        rest = serial_s - per_run - tables - serial["report"]
        first, last, report = parallel_timeline(parallel_out)
        alone = rest + preload + serial["report"] - weasyprint  # a worker has WeasyPrint
        spread = max(per_run + tables - (preload - weasyprint), 0.0)  # less the imports
        ceiling = serial_s / (alone + spread / 2)
        print(f"8 runs, serial (best of {args.rounds}):  {serial_s:6.1f} s")
        print(f"8 runs, --jobs 2 (best of {args.rounds}):{parallel_s:6.1f} s")
        print(
            f"speed-up --jobs 2 / serial:  {ratio:6.2f} x  (target >= 1.45 x, "
            f"{os.cpu_count()} cores); the pairs timed back to back gave "
            f"{ratios[0]:.2f}-{ratios[-1]:.2f} x, {ratios[len(ratios) // 2]:.2f} in the middle"
        )
        print(
            f"serial time: per-run steps {per_run:.1f} s, campaign tables and figures "
            f"{tables:.1f} s, report {serial['report']:.1f} s (of which importing WeasyPrint "
            f"and Jinja2 {weasyprint:.1f} s), start-up/planning {rest:.1f} s; the fork "
            f"server's imports {preload:.1f} s"
        )
        print(
            f"ceiling with the per-run steps and the campaign tables and figures split "
            f"perfectly over 2 processes, after the fork server's imports: {ceiling:.2f} x"
        )
        if ratio > 1.02 * ceiling:
            print(
                "  the speed-up exceeds its ceiling: the serial runs were slowed by other load "
                "on the machine, so neither figure is to be trusted; run the benchmark again"
            )
        print(
            f"--jobs 2 timeline, after the command's start-up: the first step at {first:.1f} s "
            f"(once the fork server has imported the libraries), the others until {last:.1f} s, "
            f"then the report alone for {report:.1f} s"
        )


if __name__ == "__main__":
    main()
