"""Ingest stage: recordings into the raw store, with SI values, metadata and provenance."""

from __future__ import annotations

import hashlib
import itertools
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from conftest import CAMPAIGN_TOML, write_campaign
from nptdms import ChannelObject, TdmsWriter

from pipeline.config import load_campaign
from pipeline.errors import ConfigError, DataError, RunExistsError
from pipeline.layout import Layout
from pipeline.stages.ingest import ingest_campaign, ingest_file
from pipeline.store import read_raw_run
from pipeline.units import STANDARD_GRAVITY_M_S2 as G0

RATE_HZ = 1000.0
N = 2000


def signals() -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(N) / RATE_HZ
    return 0.04 * np.sin(2 * np.pi * 5 * t), 0.1 * np.sin(2 * np.pi * 5 * t + 0.3)


def write_tdms(path: Path, unit: str = "g", *, table: np.ndarray | None = None) -> Path:
    a, b = signals()
    props = {"wf_increment": 1 / RATE_HZ, "wf_start_offset": 0.0, "unit_string": unit}
    props["wf_start_time"] = np.datetime64("2025-01-02T03:04:05.000000")
    with TdmsWriter(path) as writer:
        writer.write_segment(
            [
                ChannelObject("Accel", "ai0", a if table is None else table, properties=props),
                ChannelObject("Accel", "ai1", b, properties=props),
            ]
        )
    return path


def campaign_with(root: Path, extra: str = "") -> object:
    return load_campaign(write_campaign(root, CAMPAIGN_TOML + extra))


SOURCE_RUN = """
[[runs]]
id = "old"
length_m = 0.05
excitation_hz = 5.0
reference = "ref"
source = "../rec/old.tdms"
columns = { table = "/'Accel'/'ai0'", frame = "ai1" }
"""


@pytest.fixture
def setup(tmp_path: Path) -> tuple[object, Layout, Path]:
    (tmp_path / "rec").mkdir()
    src = write_tdms(tmp_path / "rec" / "old.tdms")
    return campaign_with(tmp_path, SOURCE_RUN), Layout(tmp_path), src


def test_campaign_ingest_writes_si_values_and_provenance(setup: tuple) -> None:
    campaign, layout, src = setup
    (result,) = ingest_campaign(campaign, layout)
    assert result.action == "written" and result.path == layout.raw_run("demo", "old")
    run = read_raw_run(result.path)
    a, b = signals()
    np.testing.assert_allclose(run.channels["table"], a * G0, rtol=1e-15)
    np.testing.assert_allclose(run.channels["frame"], b * G0, rtol=1e-15)
    np.testing.assert_allclose(run.time_s, np.arange(N) / RATE_HZ)
    assert run.meta["status"] == "complete"
    assert run.meta["sample_rate_hz"] == {"requested": 1000.0, "actual": 1000.0}
    assert run.meta["start_time"] == "2025-01-02T03:04:05.000000Z"
    source = run.meta["source"]
    assert source["kind"] == "ingest" and source["format"] == "tdms"
    assert source["sha256"] == hashlib.sha256(src.read_bytes()).hexdigest()
    assert source["file"] == str(src.resolve())
    assert source["columns"] == {"table": "/'Accel'/'ai0'", "frame": "/'Accel'/'ai1'"}
    assert run.meta["campaign_sha256"] == campaign.sha256
    assert run.meta["settings"]["length_m"] == 0.05
    assert run.channel_meta["frame"] == {
        "unit": "m/s^2",
        "role": "frame",
        "source_column": "/'Accel'/'ai1'",
        "source_unit": "g",
    }


def test_plain_pandas_reads_the_raw_file(setup: tuple) -> None:
    campaign, layout, _ = setup
    (result,) = ingest_campaign(campaign, layout)
    df = pd.read_parquet(result.path)
    assert list(df.columns) == ["time_s", "table", "frame"]
    assert df["frame"].dtype == np.float64
    schema = pq.read_schema(result.path)
    assert schema.field("table").metadata[b"unit"] == b"m/s^2"
    assert schema.field("table").metadata[b"source_unit"] == b"g"


def test_same_source_again_is_a_no_op_and_another_is_refused(setup: tuple) -> None:
    campaign, layout, src = setup
    (first,) = ingest_campaign(campaign, layout)
    before = first.path.read_bytes()
    (again,) = ingest_campaign(campaign, layout)
    assert again.action == "unchanged" and again.samples == N
    write_tdms(src, table=np.zeros(N))  # the recording changed
    with pytest.raises(RunExistsError, match=r"old\.parquet: already holds run 'old' from another"):
        ingest_campaign(campaign, layout)
    assert first.path.read_bytes() == before
    (replaced,) = ingest_campaign(campaign, layout, replace=True)
    assert replaced.action == "written"
    assert not read_raw_run(replaced.path).channels["table"].any()


def test_run_without_source_and_campaign_without_sources(setup: tuple, tmp_path: Path) -> None:
    campaign, layout, _ = setup
    with pytest.raises(ConfigError, match=r"run 'l020' declares no source; add source = "):
        ingest_campaign(campaign, layout, ["l020"])
    plain = campaign_with(tmp_path / "other")
    with pytest.raises(ConfigError, match="no run declares a source file to ingest"):
        ingest_campaign(plain, Layout(tmp_path / "other"))


def test_ad_hoc_ingest_overrides_units_and_maps_by_name(tmp_path: Path) -> None:
    campaign = campaign_with(tmp_path)
    path = tmp_path / "r.csv"
    path.write_text("time,frame,table\n0,1,2\n0.01,3,4\n0.02,5,6\n")
    units = {"table": "mm/s^2", "frame": "g"}
    result = ingest_file(campaign, Layout(tmp_path), "l020", path, units=units)
    run = read_raw_run(result.path)
    np.testing.assert_allclose(run.channels["table"], [2e-3, 4e-3, 6e-3])
    np.testing.assert_allclose(run.channels["frame"], np.array([1, 3, 5]) * G0)
    assert run.meta["sample_rate_hz"]["actual"] == pytest.approx(100.0)
    assert run.meta["source"]["time_column"] == "time"


def test_mapping_by_order_is_said(tmp_path: Path) -> None:
    campaign = campaign_with(tmp_path)
    path = tmp_path / "r.dat"
    path.write_text("1 2\n3 4\n5 6\n")
    result = ingest_file(
        campaign,
        Layout(tmp_path),
        "l020",
        path,
        units={"table": "g", "frame": "g"},
        sample_rate_hz=50.0,
    )
    assert "channels mapped to columns by order: table <- '1', frame <- '2'" in result.warnings
    run = read_raw_run(result.path)
    np.testing.assert_allclose(run.time_s, [0, 0.02, 0.04])
    assert run.meta["sample_rate_hz"] == {"requested": 50.0, "actual": 50.0}


def test_irregular_time_column_is_kept(tmp_path: Path) -> None:
    campaign = campaign_with(tmp_path)
    path = tmp_path / "r.csv"
    path.write_text("t,a (g)\n10.0,1\n10.05,2\n10.07,3\n10.15,4\n")
    result = ingest_file(campaign, Layout(tmp_path), "l020", path, columns={"frame": "a"})
    run = read_raw_run(result.path)
    np.testing.assert_allclose(run.time_s, [0, 0.05, 0.07, 0.15], atol=1e-12)
    assert run.meta["sample_rate_hz"]["actual"] is None
    assert run.meta["source"]["time_offset_s"] == 10.0
    assert list(run.channels) == ["frame"]
    assert any("irregular sampling" in w for w in run.meta["warnings"])
    assert "channels not mapped to a column, not in this run: table" in run.meta["warnings"]


def test_voltage_through_the_campaign_sensitivity(tmp_path: Path) -> None:
    text = CAMPAIGN_TOML.replace(
        'name = "frame"\nrole = "frame"\n',
        'name = "frame"\nrole = "frame"\nsensitivity_mv_per_g = 50.0\n',
    )
    campaign = load_campaign(write_campaign(tmp_path, text))
    src = write_tdms(tmp_path / "v.tdms", unit="V")
    result = ingest_file(campaign, Layout(tmp_path), "l020", src, columns={"frame": "ai1"})
    run = read_raw_run(result.path)
    np.testing.assert_allclose(run.channels["frame"], signals()[1] * 1000 / 50 * G0)
    assert run.channel_meta["frame"]["sensitivity_mv_per_g"] == 50.0
    assert run.channel_meta["frame"]["source_unit"] == "V"


def test_truncated_source_gives_a_partial_run(tmp_path: Path) -> None:
    campaign = campaign_with(tmp_path)
    src = tmp_path / "t.tdms"
    a, b = signals()
    props = {"wf_increment": 1 / RATE_HZ, "wf_start_offset": 0.0, "unit_string": "g"}
    with TdmsWriter(src) as writer:
        for k in range(2):
            part = slice(k * 1000, (k + 1) * 1000)
            writer.write_segment(
                [
                    ChannelObject("Accel", "table", a[part], properties=props),
                    ChannelObject("Accel", "frame", b[part], properties=props),
                ]
            )
    src.write_bytes(src.read_bytes()[:-2000])
    result = ingest_file(campaign, Layout(tmp_path), "l020", src)
    run = read_raw_run(result.path)
    assert run.meta["status"] == "partial" and result.status == "partial"
    assert "the source file is truncated: the run is partial" in run.meta["warnings"]
    assert run.time_s.size == run.channels["table"].size < N
    assert any("columns differ in length" in w for w in run.meta["warnings"])


def written(layout: Layout) -> list[Path]:
    return sorted(p for p in layout.root.rglob("*") if p.is_file() and "raw" in p.parts)


@pytest.mark.parametrize(
    ("text", "kwargs", "message"),
    [
        (
            "time,a\n0,1\n1,nan\n2,3\n",
            {"columns": {"frame": "a"}, "units": {"frame": "g"}},
            r"column 'a' \(channel frame\): 1 NaN, infinite or empty samples \(first at sample 1\)",
        ),
        (
            "time,a\n0,1\n2,2\n1,3\n",
            {"columns": {"frame": "a"}, "units": {"frame": "g"}},
            r"time column 'time' is not increasing at sample 2 \(2 s then 1 s\)",
        ),
        (
            "time,a\n0,1\n1,2\n2,3\n",
            {"columns": {"frame": "b"}},
            r"column 'b': no such column; the file holds: 'a'",
        ),
        (
            "time,a\n0,1\n1,2\n2,3\n",
            {"columns": {"frame": "a"}},
            r"column 'a' \(channel frame\): the file gives no unit; add units = \{ frame = ",
        ),
        (
            "1,2,3\n4,5,6\n",
            {"columns": {"frame": "1"}, "units": {"frame": "g"}},
            r"no sample rate: the file has no time column and no rate for 1; give --sample-rate",
        ),
        (
            "x,y,z\n1,2,3\n4,5,6\n",
            {"units": {"frame": "g"}},
            r"cannot tell which column holds channel table, frame \(the file holds 'x', 'y', 'z'\)",
        ),
        (
            "time,a\n0,1\n1,2\n2,3\n",
            {"columns": {"frame": "a"}, "units": {"frame": "V"}},
            r"unit 'V' \(voltage\) cannot be an acceleration on a frame channel",
        ),
    ],
)
def test_bad_input_names_the_file_and_writes_nothing(
    tmp_path: Path, text: str, kwargs: dict, message: str
) -> None:
    campaign = campaign_with(tmp_path)
    path = tmp_path / "bad.csv"
    path.write_text(text)
    layout = Layout(tmp_path)
    with pytest.raises(DataError, match=message) as err:
        ingest_file(campaign, layout, "l020", path, **kwargs)
    assert str(err.value).startswith(f"{path}: ")
    assert written(layout) == []


def test_undeclared_run_says_how_to_declare_it(tmp_path: Path) -> None:
    campaign = campaign_with(tmp_path)
    path = write_tdms(tmp_path / "a.tdms")
    with pytest.raises(ConfigError) as err:
        ingest_file(campaign, Layout(tmp_path), "l070", path)
    assert str(err.value) == (
        f"{campaign.path}: run 'l070' is not declared in this campaign; declare it in a "
        '[[runs]] block with id = "l070", its settings (length_m, excitation_hz, reference) '
        'and, for a recording made elsewhere, source = "a.tdms"; then ingest again'
    )


@pytest.mark.parametrize("run_id", ["../evil", "a/b", ".."])
def test_ids_that_would_write_outside_the_root(tmp_path: Path, run_id: str) -> None:
    campaign = campaign_with(tmp_path)
    with pytest.raises(ConfigError, match="is not a valid id"):
        ingest_file(campaign, Layout(tmp_path), run_id, write_tdms(tmp_path / "a.tdms"))
    assert written(Layout(tmp_path)) == []


def test_unknown_channel_on_the_command_line(tmp_path: Path) -> None:
    campaign = campaign_with(tmp_path)
    with pytest.raises(ConfigError) as err:
        ingest_file(campaign, Layout(tmp_path), "l020", tmp_path, columns={"tabel": "x"})
    assert str(err.value) == (
        "--column tabel=x: 'tabel' is not a channel of campaign 'demo'; use one of: frame, table"
    )


def test_progress_is_reported_to_the_end(setup: tuple) -> None:
    campaign, layout, _ = setup
    calls: list[tuple[str, int, int]] = []
    ingest_campaign(
        campaign, layout, progress=lambda d, done, total: calls.append((d, done, total))
    )
    assert calls[0] == ("old: reading old.tdms", 0, 1)
    assert calls[-1] == ("old: writing old.parquet", N, N)


def test_a_bad_file_is_reported_before_an_existing_run(setup: tuple, tmp_path: Path) -> None:
    campaign, layout, _ = setup
    (first,) = ingest_campaign(campaign, layout)
    before = first.path.read_bytes()
    bad = tmp_path / "bad.tdms"
    bad.write_bytes(b"TDSm" + b"\x00" * 40)
    with pytest.raises(DataError, match=r"bad\.tdms: corrupt TDMS file, cannot be read"):
        ingest_file(campaign, layout, "old", bad)
    assert first.path.read_bytes() == before


def long_tdms(path: Path, table: np.ndarray, frame: np.ndarray, segments: int = 7) -> Path:
    """A recording longer than a few row groups, in several segments, as DAQmx logs it."""
    props = {"wf_increment": 1 / RATE_HZ, "wf_start_offset": 0.0, "unit_string": "g"}
    edges = np.linspace(0, table.size, segments + 1).astype(int)
    with TdmsWriter(path) as writer:
        for a, b in itertools.pairwise(edges):
            writer.write_segment(
                [
                    ChannelObject("Accel", "table", table[a:b], properties=props),
                    ChannelObject("Accel", "frame", frame[a:b], properties=props),
                ]
            )
    return path


def test_a_long_tdms_recording_is_read_block_by_block(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from nptdms import TdmsFile
    from nptdms.tdms import TdmsChannel

    from pipeline.store import ROW_GROUP_ROWS

    n = 3 * ROW_GROUP_ROWS + 1234
    rng = np.random.default_rng(3)
    table, frame = rng.standard_normal(n), rng.standard_normal(n)
    src = long_tdms(tmp_path / "long.tdms", table, frame)
    whole = {c.name: c[:] for c in TdmsFile.read(src)["Accel"].channels()}  # npTDMS's own read
    reads: list[int | None] = []
    real_read = TdmsChannel.read_data

    def read_data(self: TdmsChannel, offset: int = 0, length: int | None = None, scaled=True):
        reads.append(length)
        return real_read(self, offset, length, scaled)

    monkeypatch.setattr(TdmsChannel, "read_data", read_data)
    monkeypatch.setattr(TdmsChannel, "__getitem__", None)  # no whole-channel read either
    result = ingest_file(campaign_with(tmp_path), Layout(tmp_path), "l020", src)
    assert result.samples == n
    assert reads and None not in reads and max(reads) <= ROW_GROUP_ROWS
    run = read_raw_run(result.path)
    np.testing.assert_array_equal(run.channels["table"], whole["table"] * G0)
    np.testing.assert_array_equal(run.channels["frame"], whole["frame"] * G0)
    np.testing.assert_array_equal(run.time_s, np.arange(n) / RATE_HZ)


def test_a_bad_sample_late_in_a_long_recording_writes_nothing(tmp_path: Path) -> None:
    from pipeline.store import ROW_GROUP_ROWS

    n = 3 * ROW_GROUP_ROWS + 1234
    table, frame = np.zeros(n), np.zeros(n)
    first = 2 * ROW_GROUP_ROWS + 17
    frame[[first, first + 5, n - 1]] = [np.nan, np.inf, np.nan]
    src = long_tdms(tmp_path / "long.tdms", table, frame)
    layout = Layout(tmp_path)
    with pytest.raises(DataError) as err:
        ingest_file(campaign_with(tmp_path), layout, "l020", src)
    assert str(err.value) == (
        f"{src}: column \"/'Accel'/'frame'\" (channel frame): 3 NaN, infinite or empty samples "
        f"(first at sample {first}); fix the file or cut it before that sample"
    )
    assert written(layout) == []
