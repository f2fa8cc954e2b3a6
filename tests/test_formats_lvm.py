"""LVM reader: variants written from the format's description, and the real recordings."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipeline.errors import DataError
from pipeline.formats import read_recording, sniff_format
from pipeline.formats.lvm import read_lvm

FILE_HEADER = """LabVIEW Measurement{s}
Writer_Version{s}2
Reader_Version{s}2
Separator{s}{sep_name}
Decimal_Separator{s}{dec}
Multi_Headings{s}No
X_Columns{s}{x}
Time_Pref{s}Absolute
Operator{s}lab
Date{s}2021/03/04
Time{s}10:11:12.5
***End_of_Header***{s}
"""


def segment_header(s: str, n: list[str], dx: list[str], units: list[str]) -> str:
    rows = [
        ["Channels", str(len([v for v in n if v]))],
        ["Samples", *n],
        ["Date", *["2021/03/04"] * len(n)],
        ["Time", *["10:11:13.25"] * len(n)],
        ["Y_Unit_Label", *units],
        ["X_Dimension", *["Time"] * len(n)],
        ["X0", *["0.0000000000000000E+0"] * len(n)],
        ["Delta_X", *dx],
        ["***End_of_Header***"],
    ]
    return "".join(s.join(r) + s + "\n" for r in rows)


def lvm_text(
    x: str = "One",
    sep: str = "\t",
    dec: str = ".",
    rows: int = 5,
    samples: str = "5",
    delta_x: str = "0.001",
    segments: int = 1,
    step_s: float = 0.001,
) -> str:
    s = sep
    text = FILE_HEADER.format(s=s, sep_name="Tab" if s == "\t" else "Comma", dec=dec, x=x)
    for k in range(segments):
        text += s + "\n"
        if x == "Multi":  # header values sit over the Y columns, blanks over the X columns
            text += segment_header(s, [samples, ""] * 2, [delta_x, ""] * 2, ["g", "", "m/s^2", ""])
        else:
            text += segment_header(s, [samples] * 2, [delta_x] * 2, ["g", "m/s^2"])
        names = {"One": ["X_Value", "a", "b"], "No": ["X_Value", "a", "b"]}
        names["Multi"] = ["X_Value", "a", "X_Value", "b"]
        text += s.join([*names[x], "Comment"]) + "\n"
        for i in range(rows):
            t, a, b = f"{i * step_s:.6f}", f"{(k * rows + i) * 0.5:.6f}", f"{-i:.6f}"
            cells = {"One": [t, a, b], "No": ["", a, b], "Multi": [t, a, t, b]}[x]
            text += s.join(c.replace(".", dec) for c in cells) + "\n"
    return text


def write(tmp_path: Path, text: str, name: str = "m.lvm") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("x", ["One", "No", "Multi"])
@pytest.mark.parametrize(("sep", "dec"), [("\t", "."), (",", "."), ("\t", ",")])
def test_x_columns_separators_and_decimal_commas(
    tmp_path: Path, x: str, sep: str, dec: str
) -> None:
    rec = read_lvm(write(tmp_path, lvm_text(x=x, sep=sep, dec=dec)))
    assert [c.name for c in rec.channels] == ["a", "b"]
    a, b = rec.channel("a"), rec.channel("b")
    np.testing.assert_allclose(a.data, [0, 0.5, 1.0, 1.5, 2.0])
    np.testing.assert_allclose(b.data, [0, -1, -2, -3, -4])
    assert (a.unit, b.unit) == ("g", "m/s^2")
    assert a.sample_rate_hz == pytest.approx(1000.0)
    if x == "No":
        assert a.time_s is None
    else:
        np.testing.assert_allclose(a.time_s, np.arange(5) * 0.001)
    assert rec.problems == []
    assert rec.properties["local_start_time"] == "2021-03-04T10:11:12.500000"
    assert rec.start_time is None  # LVM times are local, with no zone


def test_header_that_disagrees_with_the_data(tmp_path: Path) -> None:
    rec = read_lvm(write(tmp_path, lvm_text(samples="100", delta_x="0.0001", step_s=0.002)))
    a = rec.channel("a")
    assert a.sample_rate_hz == pytest.approx(500.0)  # the time column wins
    assert rec.problems[:2] == [
        "a: the header says Samples = 100 but the data holds 5 samples; the data is trusted",
        "a: the header's Delta_X gives 10000 Hz but the time column steps at 500 Hz; "
        "the time column is trusted",
    ]


def test_segments_are_joined_and_a_restarting_time_continues(tmp_path: Path) -> None:
    rec = read_lvm(write(tmp_path, lvm_text(segments=3)))
    a = rec.channel("a")
    np.testing.assert_allclose(a.data, np.arange(15) * 0.5)
    np.testing.assert_allclose(a.time_s, np.arange(15) * 0.001, atol=1e-12)
    assert "3 segments: their channels are joined end to end" in rec.notes
    assert "a: segment 2 restarts its time; appended after segment 1" in rec.problems
    assert "a: the header says Samples = 15 but the data holds 15 samples" not in " ".join(
        rec.problems
    )


def test_ragged_and_empty_columns(tmp_path: Path) -> None:
    text = lvm_text(rows=4, samples="4")
    lines = text.splitlines()
    lines[-1] = "0.003000\t1.500000\t"  # b ends one row early
    path = write(tmp_path, "\n".join(lines) + "\n")
    rec = read_lvm(path)
    assert rec.channel("a").samples == 4 and rec.channel("b").samples == 3
    assert "b: the header says Samples = 4 but the data holds 3 samples; the data is trusted" in (
        rec.problems
    )


def test_empty_channel_is_kept_and_reported(tmp_path: Path) -> None:
    text = lvm_text(rows=3, samples="3")
    lines = [
        line if not line[0].isdigit() else line.rsplit("\t", 1)[0] + "\t"
        for line in text.splitlines()
    ]
    rec = read_lvm(write(tmp_path, "\n".join(lines) + "\n"))
    assert rec.channel("b").samples == 0
    assert "b: the channel is empty" in rec.problems


def test_time_channel_without_x_column_is_adopted(tmp_path: Path) -> None:
    text = FILE_HEADER.format(s=",", sep_name="Comma", dec=".", x="No") + ",\n"
    text += segment_header(",", ["3", "3"], ["1.0", "0.5"], ["s", "g"])
    text += ",time,acc\n,0.000000,0.1\n,0.010000,0.2\n,0.020000,0.3\n"
    rec = read_lvm(write(tmp_path, text))
    assert [c.name for c in rec.channels] == ["acc"]
    acc = rec.channel("acc")
    assert acc.time_column == "time" and acc.sample_rate_hz == pytest.approx(100.0)
    assert "column 'time' holds time: it is the other channels' time column" in rec.notes
    assert any("Delta_X gives 2 Hz but the time column steps at 100 Hz" in p for p in rec.problems)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "the file is empty"),
        ("LabVIEW Measurement\t\nWriter_Version\t2\n", "LVM file header never ends"),
        (FILE_HEADER.format(s="\t", sep_name="Tab", dec=".", x="One"), "header but no data rows"),
        ("Labview measurement?\n1\t2\n", "not an LVM file"),
    ],
)
def test_bad_files_are_refused(tmp_path: Path, text: str, message: str) -> None:
    path = write(tmp_path, text)
    with pytest.raises(DataError, match=message) as err:
        read_lvm(path)
    assert str(err.value).startswith(f"{path}: ")


def test_lvm_is_sniffed_by_content(tmp_path: Path) -> None:
    assert sniff_format(write(tmp_path, lvm_text(), "export.txt")) == "lvm"


REAL = {
    "artslab_ds4_beam_NI9234_test3_ds256.lvm": (["Voltage", "Force", "Acceleration"], 3941, 200.0),
    "artslab_ds4_beam_NI9234_test3_ds32.lvm": (["Voltage", "Force", "Acceleration"], 31521, 1600.0),
    "ladisk_long_single_header_multi_ch.lvm": (["F", "m_1", "m_2"], 16384, 1 / 0.000977),
    "ladisk_multi_time_column.lvm": (["Voltage", "Acceleration"], 3, 51200.0),
    "ladisk_short_decimal_comma.lvm": (
        ["Excitation (Trigger)", "Response (Trigger)"],
        10,
        25600.0,
    ),
}


@pytest.mark.parametrize("name", sorted(REAL))
def test_real_lvm_files(real_data: Path, name: str) -> None:
    names, samples, rate = REAL[name]
    rec = read_recording(real_data / "lvm" / name)
    assert rec.format == "lvm"
    assert [c.name for c in rec.channels] == names
    assert {c.samples for c in rec.channels} == {samples}
    assert rec.channels[-1].sample_rate_hz == pytest.approx(rate, rel=1e-9)
    assert all(np.isfinite(c.data).all() for c in rec.channels)


@pytest.mark.parametrize("name", sorted(REAL))
def test_real_lvm_files_with_classic_mac_line_breaks(
    real_data: Path, tmp_path: Path, name: str
) -> None:
    """The same file with each line ending in a carriage return alone reads the same."""
    original = read_recording(real_data / "lvm" / name)
    text = (real_data / "lvm" / name).read_bytes().replace(b"\r\n", b"\n")
    path = tmp_path / name
    path.write_bytes(text.replace(b"\n", b"\r"))
    rec = read_recording(path)
    assert [c.name for c in rec.channels] == [c.name for c in original.channels]
    for got, want in zip(rec.channels, original.channels, strict=True):
        np.testing.assert_array_equal(got.data, want.data)
        assert got.unit == want.unit and got.sample_rate_hz == want.sample_rate_hz
    assert rec.problems == original.problems


def test_real_decimal_comma_values(real_data: Path) -> None:
    rec = read_recording(real_data / "lvm" / "ladisk_short_decimal_comma.lvm")
    assert rec.channel("Response (Trigger)").data[:2].tolist() == [1.204792, 1.208403]
    assert rec.channel("Excitation (Trigger)").unit == "Newtons"


def test_real_decimated_file_trusts_its_time_column(real_data: Path) -> None:
    rec = read_recording(real_data / "lvm" / "artslab_ds4_beam_NI9234_test3_ds256.lvm")
    acc = rec.channel("Acceleration")
    assert acc.unit == "g" and acc.time_s[-1] == pytest.approx(19.7)
    assert any(
        "Delta_X gives 51200 Hz but the time column steps at 200 Hz" in p for p in rec.problems
    )


@pytest.mark.parametrize("name", ["shock0_vib0.5", "shock1_vib0.0", "shock1_vib0.5"])
def test_real_shaker_files_with_a_time_channel(real_data: Path, name: str) -> None:
    rec = read_recording(real_data / "lvm" / f"artslab_ds7_shaker_amp8_{name}.lvm")
    assert list(rec.time_columns) == ["time"]
    base = rec.channel("accelerometer_base")
    assert base.samples == 12375 and base.time_column == "time"
    assert rec.time_columns["time"].size == 12376
    assert base.sample_rate_hz == pytest.approx(1 / 0.000605, rel=1e-3)
    assert rec.channel("excitation_vibration").samples == 13216  # ragged columns


def test_real_file_with_empty_channels(real_data: Path) -> None:
    rec = read_recording(real_data / "lvm" / "ladisk_with_empty_fields.lvm")
    assert [c.samples for c in rec.channels] == [7, 7, 0, 0, 0, 0, 7]
    assert rec.channel("Dev0/Ai0").unit is None
    assert "Untitled 3: the channel is empty" in rec.problems


@pytest.mark.parametrize("newline", ["\n", "\r\n", "\r"])
def test_a_large_file_is_read_as_it_goes(tmp_path: Path, newline: str) -> None:
    """Data rows parsed from the file (more than the sampled first and last megabyte), a row
    in the middle wider than those, a line of separators only, and many segments, with the
    line breaks of Linux, of Windows (LabVIEW's) and of classic Mac OS."""
    from pipeline.formats.textfile import CHUNK_BYTES

    rows = 3 * CHUNK_BYTES // 24
    text = lvm_text(rows=rows, samples=str(rows))
    lines = text.splitlines(keepends=True)
    middle = len(lines) - rows // 2
    lines[middle] = lines[middle].rstrip("\n") + "\tnote\tx\n"  # two (text) fields more
    lines.insert(middle + 1, "\t\t\t\n")
    header = FILE_HEADER.format(s="\t", sep_name="Tab", dec=".", x="One")
    text = "".join(lines) + lvm_text(segments=300)[len(header) :]
    path = tmp_path / "m.lvm"
    path.write_bytes(text.replace("\n", newline).encode())
    rec = read_lvm(path)
    a = rec.channel("a")
    assert a.samples == rows + 300 * 5
    np.testing.assert_allclose(a.data[:rows], np.arange(rows) * 0.5)
    np.testing.assert_allclose(a.data[rows:], np.arange(300 * 5) * 0.5)
    assert a.time_s is not None and np.all(np.diff(a.time_s) > 0)  # restarts continued
    np.testing.assert_allclose(
        rec.channel("b").data[rows - 3 : rows + 2], [-rows + 3, -rows + 2, -rows + 1, 0, -1]
    )


def test_two_lvm_files_joined_into_one_are_refused_at_the_second_header(tmp_path: Path) -> None:
    """``cat a.lvm b.lvm``: the second file header sat among the first file's rows and the read
    failed with "some mapped columns have a time column and some do not"."""
    one = lvm_text(rows=40, samples="40")
    path = write(tmp_path, one + lvm_text(rows=40, samples="40"))
    second = len(one.splitlines()) + 1
    with pytest.raises(DataError) as info:
        read_lvm(path)
    message = str(info.value)
    assert message.startswith(f"{path}: line {second} starts a second LVM file header")
    assert "split the file at that line" in message
    assert read_lvm(write(tmp_path, one, "one.lvm")).channels[0].data.size == 40


def two_segments(x: str, second: dict[str, list[str]], names2: str = "X_Value\ta\tb") -> str:
    """Two segments of 5 rows; the second segment's header takes ``second``'s values."""
    s = "\t"
    text = FILE_HEADER.format(s=s, sep_name="Tab", dec=".", x=x)
    for k in range(2):
        header = {"dx": ["0.001"] * 2, "units": ["g", "m/s^2"], **(second if k else {})}
        text += s + "\n" + segment_header(s, ["5"] * 2, header["dx"], header["units"])
        text += (names2 if k else "X_Value\ta\tb") + "\tComment\n"
        for i in range(5):
            t = "" if x == "No" else f"{(5 * k + i) * 0.001:.6f}"
            text += f"{t}\t{k + i * 0.1:.6f}\t{-i:.6f}\n"
    return text


@pytest.mark.parametrize(
    ("x", "second", "names2", "said"),
    [
        ("One", {"units": ["m/s^2", "m/s^2"]}, "X_Value\ta\tb", "the Y_Unit_Label 'm/s^2'"),
        ("No", {"dx": ["0.002"] * 2}, "X_Value\ta\tb", "the Delta_X '0.002'"),
        ("One", {}, "X_Value\tb\ta", "the name 'b', the segment at line 14 'a'"),
    ],
)
def test_segments_that_are_not_one_channel_are_not_joined(
    tmp_path: Path, x: str, second: dict[str, list[str]], names2: str, said: str
) -> None:
    """The first segment's unit, rate and column order were used for every segment: the
    second's samples in m/s^2 were multiplied by g, its samples at 500 Hz were given 1000 Hz,
    its channel 'b' was joined to 'a'."""
    path = write(tmp_path, two_segments(x, second, names2))
    with pytest.raises(DataError) as err:
        read_lvm(path)
    assert f"{path}: the segment at line 30 gives column 1 {said}" in str(err.value)
    assert "split the file at line 30 and ingest each part into a run of its own" in str(err.value)


def test_segments_that_agree_are_joined(tmp_path: Path) -> None:
    rec = read_lvm(write(tmp_path, two_segments("No", {"dx": ["1.0E-3"] * 2})))
    np.testing.assert_allclose(
        rec.channel("a").data, [0, 0.1, 0.2, 0.3, 0.4, 1, 1.1, 1.2, 1.3, 1.4]
    )
    assert rec.channel("a").sample_rate_hz == pytest.approx(1000.0)


def test_x_columns_no_with_numbers_in_the_first_field_is_refused(tmp_path: Path) -> None:
    """Without the empty first field LabVIEW writes, column 'a' was dropped and 'b' took the
    header's first unit ('g' for a value in m/s^2)."""
    text = lvm_text(x="No").replace("\n\t", "\n").replace("X_Value\t", "")
    path = write(tmp_path, text)
    with pytest.raises(DataError, match="X_Columns = No, but the first field of the data rows"):
        read_lvm(path)


def test_a_header_that_does_not_match_the_rows_says_how_they_were_read(tmp_path: Path) -> None:
    path = write(tmp_path, lvm_text().replace("Separator\tTab", "Separator\tComma"))
    with pytest.raises(DataError, match="read with the separator Comma and the decimal mark"):
        read_lvm(path)
