"""``aptmd inspect``: summaries of every format, JSON output, clean refusals."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import REAL_DATA
from nptdms import ChannelObject, TdmsWriter
from typer.testing import CliRunner

from pipeline.cli import app
from pipeline.stages.inspect import inspect_file


def invoke(*args: str):
    return CliRunner().invoke(app, ["inspect", *args])


def write_tdms(path: Path) -> Path:
    props = {"wf_increment": 0.01, "wf_start_offset": 0.0, "unit_string": "g"}
    props["wf_start_time"] = np.datetime64("2024-01-01T00:00:00")
    with TdmsWriter(path) as writer:
        writer.write_segment(
            [
                ChannelObject("Accel", "ai0", np.linspace(-1, 1, 101), properties=props),
                ChannelObject("Accel", "ai1", np.zeros(101), properties=props),
            ]
        )
    return path


def test_summary_of_a_tdms_file(tmp_path: Path) -> None:
    summary = inspect_file(write_tdms(tmp_path / "a.tdms"))
    assert summary["format"] == "tdms" and summary["partial"] is False
    assert summary["start_time"] == "2024-01-01T00:00:00.000000Z"
    ai0 = summary["channels"][0]
    assert ai0 == {
        "name": "/'Accel'/'ai0'",
        "group": "Accel",
        "unit": "g",
        "si_unit": "m/s^2",
        "samples": 101,
        "sample_rate_hz": pytest.approx(100.0),
        "time_column": None,
        "start_s": 0.0,
        "end_s": pytest.approx(1.0),
        "start_time": "2024-01-01T00:00:00.000000Z",
        "min": -1.0,
        "max": 1.0,
    }


def test_json_output_is_the_summary(tmp_path: Path) -> None:
    path = write_tdms(tmp_path / "a.tdms")
    result = invoke(str(path), "--json")
    assert result.exit_code == 0
    doc = json.loads(result.stdout)
    assert doc["file"] == str(path) and len(doc["channels"]) == 2
    assert doc["sha256"] == inspect_file(path)["sha256"]


def test_readable_output_lists_channels_problems_and_notes(tmp_path: Path) -> None:
    path = tmp_path / "r.csv"
    path.write_text("Time,a (g),Time,b\n0,1,0,2\n0.05,2,0.1,3\n0.07,3,0.2,4\n0.15,4,0.3,5\n")
    result = invoke(str(path))
    assert result.exit_code == 0
    out = result.stdout
    assert out.startswith(f"{path}: csv, {path.stat().st_size:,} bytes\n")
    assert "time column 'Time': 4 samples, 0 .. 0.15 s" in out
    assert "time column 'Time.1': 4 samples, 0 .. 0.3 s" in out
    rows = {line.split()[0]: line.split()[1:] for line in out.splitlines() if line[:1] == " "}
    assert rows["a"] == ["(g)", "g", "4", "-", "0..0.15", "1", "4"]
    assert rows["b"] == ["?", "4", "10", "0..0.3", "2", "5"]
    assert "problems:\n  - a (g): irregular sampling" in out
    assert "notes:\n  - duplicated column name 'Time'" in out


def test_inspect_a_raw_run(tmp_path: Path) -> None:
    from conftest import write_campaign

    from pipeline.config import load_campaign
    from pipeline.layout import Layout
    from pipeline.stages.ingest import ingest_file

    campaign = load_campaign(write_campaign(tmp_path))
    ingested = ingest_file(
        campaign,
        Layout(tmp_path),
        "l020",
        write_tdms(tmp_path / "a.tdms"),
        columns={"table": "ai0", "frame": "ai1"},
    )
    summary = inspect_file(ingested.path)
    assert summary["format"] == "parquet"
    assert [c["name"] for c in summary["channels"]] == ["table", "frame"]
    assert summary["channels"][0]["unit"] == "m/s^2"
    assert summary["channels"][0]["max"] == pytest.approx(9.80665)
    assert summary["properties"]["aptmd"]["source"]["format"] == "tdms"


@pytest.mark.parametrize(
    ("content", "message"),
    [(b"", "the file is empty"), (b"\x00\x01\x02\xfe", "unknown format: not TDMS, LVM, Parquet")],
)
def test_bad_files_give_one_error_line(tmp_path: Path, content: bytes, message: str) -> None:
    path = tmp_path / "x.bin"
    path.write_bytes(content)
    result = invoke(str(path))
    assert result.exit_code == 1
    assert result.stderr.startswith(f"Error: {path}: {message}")
    assert len(result.stderr.splitlines()) == 1 and result.stdout == ""


def test_missing_file(tmp_path: Path) -> None:
    result = invoke(str(tmp_path / "nope.lvm"))
    assert (result.exit_code, result.stderr) == (
        1,
        f"Error: {tmp_path / 'nope.lvm'}: no such file\n",
    )


REAL = sorted(
    p.relative_to(p.parents[1]).as_posix()
    for p in REAL_DATA.glob("*/*")
    if p.suffix != ".md" and "NEGATIVE" not in p.name
)


@pytest.mark.parametrize("name", REAL)
def test_every_real_recording_inspects(real_data: Path, name: str) -> None:
    result = invoke(str(real_data / name), "--json")
    assert result.exit_code == 0, result.output
    doc = json.loads(result.stdout)
    assert doc["channels"] and all(c["samples"] >= 0 for c in doc["channels"])
    assert invoke(str(real_data / name)).exit_code == 0


def test_real_tdms_groups_are_listed(real_data: Path) -> None:
    result = invoke(str(real_data / "tdms" / "owi_scb_acc_250Hz_plus_ambient_20220604.tdms"))
    assert "groups: 'acceleration' (8 channels), 'ambient' (16 channels)\n" in result.stdout
    assert "/'ambient'/'pressure'" in result.stdout


def test_real_corrupt_recording_is_refused(real_data: Path) -> None:
    path = real_data / "tdms" / "owi_faulty_tdms_01_NEGATIVE.tdms"
    result = invoke(str(path))
    assert result.exit_code == 1
    assert result.stderr == (
        f"Error: {path}: corrupt TDMS file, cannot be read (Segment does not start with "
        "b'TDSm', but with b'\\x00\\x00\\x00\\x00')\n"
    )


SHAKER = "lvm/artslab_ds7_shaker_amp8_shock1_vib0.0.lvm"


def test_real_lvm_channels_longer_than_their_time_and_in_seconds_are_problems(
    real_data: Path,
) -> None:
    """The shaker LVM's excitation channels hold 13,216 samples beside a time column of 12,376,
    and every channel's header unit is 's': both are what an ingest would meet."""
    problems = inspect_file(real_data / SHAKER)["problems"]
    assert (
        "excitation_vibration, excitation_shock: 13,216 samples but the time column 'time' "
        "holds 12,376: an ingest keeps the first 12,376"
    ) in problems
    timed = [p for p in problems if "unit 's' is a time unit" in p]
    assert len(timed) == 1 and timed[0].startswith("excitation_vibration, excitation_shock, ")
    assert 'units = { frame = "g" }' in timed[0]


def test_a_raw_run_of_a_foreign_file_shows_its_local_start(real_data: Path, tmp_path: Path) -> None:
    from conftest import write_campaign

    from pipeline.config import load_campaign
    from pipeline.layout import Layout
    from pipeline.stages.ingest import ingest_file

    campaign = load_campaign(write_campaign(tmp_path))
    src = real_data / SHAKER
    out = ingest_file(
        campaign, Layout(tmp_path), "l020", src, {"frame": "accelerometer_board"}, {"frame": "g"}
    ).path
    summary = inspect_file(out)
    assert summary["start_time"] is None  # the LVM's clock has no zone: no UTC instant
    assert summary["local_start_time"] == "2026-07-30T11:47:50.819699"
    assert "start: 2026-07-30T11:47:50.819699 (local time, no zone)" in invoke(str(out)).stdout
    assert not any("time unit" in p for p in summary["problems"])  # stored in m/s^2
