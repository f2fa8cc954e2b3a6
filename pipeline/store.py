"""The run store: raw and processed Parquet files, written atomically, readable without aptmd.

A run file has a ``time_s`` column (float64, seconds from the run start) and one float64 column
per channel in SI units, named by the channel. Each channel field carries its metadata (unit,
role, sensitivity, coupling, source column and unit...), and the schema carries one JSON document
under the key ``aptmd`` (campaign, run, status, rates, start time, source, settings, warnings,
versions). Files are written to a temporary file in the same folder, fsynced and renamed, so a
reader never sees half a file (:mod:`pipeline.atomic`). Floats use zstd with BYTE_STREAM_SPLIT
and no dictionary: smaller and about 3x faster to write than the defaults on noisy data
(design/facts.md).

Every run file also carries its own hashes in the Parquet footer's key-value metadata, added
when the writer closes (:mod:`pipeline.integrity`): the sha256 of its bytes (``FILE_HASH_KEY``)
and of what it says (``CONTENT_HASH_KEY``: the ``aptmd`` document, the columns' names, types,
field metadata and values). :func:`verify_raw_run` checks them before a raw file is used; data
pages carry CRC-32 checksums that every read by the store checks (docs/reliability.md).
"""

from __future__ import annotations

import functools
import hashlib
import json
import sys
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.atomic import atomic_path
from pipeline.errors import DataError
from pipeline.integrity import (  # noqa: F401  (verify_raw_run: the store's API)
    CONTENT_HASH_KEY,
    FILE_HASH_KEY,
    FILE_HASH_PLACEHOLDER,
    FORMAT_FIELD,
    META_KEY,
    RUN_FILE_FORMAT,
    ContentHash,
    seal_file_hash,
    verify_raw_run,
)

if TYPE_CHECKING:
    from pipeline.config import Campaign, Run

TIME_COLUMN = "time_s"
ROW_GROUP_ROWS = 262_144


@dataclass(frozen=True)
class RawRun:
    """A run read back from the store: time, SI channel data and the metadata documents."""

    path: Path
    time_s: np.ndarray
    channels: dict[str, np.ndarray]
    channel_meta: dict[str, dict[str, Any]]
    meta: dict[str, Any]

    @property
    def sample_rate_hz(self) -> float | None:
        rate = self.meta.get("sample_rate_hz", {})
        return rate.get("actual") if isinstance(rate, dict) else rate


def sha256_file(path: Path) -> str:
    """The sha256 of a file's bytes (hex), read in blocks."""
    with open(path, "rb") as fh:
        return hashlib.file_digest(fh, "sha256").hexdigest()


def _field_metadata(meta: Mapping[str, Any]) -> dict[bytes, bytes]:
    out = {}
    for key, value in sorted(meta.items()):
        if value is None:
            continue
        text = value if isinstance(value, str) and not _json_like(value) else json.dumps(value)
        out[key.encode()] = text.encode()
    return out


def _json_like(text: str) -> bool:
    """A string that would read back as a non-string ("1", "true", "null"): store it quoted."""
    try:
        return not isinstance(json.loads(text), str)
    except ValueError:
        return False


def _decode_field_metadata(raw: Mapping[bytes, bytes] | None) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in (raw or {}).items():
        text = value.decode()
        try:
            out[key.decode()] = json.loads(text)
        except ValueError:
            out[key.decode()] = text
    return out


def run_schema(
    channel_names: list[str],
    channel_meta: Mapping[str, Mapping[str, Any]],
    meta: Mapping[str, Any],
    extra_columns: Mapping[str, Any] | None = None,
) -> Any:
    """The Arrow schema of a run file: time, channels (float64) and any extra typed columns."""
    import pyarrow as pa

    fields = [pa.field(TIME_COLUMN, pa.float64(), metadata={b"unit": b"s"})]
    for name in channel_names:
        fields.append(
            pa.field(name, pa.float64(), metadata=_field_metadata(channel_meta.get(name, {})))
        )
    for name, dtype in (extra_columns or {}).items():
        fields.append(pa.field(name, dtype))
    marked = {**meta, FORMAT_FIELD: RUN_FILE_FORMAT}  # this writer stores both hashes
    doc = json.dumps(marked, sort_keys=True, default=_json_default).encode()
    return pa.schema(fields, metadata={META_KEY: doc})


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"cannot store {type(value).__name__} in run metadata")


def _writer_options(schema: Any) -> dict[str, Any]:
    import pyarrow as pa

    floats = [f.name for f in schema if pa.types.is_floating(f.type)]
    return {
        "compression": "zstd",
        "use_dictionary": False,
        "column_encoding": dict.fromkeys(floats, "BYTE_STREAM_SPLIT"),
        "write_page_checksum": True,  # a damaged page fails its CRC when read (READ_OPTIONS)
    }


READ_OPTIONS = {"page_checksum_verification": True}
"""How the store reads run files: a data page whose CRC does not match is an error, not values
(files without page checksums read as before)."""


class RunWriter:
    """Write a run file block by block (row groups), atomically on ``close``.

    Use as a context manager; leaving it with an exception discards the temporary file.
    """

    def __init__(
        self,
        path: Path,
        channel_names: list[str],
        channel_meta: Mapping[str, Mapping[str, Any]],
        meta: Mapping[str, Any],
        *,
        replace: bool = False,
        extra_columns: Mapping[str, Any] | None = None,
    ) -> None:
        self.path = Path(path)
        self.schema = run_schema(channel_names, channel_meta, meta, extra_columns)
        self._atomic = atomic_path(self.path, replace=replace)
        self._last_time = -np.inf
        self.rows = 0
        self._hash = ContentHash(self.schema)

    def __enter__(self) -> RunWriter:
        import pyarrow.parquet as pq

        tmp = self._tmp = self._atomic.__enter__()
        try:
            self._writer = pq.ParquetWriter(tmp, self.schema, **_writer_options(self.schema))
        except BaseException:  # the temporary file goes, the error names the run file
            if not self._atomic.__exit__(*sys.exc_info()):
                raise
        return self

    def write(self, columns: Mapping[str, np.ndarray]) -> None:
        """Append one block: a mapping of every column name (``time_s`` first) to 1-D arrays."""
        import pyarrow as pa

        time_s = np.asarray(columns[TIME_COLUMN], dtype=np.float64)
        if time_s.size == 0:
            return
        if (
            not np.all(np.isfinite(time_s))
            or time_s[0] <= self._last_time
            or (time_s.size > 1 and np.any(np.diff(time_s) <= 0))
        ):
            raise DataError(f"{self.path}: time_s must be finite and strictly increasing")
        arrays = []
        for f in self.schema:
            values = np.asarray(columns[f.name])
            if values.shape != time_s.shape:
                raise DataError(
                    f"{self.path}: column {f.name!r} has {values.size} samples, "
                    f"time_s has {time_s.size}"
                )
            arrays.append(pa.array(values, type=f.type))
        self._hash.update(arrays)
        for start in range(0, time_s.size, ROW_GROUP_ROWS):
            stop = start + ROW_GROUP_ROWS
            batch = pa.record_batch([a[start:stop] for a in arrays], schema=self.schema)
            self._writer.write_batch(batch, row_group_size=ROW_GROUP_ROWS)
        self._last_time = float(time_s[-1])
        self.rows += time_s.size

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        try:
            if exc_type is None:
                self._writer.add_key_value_metadata(
                    {CONTENT_HASH_KEY: self._hash.hexdigest(), FILE_HASH_KEY: FILE_HASH_PLACEHOLDER}
                )
            self._writer.close()
            if exc_type is None:
                seal_file_hash(self._tmp)
        except BaseException:
            self._atomic.__exit__(*sys.exc_info())
            raise
        self._atomic.__exit__(exc_type, exc, tb)


def write_run(
    path: Path,
    time_s: np.ndarray,
    channels: Mapping[str, np.ndarray],
    channel_meta: Mapping[str, Mapping[str, Any]],
    meta: Mapping[str, Any],
    *,
    replace: bool = False,
    extra: Mapping[str, np.ndarray] | None = None,
) -> Path:
    """Write a whole run (raw format) atomically. ``extra`` holds further typed columns
    (model states, outlier flags) after the channels.

    Raises
    ------
    DataError
        On NaN/inf channel data or a time column that is not strictly increasing.
    RunExistsError
        When ``path`` exists and ``replace`` is false.
    """
    import pyarrow as pa

    for name, values in channels.items():
        if not np.all(np.isfinite(values)):
            bad = int(np.count_nonzero(~np.isfinite(values)))
            raise DataError(f"{path}: channel {name!r} holds {bad} NaN or infinite samples")
    extra = dict(extra or {})
    types = {k: pa.from_numpy_dtype(np.asarray(v).dtype) for k, v in extra.items()}
    with RunWriter(
        path, list(channels), channel_meta, meta, replace=replace, extra_columns=types
    ) as writer:
        writer.write({TIME_COLUMN: time_s, **channels, **extra})
    return Path(path)


def read_run_schema(path: Path) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
    """The ``aptmd`` document and the per-column field metadata, without reading data."""
    import pyarrow.parquet as pq

    try:
        schema = pq.read_schema(path)
    except FileNotFoundError:
        raise DataError(f"{path}: no such run file") from None
    except Exception as exc:  # pyarrow raises several types for a damaged file
        raise DataError(f"{path}: not a readable Parquet file ({exc})") from None
    raw = (schema.metadata or {}).get(META_KEY)
    try:
        meta = json.loads(raw) if raw else {}
    except ValueError:
        meta = None
    if not isinstance(meta, dict):  # another program's key of the same name
        raise DataError(
            f"{path}: its Parquet metadata key {META_KEY.decode()!r} does not hold an aptmd run "
            "document (a JSON object); aptmd will not guess what the file is: remove that "
            "key, or save the table under another key"
        )
    fields = {f.name: _decode_field_metadata(f.metadata) for f in schema if f.name != TIME_COLUMN}
    return meta, fields


def read_raw_run(path: Path, columns: list[str] | None = None) -> RawRun:
    """Read a run file (raw, clean or simulated) into numpy arrays.

    ``channels`` holds every column but ``time_s`` (or only ``columns``), float or boolean.
    """
    import pyarrow.parquet as pq

    meta, fields = read_run_schema(path)
    wanted = None if columns is None else [TIME_COLUMN, *columns]
    try:
        table = pq.read_table(path, columns=wanted, **READ_OPTIONS)
    except Exception as exc:
        raise DataError(f"{path}: cannot read the run ({exc})") from None
    data = {name: table.column(name).to_numpy() for name in table.column_names}
    time_s = data.pop(TIME_COLUMN)
    return RawRun(Path(path), time_s, data, {k: fields[k] for k in data}, meta)


def run_rows(path: Path) -> int:
    """The number of samples in a run file, from its footer."""
    import pyarrow.parquet as pq

    return int(pq.ParquetFile(path).metadata.num_rows)


def run_time_bounds(path: Path) -> tuple[float, float]:
    """The first and last sample times of a run file (two row groups read, not the run)."""
    import pyarrow.parquet as pq

    pf = pq.ParquetFile(path, **READ_OPTIONS)
    first = pf.read_row_group(0, columns=[TIME_COLUMN]).column(0)
    last = pf.read_row_group(pf.num_row_groups - 1, columns=[TIME_COLUMN]).column(0)
    return float(first[0].as_py()), float(last[-1].as_py())


def iter_run_blocks(
    path: Path, columns: list[str] | None = None
) -> Iterator[dict[str, np.ndarray]]:
    """Stream a run file row group by row group (bounded memory for hour-long runs)."""
    import pyarrow.parquet as pq

    pf = pq.ParquetFile(path, **READ_OPTIONS)
    for i in range(pf.num_row_groups):
        table = pf.read_row_group(i, columns=None if columns is None else [TIME_COLUMN, *columns])
        yield {name: table.column(name).to_numpy() for name in table.column_names}


def write_table(path: Path, df: Any, meta: Mapping[str, Any] | None = None) -> Path:
    """Write a tidy table (pandas DataFrame) atomically as Parquet, with optional metadata."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(df, preserve_index=False)
    doc = json.dumps(dict(meta or {}), sort_keys=True, default=_json_default).encode()
    table = table.replace_schema_metadata({META_KEY: doc})
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp, compression="zstd", write_page_checksum=True)
    return Path(path)


def read_table(path: Path) -> Any:
    """Read a tidy table written by ``write_table`` into a pandas DataFrame."""
    import pandas as pd

    try:
        return pd.read_parquet(path, **READ_OPTIONS)
    except FileNotFoundError:
        raise DataError(f"{path}: not found; run the stage that produces it first") from None


def package_versions() -> dict[str, str]:
    """Versions of aptmd and the libraries that shape its outputs."""
    return dict(_package_versions())


@functools.cache
def _package_versions() -> dict[str, str]:
    # importlib.metadata scans site-packages on every call (about 15 ms): once per process
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for name in ("aptmd", "numpy", "scipy", "pandas", "pyarrow", "npTDMS", "nidaqmx"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            continue
    return out


def run_metadata(
    campaign: Campaign,
    run: Run,
    *,
    source: Mapping[str, Any],
    status: str,
    requested_hz: float | None,
    actual_hz: float | None,
    start_time: str | None,
    warnings: list[str],
    note: str = "",
) -> dict[str, Any]:
    """The ``aptmd`` metadata document of a raw run (the one shape every writer uses).

    ``source`` holds at least ``kind`` ("daqmx", "virtual" or "ingest"); an ingest adds
    ``file``, ``sha256`` and ``format``. ``actual_hz`` is None for irregular sampling.
    ``start_time`` is a UTC ISO 8601 string or None.
    """
    if status not in ("complete", "partial"):
        raise ValueError(f"status must be 'complete' or 'partial', not {status!r}")
    return {
        "campaign": campaign.id,
        "run": run.id,
        "status": status,
        "sample_rate_hz": {
            "requested": None if requested_hz is None else float(requested_hz),
            "actual": None if actual_hz is None else float(actual_hz),
        },
        "start_time": start_time,
        "source": dict(source),
        "campaign_sha256": campaign.sha256,
        "settings": {
            "label": run.label,
            "pendulum": run.pendulum,
            "length_m": run.length_m,
            "excitation_hz": run.excitation_hz,
            "activation_s": run.activation_s,
            "reference": run.reference,
            **({"policy": run.policy} if getattr(run, "policy", None) else {}),
        },
        "warnings": list(warnings),
        "versions": package_versions(),
        "note": note or run.note,
    }


def channel_metadata(channel: Any, **extra: Any) -> dict[str, Any]:
    """Field metadata of one channel column: SI unit, role and the hardware keys where known.

    ``extra`` adds or overrides keys (``source_column``, ``source_unit``, ``unit``...);
    None values are dropped when the schema is written.
    """
    meta: dict[str, Any]
    if channel.role == "length":  # a cable-length sensor, in m
        meta = {
            "unit": "m",
            "role": channel.role,
            "sensitivity_v_per_m": channel.sensitivity_v_per_m,
            "offset_v": channel.offset_v if channel.sensitivity_v_per_m else None,
            "range_v": channel.range_v,
        }
        meta.update(extra)
        return meta
    meta = {
        "unit": "m/s^2",
        "role": channel.role,
        "sensitivity_mv_per_g": channel.sensitivity_mv_per_g,
        "range_g": channel.range_g,
        "coupling": channel.coupling,
        "iepe_current_ma": channel.iepe_current_ma,
    }
    meta.update(extra)
    return meta
