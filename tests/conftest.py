"""Shared fixtures: tiny valid campaigns in tmp_path, and the real recordings folder."""

from __future__ import annotations

import os
import textwrap
from pathlib import Path

import pytest

# Help and error panels wrap at the terminal width (COLUMNS); the tests read them at the width
# a command has without a terminal, whatever the width of the one that started pytest.
os.environ["COLUMNS"] = "80"

# The real recordings live beside the project (../shared/real-data); APTMD_REAL_DATA points
# elsewhere. Tests that need them skip with the reason when the folder is absent.
REAL_DATA = Path(
    os.environ.get("APTMD_REAL_DATA")
    or Path(__file__).resolve().parents[1].parent / "shared" / "real-data"
)

# The consistent stand of docs/model.md (frame alone at 5.000 Hz, damping ratio 0.04).
STAND_TOML = """\
[stand]
frame_mass_kg = 0.7
pendulum_mass_kg = 0.1
frame_stiffness_n_per_m = 690.8723
frame_damping_n_s_per_m = 1.759292
pendulum_damping_n_m_s = 3.543558e-4
gravity_m_per_s2 = 9.81
"""

CAMPAIGN_TOML = (
    """\
[campaign]
id = "demo"
title = "Demo series"
notes = "a <b>note</b>"

"""
    + STAND_TOML
    + """
[acquisition]
backend = "virtual"
sample_rate_hz = 1000
duration_s = 4

[[acquisition.channels]]
name = "table"
role = "table"

[[acquisition.channels]]
name = "frame"
role = "frame"

[acquisition.virtual]
seed = 1
table_accel_amplitude_m_per_s2 = 0.383
noise_rms_m_per_s2 = 0.02
spikes_per_s = 0.5

[processing]
outlier_window_s = 0.01
steady_window_s = 2.0

[[runs]]
id = "ref"
label = "no pendulum mass"
pendulum = "absent"
excitation_hz = 5.0

[[runs]]
id = "l020"
label = "l = 2 cm"
length_m = 0.02
excitation_hz = 5.0
reference = "ref"
"""
)


def write_campaign(root: Path, text: str = CAMPAIGN_TOML, name: str = "demo") -> Path:
    path = root / "campaigns" / f"{name}.toml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(textwrap.dedent(text))
    return path


@pytest.fixture
def campaign_file(tmp_path: Path) -> Path:
    """A small valid campaign (virtual stand, 1 kHz, 4 s, ref + one damper run) under tmp_path."""
    return write_campaign(tmp_path)


@pytest.fixture
def real_data() -> Path:
    if not REAL_DATA.is_dir():
        pytest.skip(f"real recordings not present at {REAL_DATA}")
    return REAL_DATA


def rewrite_in_row_groups(path: Path, rows: int) -> Path:
    """Write a run file again through aptmd's writer in row groups of ``rows`` (so that a
    reader meets many blocks), keeping its values, fields and document (and so its content
    hash), with a new file hash. A plain ``pq.write_table`` would drop the hash keys, and
    aptmd refuses such a file."""
    import pyarrow.parquet as pq

    from pipeline.store import RunWriter, read_run_schema

    meta, fields = read_run_schema(path)
    table = pq.read_table(path)
    names = [n for n in table.column_names if n != "time_s"]
    extra = {f.name: f.type for f in table.schema if f.name in names and f.type != "double"}
    channels = [n for n in names if n not in extra]
    with RunWriter(path, channels, fields, meta, replace=True, extra_columns=extra) as writer:
        for lo in range(0, table.num_rows, rows):
            part = table.slice(lo, rows)
            writer.write({n: part.column(n).to_numpy() for n in table.column_names})
    return path
