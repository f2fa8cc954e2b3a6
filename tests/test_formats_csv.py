"""CSV / delimited text reader: generated variants and the real recordings."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipeline.errors import DataError, UnknownFormatError
from pipeline.formats import read_recording, sniff_format
from pipeline.formats.csv import read_csv


def write(tmp_path: Path, text: str, name: str = "r.csv", encoding: str = "utf-8") -> Path:
    path = tmp_path / name
    path.write_bytes(text.encode(encoding))
    return path


@pytest.mark.parametrize("delim", [",", ";", "\t", "|", "   "])
def test_delimiters_are_sniffed(tmp_path: Path, delim: str) -> None:
    rows = ["time", "acc [g]"], ["0", "0.5"], ["0.01", "-0.25"], ["0.02", "1e-3"]
    rec = read_csv(write(tmp_path, "\n".join(delim.join(r) for r in rows) + "\n"))
    acc = rec.channel("acc [g]")
    assert rec.channel("acc") is acc
    assert acc.unit == "g" and acc.time_column == "time"
    np.testing.assert_allclose(acc.data, [0.5, -0.25, 1e-3])
    assert acc.sample_rate_hz == pytest.approx(100.0)


def test_decimal_commas_with_semicolons(tmp_path: Path) -> None:
    rec = read_csv(write(tmp_path, "t;a (m/s^2)\n0,000;1,5\n0,002;-2,25\n0,004;3,0\n"))
    a = rec.channel("a")
    np.testing.assert_allclose(a.data, [1.5, -2.25, 3.0])
    assert a.sample_rate_hz == pytest.approx(500.0)
    assert "decimal commas" in rec.notes


@pytest.mark.parametrize(
    ("encoding", "note"),
    [("utf-8-sig", "UTF-8 byte-order mark removed"), ("utf-16", "UTF-16 byte-order mark")],
)
def test_byte_order_marks(tmp_path: Path, encoding: str, note: str) -> None:
    rec = read_csv(write(tmp_path, "Time,Acceleration\n0,1\n0.1,2\n0.2,3\n", encoding=encoding))
    assert [c.name for c in rec.channels] == ["Acceleration"]
    assert list(rec.time_columns) == ["Time"]
    assert any(n.startswith(note) for n in rec.notes)


@pytest.mark.parametrize(
    ("heading", "name", "unit"),
    [
        ("Acceleration (m/s^2)", "Acceleration", "m/s^2"),
        ("a [g]", "a", "g"),
        ("Excitation (Trigger)", "Excitation (Trigger)", None),
        ("x (in/s^2)", "x", "in/s^2"),
        ("y", "y", None),
    ],
)
def test_unit_suffixes(tmp_path: Path, heading: str, name: str, unit: str | None) -> None:
    rec = read_csv(write(tmp_path, f"time,{heading}\n0,1\n1,2\n2,3\n"))
    ch = rec.channel(heading)
    assert rec.channel(name) is ch and ch.unit == unit


def test_units_row_under_the_heading(tmp_path: Path) -> None:
    rec = read_csv(write(tmp_path, "time,table,frame\ns,g,m/s^2\n0,1,2\n1,3,4\n2,5,6\n"))
    assert (rec.channel("table").unit, rec.channel("frame").unit) == ("g", "m/s^2")
    np.testing.assert_allclose(rec.channel("frame").data, [2, 4, 6])


def test_runs_side_by_side_keep_their_own_time(tmp_path: Path) -> None:
    text = "Time,A (g),,,Time,B (g)\n0,1,,,0,10\n0.1,2,,,0.2,20\n,,,,0.4,30\n"
    rec = read_csv(write(tmp_path, text))
    a, b = rec.channel("A"), rec.channel("B")
    assert (a.time_column, b.time_column) == ("Time", "Time.1")
    assert a.samples == 2 and b.samples == 3  # ragged: A ends where its data ends
    np.testing.assert_allclose(b.time_s, [0, 0.2, 0.4])
    assert "duplicated column name 'Time': this copy is addressed as 'Time.1'" in rec.notes
    assert "blank column 3 dropped" in rec.notes and "blank column 4 dropped" in rec.notes


def test_time_column_hint_overrides(tmp_path: Path) -> None:
    rec = read_csv(write(tmp_path, "clock,a\n0,1\n0.5,2\n1.0,3\n"), time_column="clock")
    assert rec.channel("a").time_column == "clock"
    assert rec.channel("a").sample_rate_hz == pytest.approx(2.0)
    with pytest.raises(DataError, match=r"time column 'tick' not found; the file holds: 'clock'"):
        read_csv(write(tmp_path, "clock,a\n0,1\n0.5,2\n1.0,3\n"), time_column="tick")


def test_time_in_milliseconds_is_converted(tmp_path: Path) -> None:
    rec = read_csv(write(tmp_path, "t (ms),a\n0,1\n10,2\n20,3\n"))
    np.testing.assert_allclose(rec.channel("a").time_s, [0, 0.01, 0.02])


def test_headerless_numeric_file_names_columns_by_position(tmp_path: Path) -> None:
    rec = read_csv(write(tmp_path, "1.0\t2.0\t3.0\n4.0\t5.0\t6.0\n", name="x.dat"))
    assert [c.name for c in rec.channels] == ["1", "2", "3"]
    assert all(c.sample_rate_hz is None and c.time_s is None for c in rec.channels)
    np.testing.assert_allclose(rec.channel("2").data, [2, 5])


def test_irregular_sampling_is_kept_and_reported(tmp_path: Path) -> None:
    rec = read_csv(write(tmp_path, "time,a\n0,1\n0.05,2\n0.07,3\n0.15,4\n"))
    a = rec.channel("a")
    assert a.sample_rate_hz is None
    np.testing.assert_allclose(a.time_s, [0, 0.05, 0.07, 0.15])
    assert rec.problems == [
        "a: irregular sampling (steps 0.02 to 0.08 s, mean rate 20 Hz); the real time column "
        "'time' is kept, nothing is resampled"
    ]


def test_printed_time_rounding_is_still_regular(tmp_path: Path) -> None:
    t = np.arange(200) / 1652.89
    text = "time,a\n" + "".join(f"{x:.6f},{i}\n" for i, x in enumerate(t))
    rec = read_csv(write(tmp_path, text))
    assert rec.channel("a").sample_rate_hz == pytest.approx(1652.89, rel=1e-4)


def test_text_columns_and_bad_cells(tmp_path: Path) -> None:
    rec = read_csv(write(tmp_path, "time,label,a\n0,x,1\n1,y,oops\n2,z,3\n"))
    assert [c.name for c in rec.channels] == ["a"]
    assert "column 'label' holds text, not numbers: left out" in rec.notes
    assert "a: 1 cells are not numbers (read as empty)" in rec.problems
    assert "a: 1 empty cells inside the data" in rec.problems


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "the file is empty"),
        ("\n\n  \n", "the file is empty"),
        ("time,a\n", "the file holds a header but no data rows"),
        (
            "name,comment\nx,y\n",
            "no numeric column with data (column 'name' holds text, not numbers: left out; "
            "column 'comment' holds text, not numbers: left out; numbers are read as 1.5, -2e-3 "
            "or 1,5)",
        ),
    ],
)
def test_bad_files_are_refused(tmp_path: Path, text: str, message: str) -> None:
    path = write(tmp_path, text)
    with pytest.raises(DataError) as err:
        read_recording(path)
    assert str(err.value) == f"{path}: {message}"


def test_binary_file_of_unknown_format(tmp_path: Path) -> None:
    path = tmp_path / "blob.bin"
    path.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\x00")
    with pytest.raises(UnknownFormatError) as err:
        sniff_format(path)
    assert str(err.value).startswith(f"{path}: unknown format: not TDMS, LVM, Parquet or")


def test_missing_file_and_folder(tmp_path: Path) -> None:
    with pytest.raises(DataError, match=r"nope\.csv: no such file$"):
        read_recording(tmp_path / "nope.csv")
    with pytest.raises(DataError, match=r"is a folder, not a recording$"):
        read_recording(tmp_path)


def test_real_side_by_side_runs(real_data: Path) -> None:
    rec = read_recording(real_data / "csv" / "iitgn_tmd_model_with_tmd.csv")
    with_tmd, without = rec.channel("With TMD"), rec.channel("Without TMD (m/s^2)")
    assert (with_tmd.samples, without.samples) == (141, 184)
    assert (with_tmd.time_column, without.time_column) == ("Timed", "Timed.1")
    assert with_tmd.unit == without.unit == "m/s^2"
    assert with_tmd.sample_rate_hz is None  # phone-grade sensor: irregular
    assert without.time_s[-1] == pytest.approx(9.448)


def test_real_file_with_a_byte_order_mark(real_data: Path) -> None:
    rec = read_recording(real_data / "csv" / "iitgn_tmd_model_without_tmd.csv")
    acc = rec.channel("Acceleration")
    assert acc.unit is None and acc.samples == 184 and acc.time_column == "Time"
    assert "UTF-8 byte-order mark removed" in rec.notes
    # the same signal as the second run of the side-by-side file
    other = read_recording(real_data / "csv" / "iitgn_tmd_model_with_tmd.csv")
    np.testing.assert_array_equal(acc.data, other.channel("Without TMD").data)


def test_real_headerless_file(real_data: Path) -> None:
    rec = read_recording(real_data / "txt" / "unison_tower_hmd_whitenoise_wn_01.dat")
    assert [c.name for c in rec.channels] == [str(i) for i in range(1, 9)]
    assert {c.samples for c in rec.channels} == {40960}
    assert rec.channel("1").data[0] == pytest.approx(-3.359)
    assert rec.channel("8").data[0] == pytest.approx(0.867)


def test_quoted_headings_and_time_s(tmp_path: Path) -> None:
    rec = read_csv(write(tmp_path, '"time_s","Accel, x (g)"\n0,1\n0.5,2\n1.0,3\n'))
    ch = rec.channel("Accel, x (g)")
    assert ch.unit == "g" and ch.time_column == "time_s"
    assert ch.sample_rate_hz == pytest.approx(2.0)


@pytest.mark.parametrize(
    ("encoding", "note"),
    [
        ("utf-8", None),
        ("utf-8-sig", "UTF-8 byte-order mark removed"),
        ("utf-16", "UTF-16 byte-order mark: decoded as UTF-16"),
        ("cp1252", "not UTF-8: decoded as Windows-1252"),
    ],
)
@pytest.mark.parametrize("newline", ["\n", "\r\n"])
def test_a_large_file_is_parsed_from_the_file_itself(
    tmp_path: Path, encoding: str, note: str | None, newline: str
) -> None:
    from pipeline.formats.textfile import CHUNK_BYTES

    n = 3 * CHUNK_BYTES // 20  # more than twice the sampled bytes: head and tail are sampled
    t = np.arange(n) / 1000.0
    a = np.round(np.sin(t), 6)
    rows = "".join(f"{x:.3f},{y:.6f}\n" for x, y in zip(t, a, strict=True))
    # a comment and a blank line above the header; the last row gains a column (ragged: the
    # column count comes from the sampled tail); a non-UTF-8 byte only in the last line
    last = "9e9,0,7\n" if encoding != "cp1252" else "9e9,0,7,µ\n"
    text = f"# exported\n\ntime (s),acc (g),z\n{rows}{last}"
    rec = read_csv(write(tmp_path, text.replace("\n", newline), encoding=encoding))
    assert (tmp_path / "r.csv").stat().st_size > 2 * CHUNK_BYTES
    acc = rec.channel("acc")
    np.testing.assert_array_equal(acc.data, [*a, 0.0])
    np.testing.assert_array_equal(rec.time_columns["time (s)"], [*t, 9e9])
    assert rec.channel("z").data.size == n + 1 and rec.channel("z").data[-1] == 7
    assert [n for n in rec.notes if "column" not in n] == ([note] if note else [])


def decimal_comma_rows(n: int = 100) -> list[str]:
    return ["time;frame (g)"] + [f"{i / 100:.2f};{0.1 * i:.3f}".replace(".", ",") for i in range(n)]


def test_a_dotted_cell_in_a_decimal_comma_file_is_text_not_a_decimal(tmp_path: Path) -> None:
    """``1.234`` among decimal commas is a thousands separator (1234): it was read as 1.234,
    and every other cell of its column (``5,9``) as empty."""
    rows = decimal_comma_rows()
    rows[61] = "0,60;1.234"
    frame = read_csv(write(tmp_path, "\n".join(rows) + "\n")).channel("frame")
    expected = 0.1 * np.arange(100)
    expected[60] = np.nan
    np.testing.assert_allclose(np.asarray(frame.data), expected)


def test_a_text_cell_in_a_decimal_comma_column_keeps_the_other_cells(tmp_path: Path) -> None:
    """One text cell made pandas leave the column untyped, and its decimal commas were then
    read as text: the column was "left out", the file had "no numeric column"."""
    rows = decimal_comma_rows()
    rows[61] = "0,60;overload"
    rec = read_csv(write(tmp_path, "\n".join(rows) + "\n"))
    values = np.asarray(rec.channel("frame").data)
    assert np.isnan(values[60]) and np.isfinite(np.delete(values, 60)).all()
    np.testing.assert_allclose(values[59], 5.9)
    assert "frame (g): 1 cells are not numbers (read as empty)" in rec.problems


def test_true_and_false_cells_are_text_not_one_and_zero(tmp_path: Path) -> None:
    rows = ["time,frame"] + [f"{i / 100},{i % 2 == 1}" for i in range(50)]
    with pytest.raises(DataError, match=r"no numeric column with data \(column 'frame' holds text"):
        read_csv(write(tmp_path, "\n".join(rows) + "\n"))


@pytest.mark.parametrize(
    ("unit", "per_s"), [("min", 1 / 60), ("h", 1 / 3600), ("us", 1e6), ("µs", 1e6), ("ns", 1e9)]
)
def test_time_in_minutes_hours_and_microseconds_is_converted(
    tmp_path: Path, unit: str, per_s: float
) -> None:
    """A ``time [min]`` column was no time column: the ingest said the file had none."""
    t = np.arange(200) / 100
    rows = [f"time [{unit}],frame [g]"] + [f"{float(ti * per_s)!r},{ti}" for ti in t]
    frame = read_csv(write(tmp_path, "\n".join(rows) + "\n")).channel("frame")
    assert frame.time_column == f"time [{unit}]"
    np.testing.assert_allclose(np.asarray(frame.time_s), t, rtol=1e-12, atol=1e-15)
    assert frame.sample_rate_hz == pytest.approx(100.0)


def test_a_heading_unit_that_its_units_line_contradicts_is_refused(tmp_path: Path) -> None:
    """``frame (g)`` over a units line ``m/s^2``: the units line won, silently."""
    text = "time,frame (g)\ns,m/s^2\n0,1\n0.01,2\n0.02,3\n"
    with pytest.raises(DataError, match=r"its heading gives the unit 'g', the units line under"):
        read_csv(write(tmp_path, text))
    agreeing = read_csv(write(tmp_path, "time,frame (g)\ns,G\n0,1\n0.01,2\n0.02,3\n", "b.csv"))
    assert agreeing.channel("frame").unit == "G"
