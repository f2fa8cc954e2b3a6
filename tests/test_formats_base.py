"""What every reader shares: the regularity of a time column, and the text readers' rows
parsed into columns chunk by chunk."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest


def median_rule(time_s: np.ndarray) -> float | None:
    """The definition, whole-array: every step within tolerance of the median step."""
    from pipeline.formats.base import REGULAR_ABS_TOL_S, REGULAR_REL_TOL

    steps = np.diff(time_s)
    median = float(np.median(steps))
    if median <= 0:
        return None
    if np.max(np.abs(steps - median)) > max(REGULAR_REL_TOL * median, REGULAR_ABS_TOL_S):
        return None
    return (time_s.size - 1) / float(time_s[-1] - time_s[0])


def test_regularity_from_the_steps_spread_is_the_median_rule() -> None:
    """regular_rate_hz decides from the least and greatest step (found block by block) and
    takes the median only when their spread lies between one and two tolerances: the same
    answer as the median rule, jitter below, at and above the tolerance, printed times,
    repeated time stamps, and columns longer than a block."""
    from pipeline.formats.base import _STEP_BLOCK, regular_rate_hz

    rng = np.random.default_rng(0)
    answers = set()
    for k in range(600):
        n = int(rng.integers(3, 3000)) if k % 50 else _STEP_BLOCK + 777
        step = 10 ** rng.uniform(-6, 0)
        jitter = rng.choice([0, 1e-4, 5e-4, 9e-4, 1e-3, 1.5e-3, 2e-3, 5e-3]) * step
        t = np.cumsum(np.full(n, step) + rng.uniform(-jitter, jitter, n))
        if k % 7 == 0:
            t = np.round(t, 6)
        if k % 23 == 0:
            t[int(rng.integers(1, n))] = t[0]
        expected = median_rule(t)
        assert regular_rate_hz(t) == expected, (n, step, jitter)
        answers.add(expected is None)
    assert answers == {True, False}  # both regular and irregular columns were met


ROWS = """0.0,1.5,a
0.1,2.5,
,,
0.2,3.5,4
0.3,x,5
0.4,"6.5",6
0.5,7.5,
"""


@pytest.mark.parametrize(("chunk", "hint"), [(1, 1), (2, 3), (3, 100), (1000, 7)])
def test_rows_parsed_a_chunk_at_a_time_are_the_whole_columns(
    monkeypatch: pytest.MonkeyPatch, chunk: int, hint: int
) -> None:
    """Whatever the chunk, and however many rows were set aside, the same columns: empty
    cells and text NaN, the text cells counted over every chunk, quotes around a number
    ignored, a column that is text in one chunk and numbers in another read as numbers; a row
    of separators dropped only on request."""
    import pipeline.formats.base as base

    monkeypatch.setattr(base, "PARSE_ROWS", chunk)

    def parse(**kw: bool) -> base.Columns:
        source = io.BytesIO(ROWS.encode())
        return base.parse_columns(
            source, sep=",", ncols=3, decimal=".", encoding="utf-8", rows_hint=hint, **kw
        )

    nan = np.nan
    kept = parse()
    assert kept.rows == 7
    np.testing.assert_array_equal(kept.values[0], [0.0, 0.1, nan, 0.2, 0.3, 0.4, 0.5])
    np.testing.assert_array_equal(kept.values[1], [1.5, 2.5, nan, 3.5, nan, 6.5, 7.5])
    np.testing.assert_array_equal(kept.values[2], [nan, nan, nan, 4, 5, 6, nan])
    assert kept.text == [0, 1, 1]
    dropped = parse(drop_blank_rows=True)
    assert dropped.rows == 6
    np.testing.assert_array_equal(dropped.values[1], [1.5, 2.5, 3.5, nan, 6.5, 7.5])


PEAK = """
import sys
from pathlib import Path
import pandas  # imported before the count starts
import pipeline.formats.base as base

def status(key):
    line = next(x for x in Path("/proc/self/status").read_text().splitlines() if x.startswith(key))
    return int(line.split()[1]) * 1024

base.PARSE_ROWS = 50_000
with open(sys.argv[1]) as fh:
    lines = [next(fh) for _ in range(100)]
hint = base.rows_at_most(Path(sys.argv[1]).stat().st_size, lines)
before = status("VmRSS")
table = base.parse_columns(
    sys.argv[1], sep=",", ncols=4, decimal=".", encoding="utf-8", rows_hint=hint
)
print(table.rows, status("VmHWM") - before)
"""


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="reads Linux's VmHWM")
def test_parsed_columns_cost_about_their_numbers(tmp_path: Path) -> None:
    """A 4-column file of 600,000 rows (19 MB of float64) parses, in a process of its own, with
    a peak below twice its numbers: each chunk of text becomes numbers at once (pandas' frame
    of the whole file peaked at 3.8x the numbers)."""
    import subprocess
    import sys

    n = 600_000
    t = np.arange(n) / 1000.0
    path = tmp_path / "r.csv"
    np.savetxt(path, np.column_stack([t, np.sin(t), np.cos(t), t % 1]), fmt="%.6f", delimiter=",")
    done = subprocess.run(
        [sys.executable, "-c", PEAK, str(path)], capture_output=True, text=True, check=True
    )
    rows, peak = (int(x) for x in done.stdout.split())
    assert rows == n
    assert peak < 2 * (4 * n * 8)


def test_a_ragged_column_ends_at_its_last_value() -> None:
    from pipeline.formats.base import ragged_end

    nan = np.nan
    values = np.array([1.0, nan, 2.0, nan, nan])
    end = ragged_end(values)
    np.testing.assert_array_equal(end, [1.0, nan, 2.0])
    assert np.shares_memory(end, values)
    assert ragged_end(np.array([1.0, 2.0])).size == 2
    assert ragged_end(np.array([nan, nan])).size == 0
    assert ragged_end(np.empty(0)).size == 0


def test_the_first_non_increasing_sample_is_found_across_blocks() -> None:
    """Block by block, the same sample as the whole-array rule: a step back or a repeat in
    a block, at a block's first step, or nowhere."""
    from pipeline.formats.base import _STEP_BLOCK, first_non_increasing

    def whole(t: np.ndarray) -> int | None:
        bad = np.flatnonzero(~(np.diff(t) > 0))
        return None if bad.size == 0 else int(bad[0]) + 1

    n = 2 * _STEP_BLOCK + 10
    for at in (None, 1, 17, _STEP_BLOCK - 1, _STEP_BLOCK, _STEP_BLOCK + 1, n - 1):
        for kind in ("back", "repeat"):
            t = np.arange(n, dtype=np.float64)
            if at is not None:
                t[at] = t[at - 1] - 1.0 if kind == "back" else t[at - 1]
            assert first_non_increasing(t) == whole(t) == at
    assert first_non_increasing(np.array([1.0])) is None
    assert first_non_increasing(np.empty(0)) is None


def test_a_time_column_read_on_demand_is_checked_and_shifted_block_by_block() -> None:
    """A Parquet source's time column stays on disk: the time base checks it (finite,
    increasing, regular) and shifts it to the run start a row group at a time, never reading
    it whole, and gives the same seconds as the whole column would."""
    from pipeline.formats.base import Recording, SampleSource, SourceChannel, blocks
    from pipeline.formats.timebase import time_base
    from pipeline.store import ROW_GROUP_ROWS

    n = 3 * ROW_GROUP_ROWS + 5
    t = 12.5 + np.arange(n) / 1000.0
    reads: list[int] = []

    def read(offset: int, count: int) -> np.ndarray:
        reads.append(count)
        return t[offset : offset + count].copy()

    source = SampleSource(n, read)
    ch = SourceChannel(name="a", data=np.zeros(n - 2), time_s=source, time_column="t")
    rec = Recording(path=Path("r.parquet"), format="parquet", channels=[ch])
    rec.time_columns["t"] = source
    base = time_base(rec, [ch], "t", None, [])
    assert base.samples == n - 2 and base.offset_s == 12.5
    assert base.actual_hz == pytest.approx(1000.0, rel=1e-9)
    shifted = np.concatenate([base.block(a, b) for a, b in blocks(n - 2, ROW_GROUP_ROWS)])
    np.testing.assert_array_equal(shifted, t[: n - 2] - t[0])
    assert max(reads) <= ROW_GROUP_ROWS + 1
