"""Cleaning cannot hurt a clean signal: every acceleration channel of every real recording in
../shared/real-data, ingested and processed with default settings (no [processing] table), as a
user would. None of them is known to hold gross errors (their shocks and impacts are physical):
cleaning must replace fewer than 0.5 % of the samples and keep each channel's peak within 1 %.

``uv run python tests/test_cleaning_real.py`` prints the figures per channel.
"""

from __future__ import annotations

import sys
from functools import cache
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from conftest import REAL_DATA, STAND_TOML

MAX_REPLACED = 0.005
MAX_PEAK_CHANGE = 0.01
OWI30 = "tdms/owi_offshore_wt_acc_30Hz_20200409_220000.tdms"
OWI250 = "tdms/owi_scb_acc_250Hz_plus_ambient_20220604.tdms"
DAQMX = "tdms/nptdms_raw1_daqmx_raw_scaled.tdms"
OWI30_NAMES = [f"{p}_{a}" for p in ("TP_ACC_LAT19_315deg", "TW_ACC_LAT27_031deg",
               "TW_ACC_LAT41_031deg", "TW_ACC_LAT69_031deg") for a in "XY"]  # fmt: skip
OWI250_NAMES = ["SCB_ALM_RS_ACC_HOR004_X_nr1", "SCB_ALM_RS_ACC_HOR004_Z_nr3",
                "SCB_ALM_RS_ACC_HOR008_X_nr1", "SCB_ALM_RS_ACC_HOR008_Y_nr2",
                "SCB_ALM_RS_ACC_HOR008_Z_nr3", "SCB_ALM_RS_ACC_HOR012_X_nr1",
                "SCB_ALM_RN_ACC_HOR012_Y_nr2", "SCB_ALM_RN_ACC_HOR012_Z_nr3"]  # fmt: skip
DAQMX_NAMES = ["First  Channel", "Second Chan", "Third Chan", "Fourth Chan", "Fifth Chan",
               "Sixth Chan", "Seventh Cha"]  # fmt: skip

# file: ({source column: unit override or None}, extra run keys). Volts channels get 100 mV/g.
FILES: dict[str, tuple[dict[str, str | None], str]] = {
    # its "Without TMD" column (own time column) holds the without_tmd file's record
    "csv/iitgn_tmd_model_with_tmd.csv": ({"With TMD (m/s^2)": None}, ""),
    "csv/iitgn_tmd_model_without_tmd.csv": ({"Acceleration": "m/s^2"}, ""),
    "lvm/artslab_ds4_beam_NI9234_test3_ds256.lvm": ({"Acceleration": None}, ""),
    "lvm/artslab_ds4_beam_NI9234_test3_ds32.lvm": ({"Acceleration": None}, ""),
    **{
        f"lvm/artslab_ds7_shaker_amp8_{case}.lvm": (
            {"accelerometer_base": "g", "accelerometer_board": "g"}, "")
        for case in ("shock0_vib0.5", "shock1_vib0.0", "shock1_vib0.5")
    },
    "lvm/ladisk_long_single_header_multi_ch.lvm": ({"m_1": None, "m_2": None}, ""),
    DAQMX: ({f"/'Layer Data'/'{n}'": None for n in DAQMX_NAMES}, ""),
    OWI30: ({f"/'acceleration'/'{n}'": None for n in OWI30_NAMES}, ""),
    OWI250: ({f"/'acceleration'/'{n}'": None for n in OWI250_NAMES}, ""),
    "txt/unison_tower_hmd_whitenoise_wn_01.dat": (
        {str(c): "V" for c in range(2, 8)}, ""),  # damper, 5F, 4F, 1F, 2F, 3F accelerations
}  # fmt: skip
# too short for the process stage (it measures no run of fewer than 16 samples): checked on the spec
SHORT = {
    "lvm/ladisk_multi_time_column.lvm": "Acceleration",
    "lvm/ladisk_short_decimal_comma.lvm": "Response (Trigger)",
    "lvm/ladisk_with_empty_fields.lvm": "Dev0/Ai0",
}
CASES = [(f, c) for f, (cols, _) in FILES.items() for c in cols]


def campaign_text(name: str) -> str:
    columns, extra = FILES[name]
    channels = []
    mapping, units = [], []
    for i, (col, unit) in enumerate(columns.items()):
        sens = "\nsensitivity_mv_per_g = 100.0" if unit == "V" or name == DAQMX else ""
        channels.append(f'[[acquisition.channels]]\nname = "a{i}"\nrole = "other"{sens}\n')
        mapping.append(f'a{i} = "{col}"')
        if unit:
            units.append(f'a{i} = "{unit}"')
    rate = "\nsample_rate_hz = 100.0" if name.endswith(".dat") else ""
    return (
        '[campaign]\nid = "real"\n\n' + STAND_TOML
        + '\n[acquisition]\nsample_rate_hz = 1000\nduration_s = 10\n\n' + "\n".join(channels)
        + f'\n[[runs]]\nid = "r"\nsource = "{REAL_DATA / name}"\n'
        + f"columns = {{ {', '.join(mapping)} }}\n"
        + (f"units = {{ {', '.join(units)} }}\n" if units else "") + rate + extra
    )  # fmt: skip


@cache
def processed(name: str, root: Path) -> tuple[dict, dict, dict, list[str]]:
    """(raw columns, clean columns, clean metadata, warnings) of one file, processed."""
    from pipeline.config import load_campaign
    from pipeline.layout import Layout
    from pipeline.stages.ingest import ingest_campaign
    from pipeline.stages.process import process_campaign
    from pipeline.store import read_run_schema

    folder = root / name.replace("/", "_")
    path = folder / "campaigns" / "real.toml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(campaign_text(name))
    campaign, layout = load_campaign(path), Layout(folder)
    ingest_campaign(campaign, layout)
    result = process_campaign(campaign, layout)
    raw = pq.read_table(layout.raw_run("real", "r")).to_pydict()
    clean = pq.read_table(layout.clean_run("real", "r")).to_pydict()
    meta, _ = read_run_schema(layout.clean_run("real", "r"))
    return raw, clean, meta, result.warnings


def figures(name: str, column: str, root: Path) -> dict:
    """Fraction replaced, peak change and the spec of one channel."""
    raw, clean, meta, warnings = processed(name, root)
    ch = f"a{list(FILES[name][0]).index(column)}"
    spec = meta["processing"]["cleaning"][ch]
    x = np.asarray(raw[ch]) - (spec["dc_offset"] if spec["dc_removed"] else 0.0)
    y = np.asarray(clean[ch])
    flags = np.asarray(clean[f"{ch}_outlier"])
    if x.size != y.size:  # irregular: the clean file is on the resampled grid
        x = np.interp(np.asarray(clean["time_s"]), np.asarray(raw["time_s"]), x)
    peak_raw = float(np.max(np.abs(x)))
    return {
        "replaced": float(flags.mean()),
        "peak_change": float(np.max(np.abs(y)) / peak_raw - 1.0),
        "applied": spec["applied"],
        "window": spec["window_samples"],
        "reason": spec["reason"],
        "warnings": [w for w in warnings if f"{ch}: outlier removal" in w],
    }


@pytest.fixture(scope="module")
def root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    if not REAL_DATA.is_dir():
        pytest.skip(f"real recordings not present at {REAL_DATA}")
    return tmp_path_factory.mktemp("cleaning-real")


@pytest.mark.parametrize(("name", "column"), CASES)
def test_cleaning_keeps_real_channels(root: Path, name: str, column: str) -> None:
    f = figures(name, column, root)
    assert f["replaced"] < MAX_REPLACED, f
    assert abs(f["peak_change"]) <= MAX_PEAK_CHANGE, f
    # a channel the filter skips says so, once, with the reason
    assert len(f["warnings"]) == (0 if f["applied"] else 1), f


@pytest.mark.parametrize("name", sorted(SHORT))
def test_too_short_records_pass_unchanged(real_data: Path, name: str) -> None:
    from pipeline.config import Processing
    from pipeline.formats import read_recording
    from pipeline.signal.cleaning import plan_cleaning

    with read_recording(real_data / name) as rec:
        ch = next(c for c in rec.channels if c.name == SHORT[name])
        x = np.asarray(ch.data, dtype=float)
        fs = ch.sample_rate_hz
    spec, tail = plan_cleaning(Processing(), fs, x.size, x, 0, None)
    assert not spec.applied and "too few" in spec.reason
    np.testing.assert_array_equal(tail.cleaned, x)
    assert not tail.outlier.any()


def main() -> None:
    import tempfile

    root = Path(tempfile.mkdtemp(prefix="aptmd-cleaning-"))
    print(f"{'file':46} {'channel':30} {'applied':>7} {'window':>6} {'replaced':>9} {'peak':>8}")
    for name, column in CASES:
        f = figures(name, column, root)
        print(
            f"{name:46} {column[-30:]:30} {'yes' if f['applied'] else 'no':>7} "
            f"{f['window']:6d} {f['replaced']:9.3%} {f['peak_change']:+8.3%}"
        )


if __name__ == "__main__":
    main()
