"""Campaign values that every file system, backend and the model can take, checked at load."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import CAMPAIGN_TOML, write_campaign
from typer.testing import CliRunner

import pipeline.cli.acquire  # noqa: F401  (registers the command)
from pipeline.cli.app import app
from pipeline.config import load_campaign, validate_id
from pipeline.config_rules import ID_MAX_CHARS
from pipeline.errors import ConfigError
from pipeline.layout import Layout

runner = CliRunner()

STUDY = """
[[studies]]
kind = "activation"
length_m = 0.02
excitation_hz = 5.0
activation_s = [0.0, 2.0]
duration_s = 4.0
"""


def error(tmp_path: Path, text: str) -> str:
    path = write_campaign(tmp_path, text, "bad")
    with pytest.raises(ConfigError) as err:
        load_campaign(path)
    message = str(err.value)
    assert message.startswith(f"{path}: ")
    return message.removeprefix(f"{path}: ")


def acquire(root: Path, *args: str):
    return runner.invoke(app, ["--root", str(root), "acquire", "demo", *args])


def test_a_long_run_id_is_refused_before_anything_is_recorded(tmp_path: Path) -> None:
    long = "a" * 240
    write_campaign(tmp_path, CAMPAIGN_TOML.replace('id = "l020"', f'id = "{long}"'))
    result = acquire(tmp_path)
    assert result.exit_code == 1 and "Traceback" not in result.output
    (line,) = result.stderr.strip().splitlines()
    assert f"runs[1].id = '{long}': is 240 characters long, more than 64" in line
    assert "use a shorter id, at most 64 characters" in line
    assert not (tmp_path / "raw").exists()  # no journal, no raw file


def test_the_longest_id_names_every_file_with_its_temporary_suffix(tmp_path: Path) -> None:
    """An id of the maximum length still makes every file aptmd writes (the temporary names
    are 22 characters longer) on this file system, and a longer one is refused."""
    rid = "r" * ID_MAX_CHARS
    write_campaign(tmp_path, CAMPAIGN_TOML.replace('id = "l020"', f'id = "{rid}"'))
    result = acquire(tmp_path)
    assert result.exit_code == 0, result.output
    assert (tmp_path / "raw" / "demo" / f"{rid}.parquet").exists()
    with pytest.raises(ConfigError, match="more than 64"):
        validate_id(rid + "r", "run id")
    with pytest.raises(ConfigError, match="more than 64"):
        Layout(tmp_path).raw_run("demo", rid + "r")


@pytest.mark.parametrize("name", ["con", "nul", "aux", "prn", "com1", "lpt9"])
@pytest.mark.parametrize("old", ['id = "demo"', 'id = "l020"'])
def test_windows_reserved_names_are_refused(tmp_path: Path, name: str, old: str) -> None:
    text = CAMPAIGN_TOML.replace(old, old.split("=")[0] + f'= "{name}"', 1)
    assert f"= {name!r}: is a name Windows reserves for a device" in error(tmp_path, text)


def test_ids_near_reserved_names_are_fine(tmp_path: Path) -> None:
    for name in ("con1", "null", "com10", "nul-1"):
        assert validate_id(name) == name
    # a channel name names a column, not a file: "aux" is a fine one
    text = CAMPAIGN_TOML.replace('name = "frame"', 'name = "aux"')
    assert load_campaign(write_campaign(tmp_path, text)).acquisition.channels[1].name == "aux"


def test_a_campaign_file_with_a_utf8_bom_loads(tmp_path: Path) -> None:
    path = tmp_path / "campaigns" / "demo.toml"
    path.parent.mkdir()
    path.write_bytes(b"\xef\xbb\xbf" + CAMPAIGN_TOML.replace("\n", "\r\n").encode())
    campaign = load_campaign(path)
    assert campaign.id == "demo" and [r.id for r in campaign.runs] == ["ref", "l020"]


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        ("sample_rate_hz = 1000", "sample_rate_hz = 1e9",
         "acquisition.sample_rate_hz = 1000000000.0: is above 1e+06 Hz, the virtual stand's "
         "maximum (a read must fit in memory); use at most 1e+06"),
        ("duration_s = 4", "duration_s = 1e12",
         "acquisition.duration_s = 1000000000000.0: is longer than a week (604800 s); split "
         "long monitoring into several runs"),
        ("sample_rate_hz = 1000", "sample_rate_hz = 0.01",
         "acquisition.duration_s = 4.0: gives 0.04 samples at 0.01 Hz, fewer than 16; record "
         "longer or at a higher acquisition.sample_rate_hz"),
        ("sample_rate_hz = 1000", "sample_rate_hz = 8",
         "runs[0].excitation_hz = 5.0: is at or above half the sample rate (4 Hz)"),
        ('reference = "ref"\n', 'reference = "ref"\nactivation_s = 4.0\n',
         "runs[1].activation_s = 4.0: is not within the run (acquisition.duration_s = 4 s), so "
         "no transient could be measured; use a time before the run's end"),
        ("length_m = 0.02", "length_m = 1e300",
         "runs[1].length_m = 1e+300: is above 100 m; give the cable length in metres"),
        ("length_m = 0.02", "length_m = 1e-300",  # a singular-matrix traceback in acquire
         "runs[1].length_m = 1e-300: is below 0.0001 m, shorter than any cable; give the cable "
         "length in metres"),
        ('kind = "activation"\nlength_m = 0.02', 'kind = "activation"\nlength_m = 1e-300',
         "studies[0].length_m = 1e-300: is below 0.0001 m"),
        ("excitation_hz = 5.0\nreference", "excitation_hz = 499.99\nreference",
         "runs[1].excitation_hz = 499.99: gives 2 samples per cycle at 1000 Hz; the steady "
         "amplitude (per-cycle peaks) needs at least 8, so the run could be recorded but never "
         "processed; raise acquisition.sample_rate_hz to at least 3999.92"),
        ("activation_s = [0.0, 2.0]", "activation_s = [0.0, inf]",
         "studies[0].activation_s = [0.0, inf]: holds inf, after the study's end (4 s)"),
        ("activation_s = [0.0, 2.0]", "activation_s = [0.0, 5.0]",
         "studies[0].activation_s = [0.0, 5.0]: holds 5, after the study's end (4 s)"),
        ("duration_s = 4.0", "duration_s = 1e9",
         "studies[0].duration_s = 1000000000.0: is longer than a week"),
        # model and sensor values far outside any stand: an overflow, a singular matrix, a
        # division by zero or a whole pipeline run on 1e300 m/s^2 before these limits
        ("frame_stiffness_n_per_m = 690.8723", "frame_stiffness_n_per_m = 1e300",
         "stand.frame_stiffness_n_per_m = 1e+300: is above 1e+10 N/m"),
        ("frame_mass_kg = 0.7", "frame_mass_kg = 1e-300",
         "stand.frame_mass_kg = 1e-300: is below 0.0001 kg"),
        ("pendulum_mass_kg = 0.1", "pendulum_mass_kg = 1e7",
         "stand.pendulum_mass_kg = 10000000.0: is above 1e+06 kg"),
        ("gravity_m_per_s2 = 9.81", "gravity_m_per_s2 = 981",
         "stand.gravity_m_per_s2 = 981.0: is above 100 m/s^2"),
        ("table_accel_amplitude_m_per_s2 = 0.383", "table_accel_amplitude_m_per_s2 = 1e300",
         "acquisition.virtual.table_accel_amplitude_m_per_s2 = 1e+300: is above 10000 m/s^2"),
        ('role = "frame"', 'role = "frame"\nrange_g = 1e300',
         "acquisition.channels[1].range_g = 1e+300: is above 100000 g"),
        ('role = "frame"', 'role = "frame"\nsensitivity_mv_per_g = 1e-300',
         "acquisition.channels[1].sensitivity_mv_per_g = 1e-300: is below 1e-06 mV/g"),
        ("excitation_hz = 5.0\nreference", "excitation_hz = 5.0\n"
         "table_accel_amplitude_m_per_s2 = 1e300\nreference",
         "runs[1].table_accel_amplitude_m_per_s2 = 1e+300: is above 10000 m/s^2"),
        ("excitation_hz = 5.0\nreference", "excitation_hz = 5.0\nsample_rate_hz = 1e-300\n"
         "reference", "runs[1].sample_rate_hz = 1e-300: is below 0.001 Hz"),
        ("steady_window_s = 2.0", "steady_window_s = 2.0\nerror_windows = 10000000000000000000000",
         "processing.error_windows = 10000000000000000000000: is above 10000 intervals"),
    ],
)  # fmt: skip
def test_sanity_limits(tmp_path: Path, old: str, new: str, expected: str) -> None:
    text = (CAMPAIGN_TOML + STUDY).replace(old, new, 1)
    assert expected in error(tmp_path, text)


def test_the_limits_keep_the_real_settings(tmp_path: Path) -> None:
    """12.8 kHz on the NI-9230, 100 s runs, a study ending at its last activation time."""
    text = (CAMPAIGN_TOML + STUDY).replace("sample_rate_hz = 1000", "sample_rate_hz = 12800")
    text = text.replace("activation_s = [0.0, 2.0]", "activation_s = [0.0, 4.0]")
    campaign = load_campaign(
        write_campaign(tmp_path, text.replace("duration_s = 4\n", "duration_s = 100\n"))
    )
    assert campaign.acquisition.sample_rate_hz == 12800


def test_a_run_the_disk_cannot_hold_is_refused_before_it_starts(tmp_path: Path) -> None:
    """A week at 1 MHz on the virtual stand: about 48 TB, more than this disk has."""
    text = CAMPAIGN_TOML.replace("sample_rate_hz = 1000", "sample_rate_hz = 1e6")
    write_campaign(tmp_path, text.replace("duration_s = 4", "duration_s = 604800"))
    result = acquire(tmp_path, "--run", "l020")
    assert result.exit_code == 1 and "Traceback" not in result.output
    (line,) = result.stderr.strip().splitlines()
    assert "a run of 604800 s at 1e+06 Hz needs about" in line
    assert "free disk space, or shorten acquisition.duration_s" in line
    assert not (tmp_path / "raw" / "demo" / ".journal").exists()


THIRD_RUN = """
[[runs]]
id = "l050"
label = "l = 5 cm"
length_m = 0.05
excitation_hz = 5.0
reference = "l020"
"""


@pytest.mark.parametrize(
    ("old", "new", "extra", "expected"),
    [
        ('pendulum = "absent"\n', 'pendulum = "absent"\nreference = "l020"\n', "",
         "runs[0].reference = 'l020': the references form a cycle (runs[0] 'ref' -> "
         "runs[1] 'l020' -> runs[0] 'ref')"),
        ('pendulum = "absent"\n', 'pendulum = "absent"\nreference = "l050"\n', THIRD_RUN,
         "runs[0].reference = 'l050': the references form a cycle (runs[0] 'ref' -> "
         "runs[2] 'l050' -> runs[1] 'l020' -> runs[0] 'ref')"),
        ('pendulum = "absent"\n', 'pendulum = "absent"\nreference = "ref"\n', "",
         "runs[0].reference = 'ref': must name another run of this campaign"),
    ],
)  # fmt: skip
def test_a_reference_cycle_is_refused_at_load(
    tmp_path: Path, old: str, new: str, extra: str, expected: str
) -> None:
    message = error(tmp_path, (CAMPAIGN_TOML + extra).replace(old, new, 1))
    assert expected in message
    assert "\n" not in message
    assert "remove `reference` from the run" in message or "use one of: l020, ref" in message


def test_a_reference_cycle_stops_acquire_before_anything_is_recorded(tmp_path: Path) -> None:
    text = CAMPAIGN_TOML.replace(
        'pendulum = "absent"\n', 'pendulum = "absent"\nreference = "l020"\n'
    )
    path = write_campaign(tmp_path, text)
    result = acquire(tmp_path)
    assert result.exit_code == 1 and "Traceback" not in result.output
    (line,) = result.stderr.strip().splitlines()
    assert line.startswith(f"Error: {path}") and "form a cycle" in line
    assert not (tmp_path / "raw").exists()


def test_a_reference_chain_without_a_cycle_loads(tmp_path: Path) -> None:
    campaign = load_campaign(write_campaign(tmp_path, CAMPAIGN_TOML + THIRD_RUN))
    assert [r.reference for r in campaign.runs] == [None, "ref", "l020"]


@pytest.mark.parametrize(
    ("written", "shown"), [("a\\u0000b.csv", "a\\x00b.csv"), ("a\\nb.csv", "a\\nb.csv")]
)
def test_a_source_with_a_control_character_is_refused_at_load(
    tmp_path: Path, written: str, shown: str
) -> None:
    """NUL gave a ValueError traceback ("embedded null byte"); a line break split the error
    into two lines."""
    text = CAMPAIGN_TOML + f'\n[[runs]]\nid = "old"\nsource = "{written}"\n'
    message = error(tmp_path, text)
    assert message.startswith(f"runs[2].source = '{shown}': holds a control character")
    assert "\n" not in message


def test_a_source_under_the_home_folder_is_found_there(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    text = CAMPAIGN_TOML + '\n[[runs]]\nid = "old"\nsource = "~/data/old.csv"\n'
    campaign = load_campaign(write_campaign(tmp_path, text))
    assert campaign.run("old").source == tmp_path / "home" / "data" / "old.csv"
