"""Benchmark of the report stage on the example campaign.

Setup (not timed): in a scratch root, the example campaign (``campaigns/paper-5hz.toml``: the
reference and 2, 5, 7 cm at 5 Hz, 100 s at 12.8 kHz) is recorded on the virtual stand, then
simulated, processed and fitted with the project's own stages (those not available are skipped
and the report says what is missing).

Timed: ``aptmd report paper-5hz`` (HTML and PDF) in a fresh process, as a user runs it, then a
breakdown in this process (context with figures, HTML, PDF). A second fresh run checks that the
files are byte-identical. Targets: under 10 s, HTML under 3 MB, PDF under 3 MB.

Usage: ``uv run python benchmarks/report.py [--campaign FILE] [--keep DIR]``
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 10.0
TARGET_BYTES = 3_000_000


def prepare(campaign_file: Path, root: Path) -> str:
    """Record, simulate, process and fit the campaign under ``root``; return its id."""
    from pipeline.config import load_campaign
    from pipeline.layout import Layout
    from pipeline.stages.acquire import acquire

    (root / "campaigns").mkdir(parents=True, exist_ok=True)
    target = root / "campaigns" / campaign_file.name
    shutil.copyfile(campaign_file, target)
    campaign, layout = load_campaign(target), Layout(root)
    acquire(layout, campaign, backend="virtual", replace=True)
    try:
        from pipeline.stages.simulate import simulate_campaign
        from pipeline.stages.studies import simulate_studies
    except ImportError:
        print("  simulate stage not available: the report will say so")
    else:
        simulate_campaign(campaign, layout)
        simulate_studies(campaign, layout)
    from pipeline.stages.process import process_campaign

    process_campaign(campaign, layout)
    try:
        from pipeline.stages.fit import fit_campaign

        fit_campaign(campaign, layout)
    except Exception as exc:  # a fit that cannot run must not stop the benchmark
        print(f"  fit skipped: {type(exc).__name__}: {exc}")
    return campaign.id


def fresh_report(root: Path, cid: str) -> tuple[float, float]:
    """Wall and CPU time (user + system) of ``aptmd report`` in a new Python process, imports
    included. Bytecode is cached under the scratch root, as in any normal installation (this
    machine's environment may disable bytecode writing)."""
    env = {**os.environ, "PYTHONPYCACHEPREFIX": str(root / ".pycache")}
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "pipeline.cli", "--root", str(root), "report", cid],
        check=True,
        capture_output=True,
        env=env,
    )
    wall = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def breakdown(root: Path, cid: str) -> dict[str, float]:
    from pipeline.config import load_campaign, resolve_campaign
    from pipeline.layout import Layout
    from pipeline.report.context import build_context
    from pipeline.report.figure_files import draw_figures
    from pipeline.report.render import render_html, render_pdf

    campaign, layout = load_campaign(resolve_campaign(cid, root)), Layout(root)
    draw_figures(campaign, layout)  # warm-up: imports and caches
    render_html(build_context(campaign, layout))
    times = {}
    started = time.perf_counter()
    draw_figures(campaign, layout)
    context = build_context(campaign, layout)
    times["context and figures"] = time.perf_counter() - started
    started = time.perf_counter()
    html = render_html(context)
    times["HTML"] = time.perf_counter() - started
    started = time.perf_counter()
    render_pdf(html)
    times["PDF"] = time.perf_counter() - started
    return times


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--campaign", type=Path, default=ROOT / "campaigns" / "paper-5hz.toml")
    parser.add_argument("--keep", type=Path, help="scratch root to use and keep")
    args = parser.parse_args()
    if not args.campaign.exists():
        print(f"{args.campaign}: no such campaign file")
        return 1
    scratch = args.keep or Path(tempfile.mkdtemp(prefix="aptmd-report-bench-"))
    try:
        print(f"setup in {scratch}: record, simulate, process, fit (not timed)")
        cid = prepare(args.campaign, scratch)
        cold = fresh_report(scratch, cid)  # also fills the bytecode cache
        html_path = scratch / "reports" / cid / "report.html"
        pdf_path = scratch / "reports" / cid / "report.pdf"
        first = (html_path.read_bytes(), pdf_path.read_bytes())
        runs = [fresh_report(scratch, cid) for _ in range(2)]
        identical = first == (html_path.read_bytes(), pdf_path.read_bytes())
        print(f"first run (compiling bytecode): {cold[0]:.2f} s wall, {cold[1]:.2f} s CPU")
        return report_figures(scratch, cid, min(runs), first, identical)
    finally:
        if args.keep is None:
            shutil.rmtree(scratch, ignore_errors=True)


def report_figures(
    scratch: Path, cid: str, best: tuple[float, float], files: tuple, identical: bool
) -> int:
    from io import BytesIO

    from pypdf import PdfReader

    html, pdf = files
    pages = len(PdfReader(BytesIO(pdf)).pages)
    wall, cpu = best
    load = os.getloadavg()[0]
    print(
        f"aptmd report {cid} (HTML + PDF), fresh process, best of 2: {wall:.2f} s wall, "
        f"{cpu:.2f} s CPU (load average {load:.1f} on {os.cpu_count()} cores)"
    )
    for name, value in breakdown(scratch, cid).items():
        print(f"  in process after a warm-up: {name:<20} {value:6.2f} s")
    print(f"HTML {len(html) / 1e6:.2f} MB, PDF {len(pdf) / 1e6:.2f} MB, {pages} pages")
    print(f"byte-identical on a second run: {identical}")
    checks = {
        f"wall time under {TARGET_S:g} s": wall < TARGET_S,
        f"CPU time under {TARGET_S:g} s": cpu < TARGET_S,
        "HTML under 3 MB": len(html) < TARGET_BYTES,
        "PDF under 3 MB": len(pdf) < TARGET_BYTES,
        "byte-identical": identical,
    }
    for name, ok in checks.items():
        print(f"  {'PASS' if ok else 'FAIL'}  {name}")
    return 0 if all(checks.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
