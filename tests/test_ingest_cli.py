"""``aptmd ingest`` from the command line: exit codes, output and exact error lines."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from conftest import CAMPAIGN_TOML, write_campaign
from nptdms import ChannelObject, TdmsWriter
from typer.testing import CliRunner

from pipeline.cli import app
from pipeline.layout import Layout
from pipeline.store import read_raw_run

SOURCE_RUN = """
[[runs]]
id = "old"
length_m = 0.05
excitation_hz = 5.0
reference = "ref"
source = "../rec/old.csv"
units = { table = "g", frame = "g" }
"""


def invoke(root: Path, *args: str):
    return CliRunner().invoke(app, ["--root", str(root), "ingest", *args])


def project(tmp_path: Path) -> Path:
    write_campaign(tmp_path, CAMPAIGN_TOML + SOURCE_RUN)
    (tmp_path / "rec").mkdir()
    (tmp_path / "rec" / "old.csv").write_text("time,table,frame\n0,1,2\n0.5,3,4\n1.0,5,6\n")
    return tmp_path


def raw_files(root: Path) -> list[Path]:
    return (
        sorted(p for p in (root / "raw").rglob("*") if p.is_file())
        if (root / "raw").exists()
        else []
    )


def test_declared_sources_are_ingested_then_unchanged(tmp_path: Path) -> None:
    root = project(tmp_path)
    first = invoke(root, "demo")
    assert first.exit_code == 0, first.output
    assert first.stdout == (
        "old: raw/demo/old.parquet written: table, frame; 3 samples at 2 Hz (complete)\n"
    )
    again = invoke(root, "demo", "--run", "old")
    assert again.stdout == "old: raw/demo/old.parquet unchanged (already ingested from this file)\n"
    run = read_raw_run(Layout(root).raw_run("demo", "old"))
    np.testing.assert_allclose(run.channels["frame"], np.array([2, 4, 6]) * 9.80665)


def test_ad_hoc_ingest_with_options(tmp_path: Path) -> None:
    root = project(tmp_path)
    data = tmp_path / "x.dat"
    data.write_text("0.1 0.2 0.3\n0.4 0.5 0.6\n")
    result = invoke(
        root,
        "demo",
        "--run",
        "l020",
        str(data),
        "--column",
        "table=1",
        "--column",
        "frame=3",
        "--unit",
        "table=g",
        "--unit",
        "frame=m/s^2",
        "--sample-rate",
        "100",
    )
    assert result.exit_code == 0, result.output
    assert "l020: raw/demo/l020.parquet written: table, frame; 2 samples at 100 Hz" in (
        result.stdout
    )
    run = read_raw_run(Layout(root).raw_run("demo", "l020"))
    np.testing.assert_allclose(run.channels["frame"], [0.3, 0.6])
    np.testing.assert_allclose(run.time_s, [0, 0.01])
    assert run.channel_meta["table"]["source_column"] == "1"


def test_warnings_go_to_stderr(tmp_path: Path) -> None:
    root = project(tmp_path)
    data = tmp_path / "irr.csv"
    data.write_text("t,a (g)\n0,1\n0.05,2\n0.07,3\n0.15,4\n")
    result = invoke(root, "demo", "--run", "l020", str(data), "--column", "frame=a")
    assert result.exit_code == 0
    assert result.stderr.splitlines() == [
        "Warning: l020: a (g): irregular sampling (steps 0.02 to 0.08 s, mean rate 20 Hz); the "
        "real time column 't' is kept, nothing is resampled",
        "Warning: l020: channels not mapped to a column, not in this run: table",
    ]
    assert "at irregular times (complete)" in result.stdout


def test_bad_file_is_one_error_line_and_nothing_written(tmp_path: Path) -> None:
    root = project(tmp_path)
    bad = tmp_path / "bad.csv"
    bad.write_text("time,a\n0,1\n1,inf\n2,3\n")
    result = invoke(
        root, "demo", "--run", "l020", str(bad), "--column", "frame=a", "--unit", "frame=g"
    )
    assert result.exit_code == 1
    assert result.stderr == (
        f"Error: {bad}: column 'a' (channel frame): 1 NaN, infinite or empty samples (first at "
        "sample 1); fix the file or cut it before that sample\n"
    )
    assert result.stdout == "" and raw_files(root) == []


def test_empty_and_unknown_files(tmp_path: Path) -> None:
    root = project(tmp_path)
    empty = tmp_path / "empty.tdms"
    empty.write_bytes(b"")
    result = invoke(root, "demo", "--run", "l020", str(empty))
    assert (result.exit_code, result.stderr) == (1, f"Error: {empty}: the file is empty\n")
    blob = tmp_path / "blob.bin"
    blob.write_bytes(b"\x00\x01\x02\x03\xff")
    result = invoke(root, "demo", "--run", "l020", str(blob))
    assert result.exit_code == 1
    assert result.stderr.startswith(f"Error: {blob}: unknown format: not TDMS, LVM, Parquet or")
    assert len(result.stderr.splitlines()) == 1 and raw_files(root) == []


def test_existing_run_from_another_source(tmp_path: Path) -> None:
    root = project(tmp_path)
    assert invoke(root, "demo").exit_code == 0
    other = tmp_path / "other.csv"
    other.write_text("time,table,frame\n0,1,2\n1,3,4\n2,5,6\n")
    args = ("demo", "--run", "old", str(other), "--unit", "table=g", "--unit", "frame=g")
    out = Layout(root).raw_run("demo", "old")
    result = invoke(root, *args)
    assert result.exit_code == 1
    assert result.stderr == (
        f"Error: {out}: already holds run 'old' from another source (ingest "
        f"{(tmp_path / 'rec' / 'old.csv').resolve()}); {other} was not ingested. A raw run is "
        "replaced only on request: add --replace\n"
    )
    refused = invoke(root, *args, "--replace")
    assert refused.stderr == (
        f"Error: Replace the raw run {out}? -- cannot ask (no terminal); pass --yes to go ahead\n"
    )
    done = invoke(root, *args, "--replace", "--yes")
    assert done.exit_code == 0 and "written" in done.stdout
    assert read_raw_run(out).meta["source"]["file"] == str(other.resolve())


def test_run_ids_are_checked(tmp_path: Path) -> None:
    root = project(tmp_path)
    data = root / "rec" / "old.csv"
    result = invoke(root, "demo", "--run", "../up", str(data))
    assert result.exit_code == 1
    assert result.stderr == (
        "Error: run id '../up' is not a valid id: use lower-case letters, digits, '-' and '_', "
        "starting with a letter or digit (no '/', '..', spaces or dots)\n"
    )
    result = invoke(root, "demo", "--run", "l090", str(data))
    assert result.exit_code == 1
    assert "run 'l090' is not declared in this campaign; declare it in a [[runs]]" in result.stderr
    assert len(result.stderr.splitlines()) == 1
    assert raw_files(root) == []


def test_usage_errors_exit_2(tmp_path: Path) -> None:
    root = project(tmp_path)
    data = str(root / "rec" / "old.csv")
    assert invoke(root, "demo", data).exit_code == 2
    assert invoke(root, "demo", "--column", "frame=a").exit_code == 2
    assert invoke(root, "demo", "--run", "l020", data, "--column", "frame").exit_code == 2
    assert invoke(root, "demo", "--run", "l020", data, "--sample-rate", "-5").exit_code == 2


def test_tdms_with_channel_addresses(tmp_path: Path) -> None:
    root = project(tmp_path)
    src = tmp_path / "r.tdms"
    props = {"wf_increment": 0.001, "wf_start_offset": 0.0, "unit_string": "m/s^2"}
    with TdmsWriter(src) as writer:
        writer.write_segment(
            [
                ChannelObject("Accel", "ai0", np.arange(10.0), properties=props),
                ChannelObject("Accel", "ai1", -np.arange(10.0), properties=props),
            ]
        )
    result = invoke(
        root,
        "demo",
        "--run",
        "l020",
        str(src),
        "--column",
        "table=/'Accel'/'ai0'",
        "--column",
        "frame=/'Accel'/'ai1'",
    )
    assert result.exit_code == 0, result.output
    run = read_raw_run(Layout(root).raw_run("demo", "l020"))
    np.testing.assert_array_equal(run.channels["frame"], -np.arange(10.0))
    assert run.meta["sample_rate_hz"]["actual"] == 1000.0


def test_runs_before_a_failing_one_are_reported(tmp_path: Path) -> None:
    broken = SOURCE_RUN.replace('id = "old"', 'id = "gone"').replace("old.csv", "gone.csv")
    write_campaign(tmp_path, CAMPAIGN_TOML + SOURCE_RUN + broken)
    (tmp_path / "rec").mkdir()
    (tmp_path / "rec" / "old.csv").write_text("time,table,frame\n0,1,2\n0.5,3,4\n1.0,5,6\n")
    result = invoke(tmp_path, "demo")
    assert result.exit_code == 1
    assert result.stdout.startswith("old: raw/demo/old.parquet written")
    assert result.stderr == f"Error: {(tmp_path / 'rec' / 'gone.csv').resolve()}: no such file\n"
