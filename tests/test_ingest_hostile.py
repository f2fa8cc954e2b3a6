"""Hostile and clumsy recordings: overflowing values, extra fields, cut files, files that are
not files. Each gets one error line naming the file (or a partial run), never a shifted value."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import CAMPAIGN_TOML, write_campaign
from test_formats_lvm import lvm_text
from typer.testing import CliRunner

from pipeline.cli import app
from pipeline.layout import Layout
from pipeline.store import read_raw_run

RUN = """
[[runs]]
id = "old"
length_m = 0.05
excitation_hz = 5.0
reference = "ref"
units = { table = "g", frame = "g" }
"""


def project(tmp_path: Path) -> Path:
    write_campaign(tmp_path, CAMPAIGN_TOML + RUN)
    (tmp_path / "rec").mkdir()
    return tmp_path


def csv_rows(n: int = 1000) -> list[str]:
    return ["time_s,table,frame"] + [
        f"{i / 100},{math.sin(i / 10):.6f},{math.cos(i / 10):.6f}" for i in range(n)
    ]


def ingest(root: Path, file: Path, *args: str):
    return CliRunner().invoke(
        app, ["--root", str(root), "ingest", "demo", "--run", "old", str(file), *args]
    )


def one_error(result) -> str:
    assert result.exit_code == 1, result.output
    assert "Traceback" not in result.output
    (line,) = result.stderr.strip().splitlines()
    assert line.startswith("Error: ")
    return line


def no_raw(root: Path) -> bool:
    folder = root / "raw"
    return not folder.exists() or not any(p.is_file() for p in folder.rglob("*"))


def test_a_value_that_overflows_in_si_units_is_refused(tmp_path: Path) -> None:
    root = project(tmp_path)
    rows = csv_rows(300)
    rows[151] = "1.5,1e308,0.5"
    (root / "rec" / "big.csv").write_text("\n".join(rows) + "\n")
    line = one_error(ingest(root, root / "rec" / "big.csv"))
    assert "big.csv: column 'table' (channel table): run 'old', sample 150 (1e+308 in the" in line
    assert "not finite once converted to SI units" in line
    assert no_raw(root)


def test_a_csv_row_with_an_extra_field_is_refused_naming_its_line(tmp_path: Path) -> None:
    root = project(tmp_path)
    rows = csv_rows()
    rows[501] = "5.0,0.0,99,-0.958851"
    (root / "rec" / "extra.csv").write_text("\n".join(rows) + "\n")
    line = one_error(ingest(root, root / "rec" / "extra.csv"))
    assert "extra.csv: line 502 has more fields than the 3 columns of the header" in line
    assert "'5.0,0.0,99,-0.958851'" in line
    assert no_raw(root)


def test_an_lvm_row_with_a_decimal_comma_is_refused_naming_its_line(tmp_path: Path) -> None:
    root = project(tmp_path)
    text = lvm_text(sep=",", rows=40)
    lines = text.splitlines(keepends=True)
    at = len(lines) - 20
    cells = lines[at].rstrip("\n").split(",")
    cells[1] = cells[1].replace(".", ",")  # "0.5" written as "0,5"
    lines[at] = ",".join(cells) + "\n"
    (root / "rec" / "comma.lvm").write_text("".join(lines))
    line = one_error(ingest(root, root / "rec" / "comma.lvm", "--column", "table=a",
                            "--column", "frame=b"))  # fmt: skip
    assert f"comma.lvm: line {at + 1} has more fields than the 3 columns" in line
    assert no_raw(root)


def test_a_csv_cut_in_its_last_number_is_partial_without_that_row(tmp_path: Path) -> None:
    root = project(tmp_path)
    text = "\n".join(csv_rows()) + "\n"
    (root / "rec" / "cut.csv").write_text(text[: text.rindex(",") + 5])  # "-0.95" of "-0.95..."
    result = ingest(root, root / "rec" / "cut.csv")
    assert result.exit_code == 0, result.output
    assert "(partial)" in result.stdout
    raw = read_raw_run(Layout(root).raw_run("demo", "old"))
    assert raw.meta["status"] == "partial" and raw.time_s.size == 999
    assert any("ends inside its last line" in w for w in raw.meta["warnings"])


def test_a_csv_without_a_final_line_break_but_whole_is_complete(tmp_path: Path) -> None:
    root = project(tmp_path)
    (root / "rec" / "whole.csv").write_text("\n".join(csv_rows()))
    result = ingest(root, root / "rec" / "whole.csv")
    assert result.exit_code == 0 and "(complete)" in result.stdout
    assert read_raw_run(Layout(root).raw_run("demo", "old")).time_s.size == 1000


def test_an_lvm_cut_mid_file_is_partial(tmp_path: Path) -> None:
    root = project(tmp_path)
    text = lvm_text(rows=400, samples="400")
    (root / "rec" / "cut.lvm").write_text(text[: len(text) * 2 // 3])
    result = ingest(root, root / "rec" / "cut.lvm", "--column", "table=a", "--column", "frame=b")
    assert result.exit_code == 0, result.output
    raw = read_raw_run(Layout(root).raw_run("demo", "old"))
    assert raw.meta["status"] == "partial"
    assert any("Samples = 400" in w and "cut short" in w for w in raw.meta["warnings"])


@pytest.mark.parametrize("kind", ["fifo", "device"])
def test_a_source_that_is_not_a_regular_file_is_refused_at_once(tmp_path: Path, kind: str) -> None:
    root = project(tmp_path)
    if kind == "fifo":
        source = root / "rec" / "pipe.csv"
        os.mkfifo(source)
    else:
        source = Path("/dev/zero")
    started = time.monotonic()
    line = one_error(ingest(root, source))
    assert time.monotonic() - started < 10
    what = "a FIFO (named pipe)" if kind == "fifo" else "a character device"
    assert line == (
        f"Error: {source}: is {what}, not a recording file; aptmd reads recordings from "
        "regular files: save the data to a file first"
    )
    inspect = CliRunner().invoke(app, ["inspect", str(source)])
    assert inspect.exit_code == 1 and what in inspect.stderr


def test_a_huge_sparse_file_is_judged_at_once_and_nothing_keeps_the_process(
    tmp_path: Path,
) -> None:
    """20 GB of holes: refused in seconds, by a process that exits (no hashing thread left
    reading the file)."""
    root = project(tmp_path)
    sparse = root / "rec" / "sparse.csv"
    with open(sparse, "wb") as fh:
        fh.truncate(20 * 1024**3)
    child = "from pipeline.cli import app; app(prog_name='aptmd')"
    command = [sys.executable, "-c", child, "--root", str(root), "ingest", "demo", "--run", "old"]
    started = time.monotonic()
    done = subprocess.run([*command, str(sparse)], capture_output=True, text=True, timeout=60)
    assert time.monotonic() - started < 30
    assert done.returncode == 1
    assert done.stderr.strip() == (
        f"Error: {sparse}: the file holds only zero bytes (preallocated or never written); it "
        "holds no recording"
    )
    np.testing.assert_equal(no_raw(root), True)


def test_an_activation_after_the_end_of_an_ingested_run_measures_no_settling(
    tmp_path: Path,
) -> None:
    """The campaign says the damper was released at 50 s; the recording lasts 10 s."""
    import json

    import pipeline.cli.process  # noqa: F401  (registers the command)

    text = CAMPAIGN_TOML + RUN.replace(
        'reference = "ref"', 'reference = "ref"\nactivation_s = 50.0'
    )
    write_campaign(tmp_path, text.replace("units =", 'source = "../rec/old.csv"\nunits ='))
    (tmp_path / "rec").mkdir()
    (tmp_path / "rec" / "old.csv").write_text("\n".join(csv_rows(1000)) + "\n")
    assert ingest(tmp_path, tmp_path / "rec" / "old.csv").exit_code == 0
    result = CliRunner().invoke(app, ["--root", str(tmp_path), "process", "demo", "--json"])
    assert result.exit_code == 0, result.output
    rows = [r for r in json.loads(result.stdout) if r["run"] == "old"]
    assert rows and all(r["settling_time_s"] is None for r in rows)
    assert "activation_s = 50 s is at or after the run's end (9.99 s)" in result.stderr


@pytest.mark.parametrize("level", ["0.0", "0.3"])
def test_a_dead_sensor_is_processed_and_said(tmp_path: Path, level: str) -> None:
    """A frame channel that holds one value (a dead or disconnected accelerometer) made the
    process stage fail with a ZeroDivisionError traceback (the phase's uncertainty)."""
    import pandas as pd

    root = project(tmp_path)
    rows = ["time_s,table,frame"] + [
        f"{i / 1000},{math.sin(2 * math.pi * 5 * i / 1000):.6f},{level}" for i in range(8000)
    ]
    (root / "rec" / "dead.csv").write_text("\n".join(rows) + "\n")
    assert ingest(root, root / "rec" / "dead.csv").exit_code == 0
    result = CliRunner().invoke(app, ["--root", str(root), "process", "demo"])
    assert result.exit_code == 0, result.output
    assert "old: frame: constant: every sample holds the same value" in result.stderr
    assert "clipped" not in result.stderr
    metrics = pd.read_parquet(Layout(root).metrics("demo")).set_index(["run", "channel"])
    row = metrics.loc[("old", "frame")]
    assert row["transmissibility"] == 0.0 and np.isnan(row["transmissibility_phase_deg"])


def write_tdms(path: Path, values: np.ndarray, **props: object) -> Path:
    from nptdms import ChannelObject, GroupObject, RootObject, TdmsWriter

    props = {"unit_string": "g", "wf_increment": 0.001, **props}
    with TdmsWriter(path) as writer:
        channel = ChannelObject("g", "frame", values, properties=props)
        writer.write_segment([RootObject({}), GroupObject("g"), channel])
    return path


def tdms_project(tmp_path: Path) -> Path:
    write_campaign(
        tmp_path,
        '[campaign]\nid = "demo"\n\n[[runs]]\nid = "old"\nsource = "../rec.tdms"\n'
        'columns = { frame = "frame" }\n',
    )
    return tmp_path


def ingest_source(root: Path):
    return CliRunner().invoke(app, ["--root", str(root), "ingest", "demo"])


@pytest.mark.parametrize(
    ("increment", "said"), [(1e-12, "1e+12 Hz"), (1e6, "1e-06 Hz"), (1e-320, "inf Hz")]
)
def test_a_tdms_rate_no_recording_has_is_refused(
    tmp_path: Path, increment: float, said: str
) -> None:
    """wf_increment = 1e-12 s was ingested as a run of 2 ns at 1e12 Hz, 1e6 s as one of 63
    years; 1e-320 s failed on the raw file's time column, naming no source."""
    root = tdms_project(tmp_path)
    write_tdms(root / "rec.tdms", np.zeros(100), wf_increment=increment)
    line = one_error(ingest_source(root))
    assert f"rec.tdms: the rate the file declares for \"/'g'/'frame'\" is {said}" in line
    assert "give the real rate with --sample-rate HZ" in line
    assert no_raw(root)


def test_a_time_column_in_the_wrong_unit_is_refused(tmp_path: Path) -> None:
    root = project(tmp_path)
    rows = ["time_s,table,frame"] + [f"{i * 1e-12:.3e},0.1,0.2" for i in range(50)]
    (root / "rec" / "ps.csv").write_text("\n".join(rows) + "\n")
    line = one_error(ingest(root, root / "rec" / "ps.csv"))
    assert "the mean rate of time column 'time_s' (50 samples over 4.9e-11 s) is 1e+12 Hz" in line
    assert no_raw(root)


def test_a_complex_tdms_channel_is_left_out_not_cut_to_its_real_part(tmp_path: Path) -> None:
    """np.asarray(complex, float64) keeps the real part with a warning: it was ingested."""
    root = tdms_project(tmp_path)
    write_tdms(root / "rec.tdms", np.arange(100) * (1 + 1j))
    line = one_error(ingest_source(root))
    assert "holds no numeric channel (/'g'/'frame': holds complex values" in line
    assert no_raw(root)


@pytest.mark.parametrize("offset", [math.nan, math.inf, 1e300])
def test_a_start_offset_that_is_no_time_loses_the_start_not_the_run(
    tmp_path: Path, offset: float
) -> None:
    """It failed the ingest as "channel cannot be read (ValueError('cannot convert float NaN
    to integer'))", though every sample was fine."""
    root = tdms_project(tmp_path)
    values = np.sin(np.arange(500) / 10)
    start = np.datetime64("2026-01-01T00:00:00")
    write_tdms(root / "rec.tdms", values, wf_start_time=start, wf_start_offset=offset)
    result = ingest_source(root)
    assert result.exit_code == 0, result.output
    assert f"wf_start_offset = {offset:g} s is not a time offset; the start time" in result.stderr
    run = read_raw_run(Layout(root).raw_run("demo", "old"))
    assert run.meta["start_time"] is None
    np.testing.assert_array_equal(run.channels["frame"], values * 9.80665)


def test_a_heading_repeated_inside_the_data_names_its_sample(tmp_path: Path) -> None:
    root = project(tmp_path)
    rows = csv_rows(300)
    rows.insert(201, rows[0])  # a second export appended, its heading too
    (root / "rec" / "twice.csv").write_text("\n".join(rows) + "\n")
    line = one_error(ingest(root, root / "rec" / "twice.csv"))
    assert "time column 'time_s' has 1 empty, non-numeric or non-finite cells (first at" in line
    assert "sample 200; a heading or a comment repeated inside the data is such a row)" in line
    assert no_raw(root)


@pytest.mark.parametrize("where", ["campaign", "command line"])
def test_two_channels_mapped_to_one_column_are_refused(tmp_path: Path, where: str) -> None:
    """Both were ingested from the column: a frame that moves with the table."""
    root = project(tmp_path)
    (root / "rec" / "one.csv").write_text("\n".join(csv_rows(300)) + "\n")
    args = ["--column", "table=frame", "--column", "frame=frame"]
    if where == "campaign":
        text = (root / "campaigns" / "demo.toml").read_text()
        text = text.replace(
            'units = { table = "g", frame = "g" }',
            'units = { table = "g", frame = "g" }\ncolumns = { table = "frame", frame = "frame" }',
        )
        (root / "campaigns" / "demo.toml").write_text(text)
        args = []
    line = one_error(ingest(root, root / "rec" / "one.csv", *args))
    assert "one.csv: channels table and frame of run 'old' both map column 'frame'" in line
    assert no_raw(root)


def test_a_tdms_scaling_npTDMS_cannot_apply_is_refused_not_ingested_raw(tmp_path: Path) -> None:
    """npTDMS logs "Unsupported scale type" and hands out the raw values: they were ingested
    as if they were in the file's unit."""
    root = tdms_project(tmp_path)
    scale = {"NI_Number_Of_Scales": np.int32(1), "NI_Scale[0]_Scale_Type": "Bogus"}
    write_tdms(root / "rec.tdms", np.arange(100.0), **scale)
    line = one_error(ingest_source(root))
    assert "/'g'/'frame': its scaling (Bogus) is not one npTDMS applies, so its values" in line
    assert no_raw(root)


def test_a_linear_tdms_scaling_is_applied(tmp_path: Path) -> None:
    root = tdms_project(tmp_path)
    scale = {
        "NI_Number_Of_Scales": np.int32(1),
        "NI_Scale[0]_Scale_Type": "Linear",
        "NI_Scale[0]_Linear_Slope": 2.0,
        "NI_Scale[0]_Linear_Y_Intercept": 1.0,
        "NI_Scale[0]_Linear_Input_Source": np.uint32(0xFFFFFFFF),
    }
    write_tdms(root / "rec.tdms", np.arange(100.0), **scale)
    assert ingest_source(root).exit_code == 0
    run = read_raw_run(Layout(root).raw_run("demo", "old"))
    np.testing.assert_allclose(run.channels["frame"], (2 * np.arange(100.0) + 1) * 9.80665)
