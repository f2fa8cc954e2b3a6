"""The raw run store: hypothesis round trips, atomic writes, refusals, the metadata document."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from conftest import write_campaign
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from pipeline.config import load_campaign
from pipeline.errors import DataError, RunExistsError
from pipeline.integrity import FORMAT_FIELD, RUN_FILE_FORMAT
from pipeline.store import (
    RunWriter,
    channel_metadata,
    read_raw_run,
    read_run_schema,
    run_metadata,
    write_run,
)

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
names = st.lists(
    st.from_regex(r"[a-z][a-z0-9_]{0,8}", fullmatch=True).filter(lambda n: n != "time_s"),
    min_size=1,
    max_size=4,
    unique=True,
)
meta_values = st.one_of(
    st.text(max_size=12), st.integers(-1000, 1000), finite, st.booleans(), st.none()
)


@st.composite
def runs(draw: st.DrawFn) -> tuple[np.ndarray, dict, dict, dict]:
    n = draw(st.integers(1, 300))
    steps = draw(arrays(np.float64, n, elements=st.floats(1e-6, 10.0)))
    time_s = np.cumsum(steps) - steps[0]
    channels = {name: draw(arrays(np.float64, n, elements=finite)) for name in draw(names)}
    field_meta = {
        name: draw(
            st.dictionaries(
                st.sampled_from(["unit", "role", "source_column", "x"]), meta_values, max_size=4
            )
        )
        for name in channels
    }
    doc = draw(st.dictionaries(st.text(min_size=1, max_size=8), meta_values, max_size=5))
    return time_s, channels, field_meta, doc


@pytest.mark.slow  # fsyncs each example's file
@settings(
    max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(run=runs())
def test_round_trip_is_exact(tmp_path: Path, run: tuple) -> None:
    time_s, channels, field_meta, doc = run
    path = tmp_path / "r.parquet"
    write_run(path, time_s, channels, field_meta, doc, replace=True)
    back = read_raw_run(path)
    np.testing.assert_array_equal(back.time_s, time_s)
    assert list(back.channels) == list(channels)
    for name, values in channels.items():
        np.testing.assert_array_equal(back.channels[name], values)
        expected = {k: v for k, v in field_meta[name].items() if v is not None}
        assert back.channel_meta[name] == expected
    assert back.meta == {**doc, FORMAT_FIELD: RUN_FILE_FORMAT}  # the writer's marker added
    df = pd.read_parquet(path)  # plain pandas, no aptmd code
    assert list(df.columns) == ["time_s", *channels]


@settings(
    max_examples=20, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(run=runs(), block=st.integers(1, 50))
def test_block_writes_equal_one_write(tmp_path: Path, run: tuple, block: int) -> None:
    time_s, channels, field_meta, doc = run
    whole, blocks = tmp_path / "whole.parquet", tmp_path / "blocks.parquet"
    write_run(whole, time_s, channels, field_meta, doc, replace=True)
    with RunWriter(blocks, list(channels), field_meta, doc, replace=True) as writer:
        for start in range(0, time_s.size, block):
            part = slice(start, start + block)
            writer.write({"time_s": time_s[part], **{k: v[part] for k, v in channels.items()}})
    a, b = read_raw_run(whole), read_raw_run(blocks)
    np.testing.assert_array_equal(a.time_s, b.time_s)
    for name in channels:
        np.testing.assert_array_equal(a.channels[name], b.channels[name])


def test_number_like_strings_stay_strings(tmp_path: Path) -> None:
    path = tmp_path / "r.parquet"
    meta = {"a": {"source_column": "1", "flag": "true", "none": "null", "unit": "g", "n": 3}}
    write_run(path, np.arange(3.0), {"a": np.zeros(3)}, meta, {})
    assert read_raw_run(path).channel_meta["a"] == meta["a"]
    assert pq.read_schema(path).field("a").metadata[b"unit"] == b"g"


def test_fast_compact_parquet_settings(tmp_path: Path) -> None:
    path = tmp_path / "r.parquet"
    write_run(path, np.arange(1000.0), {"a": np.random.default_rng(1).normal(size=1000)}, {}, {})
    column = pq.ParquetFile(path).metadata.row_group(0).column(1)
    assert column.compression == "ZSTD"
    assert "BYTE_STREAM_SPLIT" in column.encodings
    assert not any("DICT" in e for e in column.encodings)


@pytest.mark.parametrize(
    ("time_s", "values", "message"),
    [
        (np.array([0.0, 1.0, 1.0]), np.zeros(3), "time_s must be finite and strictly increasing"),
        (np.array([0.0, 2.0, 1.0]), np.zeros(3), "time_s must be finite and strictly increasing"),
        (np.array([0.0, np.nan, 1.0]), np.zeros(3), "time_s must be finite and strictly"),
        (np.arange(3.0), np.array([0.0, np.nan, 1.0]), "channel 'a' holds 1 NaN or infinite"),
        (np.arange(3.0), np.array([0.0, np.inf, -np.inf]), "channel 'a' holds 2 NaN or infinite"),
        (np.arange(3.0), np.zeros(2), "column 'a' has 2 samples, time_s has 3"),
    ],
)
def test_bad_data_is_refused_and_nothing_left(
    tmp_path: Path, time_s: np.ndarray, values: np.ndarray, message: str
) -> None:
    path = tmp_path / "r.parquet"
    with pytest.raises(DataError, match=message):
        write_run(path, time_s, {"a": values}, {}, {})
    assert list(tmp_path.iterdir()) == []  # no half-written or temporary file


def test_existing_run_is_never_overwritten_without_replace(tmp_path: Path) -> None:
    path = tmp_path / "r.parquet"
    write_run(path, np.arange(3.0), {"a": np.zeros(3)}, {}, {"v": 1})
    before = path.read_bytes()
    with pytest.raises(RunExistsError, match=r"r\.parquet: already exists; a recorded run is "):
        write_run(path, np.arange(3.0), {"a": np.ones(3)}, {}, {"v": 2})
    assert path.read_bytes() == before
    write_run(path, np.arange(3.0), {"a": np.ones(3)}, {}, {"v": 2}, replace=True)
    assert read_raw_run(path).meta == {"v": 2, FORMAT_FIELD: RUN_FILE_FORMAT}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.parquet"]


def test_writer_interrupted_leaves_nothing(tmp_path: Path) -> None:
    path = tmp_path / "r.parquet"
    with pytest.raises(KeyboardInterrupt), RunWriter(path, ["a"], {}, {}) as writer:
        writer.write({"time_s": np.arange(3.0), "a": np.zeros(3)})
        raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


def test_unreadable_files(tmp_path: Path) -> None:
    with pytest.raises(DataError, match=r"nope\.parquet: no such run file"):
        read_run_schema(tmp_path / "nope.parquet")
    bad = tmp_path / "bad.parquet"
    bad.write_bytes(b"PAR1 not really")
    with pytest.raises(DataError, match=r"bad\.parquet: not a readable Parquet file"):
        read_raw_run(bad)


def test_run_metadata_document(tmp_path: Path) -> None:
    campaign = load_campaign(write_campaign(tmp_path))
    run = campaign.run("l020")
    source = {"kind": "ingest", "file": "/x/a.tdms", "sha256": "ab" * 32, "format": "tdms"}
    meta = run_metadata(
        campaign,
        run,
        source=source,
        status="partial",
        requested_hz=1000,
        actual_hz=None,
        start_time="2024-01-01T00:00:00Z",
        warnings=["w"],
    )
    assert meta["campaign"] == "demo" and meta["run"] == "l020" and meta["status"] == "partial"
    assert meta["sample_rate_hz"] == {"requested": 1000.0, "actual": None}
    assert meta["settings"] == {
        "label": "l = 2 cm",
        "pendulum": "free",
        "length_m": 0.02,
        "excitation_hz": 5.0,
        "activation_s": 0.0,
        "reference": "ref",
    }
    assert meta["campaign_sha256"] == campaign.sha256 and meta["source"] == source
    assert meta["warnings"] == ["w"] and "numpy" in meta["versions"]
    json.dumps(meta)  # JSON-ready
    with pytest.raises(ValueError, match="status must be 'complete' or 'partial'"):
        run_metadata(
            campaign,
            run,
            source=source,
            status="done",
            requested_hz=None,
            actual_hz=None,
            start_time=None,
            warnings=[],
        )
    channel = campaign.acquisition.channels[1]
    assert channel_metadata(channel, source_column="ai1")["role"] == "frame"
    assert channel_metadata(channel)["unit"] == "m/s^2"
