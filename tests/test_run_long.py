"""A long run through the whole pipeline in bounded memory (``benchmarks/hour.py`` times an
hour-long one)."""

from __future__ import annotations

import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

EXAMPLE = Path(__file__).resolve().parents[1] / "campaigns" / "paper-5hz.toml"
CHILD = """
import sys
from pathlib import Path
from pipeline.cli import app
try:
    app(["--root", sys.argv[1], "-q", "run", "long"], standalone_mode=False)
finally:  # this process's own peak (VmHWM), whatever happened
    status = Path("/proc/self/status").read_text().splitlines()
    print(next(int(line.split()[1]) for line in status if line.startswith("VmHWM")) // 1024)
"""


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="needs Linux's /proc")
def test_a_ten_minute_run_goes_through_aptmd_run_in_bounded_memory(tmp_path: Path) -> None:
    """A 600 s, 12.8 kHz run recorded on the virtual stand, cleaned, simulated, drawn and
    reported by one ``aptmd run``: its peak memory stays near that of a short run (about
    330 MiB). Holding the run whole in the simulation and the figures, as aptmd once did, took
    1.87 GB here."""
    text = EXAMPLE.read_text()
    head = re.sub(r"duration_s = \d+", "duration_s = 600", text[: text.index("[[runs]]")], count=1)
    head = head.replace('id = "paper-5hz"', 'id = "long"')
    runs = '[[runs]]\nid = "l020"\nlength_m = 0.02\nexcitation_hz = 5.0\nactivation_s = 2.0\n'
    (tmp_path / "campaigns").mkdir()
    (tmp_path / "campaigns" / "long.toml").write_text(head + runs)
    done = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(CHILD), str(tmp_path)],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    *_, peak = done.stdout.split()
    assert (tmp_path / "reports" / "long" / "report.pdf").stat().st_size > 0
    assert (tmp_path / "processed" / "long" / "sim" / "l020.parquet").exists()
    assert int(peak) < 700, f"aptmd run peaked at {peak} MiB on a 600 s run"
