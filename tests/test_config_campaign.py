"""Campaign files: every key of the contract, and errors that name file, key, value, rule, fix."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest
from conftest import CAMPAIGN_TOML, STAND_TOML, write_campaign

from pipeline.config import load_campaign, resolve_campaign, validate_id
from pipeline.errors import ConfigError
from pipeline.layout import Layout

# The example of design/architecture.md, key for key.
CONTRACT = (
    """\
[campaign]
id = "paper-5hz"
title = "APTMD shake-table series at 5 Hz"
operator = "lab"
notes = "notes"

"""
    + STAND_TOML
    + """
[acquisition]
backend = "virtual"
sample_rate_hz = 12800
duration_s = 100

[[acquisition.channels]]
name = "table"
role = "table"
physical_channel = "cDAQ1Mod1/ai0"
sensitivity_mv_per_g = 100.0
range_g = 5.0
coupling = "ac"
iepe_current_ma = 2.0

[[acquisition.channels]]
name = "frame"
role = "frame"
physical_channel = "cDAQ1Mod1/ai1"
sensitivity_mv_per_g = 100.0
range_g = 5.0

[acquisition.virtual]
seed = 1
table_accel_amplitude_m_per_s2 = 0.383
noise_rms_m_per_s2 = 0.02
spikes_per_s = 0.5

[processing]
outlier_window_s = 0.002
outlier_threshold = 3.0
settling_band = 0.05
steady_window_s = 20.0
error_windows = 5

[[runs]]
id = "ref"
label = "APTMD inactive (no pendulum mass)"
pendulum = "absent"
excitation_hz = 5.0

[[runs]]
id = "l020"
label = "l = 2 cm (tuned)"
length_m = 0.02
excitation_hz = 5.0
reference = "ref"
activation_s = 0.0
table_accel_amplitude_m_per_s2 = 0.383

[[runs]]
id = "old-l050"
length_m = 0.05
excitation_hz = 5.0
reference = "ref"
source = "../recordings/l050.tdms"
columns = { table = "/'Accel'/'ai0'", frame = "/'Accel'/'ai1'" }
units = { table = "g", frame = "g" }
time_column = ""

[[studies]]
kind = "activation"
length_m = 0.02
excitation_hz = 5.0
activation_s = [0.0, 30.0, 60.0, 90.0]
duration_s = 90.0
"""
)


def load(tmp_path: Path, text: str, name: str = "demo"):
    return load_campaign(write_campaign(tmp_path, text, name))


def error(tmp_path: Path, text: str) -> str:
    path = write_campaign(tmp_path, text, "bad")
    with pytest.raises(ConfigError) as err:
        load_campaign(path)
    message = str(err.value)
    assert message.startswith(f"{path}: ")
    return message.removeprefix(f"{path}: ")


def test_every_key_of_the_contract(tmp_path: Path) -> None:
    c = load(tmp_path, CONTRACT, "paper-5hz")
    assert (c.id, c.title, c.operator, c.notes) == ("paper-5hz", c.title, "lab", "notes")
    assert c.stand.frame_stiffness_n_per_m == 690.8723 and c.stand.gravity_m_per_s2 == 9.81
    assert c.acquisition.sample_rate_hz == 12800.0 and c.acquisition.duration_s == 100.0
    table, frame = c.acquisition.channels
    assert (table.physical_channel, table.sensitivity_mv_per_g, table.range_g) == (
        "cDAQ1Mod1/ai0",
        100.0,
        5.0,
    )
    assert (frame.coupling, frame.iepe_current_ma) == ("ac", 2.0)
    assert c.acquisition.virtual.spikes_per_s == 0.5
    assert c.processing.error_windows == 5 and c.processing.outlier_window_s == 0.002
    ref, l020, old = c.runs
    assert ref.pendulum == "absent" and not ref.length_m and ref.has_damper_setting
    assert l020.reference == "ref" and c.table_amplitude_m_s2(l020) == 0.383
    assert old.source == (tmp_path / "recordings" / "l050.tdms").resolve()
    assert old.columns == {"table": "/'Accel'/'ai0'", "frame": "/'Accel'/'ai1'"}
    assert old.units == {"table": "g", "frame": "g"} and old.time_column is None
    assert c.studies[0].activation_s == (0.0, 30.0, 60.0, 90.0)
    assert c.channel_for_role("frame") is frame and c.channel_for_role("pendulum") is None
    assert len(c.sha256) == 64


def test_campaign_objects_are_frozen(tmp_path: Path) -> None:
    c = load(tmp_path, CAMPAIGN_TOML)
    with pytest.raises(AttributeError):
        c.id = "x"  # type: ignore[misc]
    with pytest.raises(AttributeError):
        c.runs[0].length_m = 1.0  # type: ignore[misc]


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ('title = "Demo series"', 'title = "Demo series"\ntitel = "x"',
         "campaign.titel = 'x': unknown key; check the spelling; the keys here are: id, notes, "
         "operator, title"),
        ("frame_mass_kg = 0.7", "frame_mass_kg = 0.7\nframe_mass = 1",
         "stand.frame_mass = 1: unknown key; check the spelling; the keys here are: "
         "frame_damping_n_s_per_m, frame_mass_kg, frame_stiffness_n_per_m, gravity_m_per_s2, "
         "pendulum_damping_n_m_s, pendulum_mass_kg"),
        ("duration_s = 4", "duration_s = 4\nrate = 5", "acquisition.rate = 5: unknown key"),
        ('name = "table"\nrole = "table"', 'name = "table"\nrole = "table"\ngain = 2',
         "acquisition.channels[0].gain = 2: unknown key"),
        ("seed = 1", "seed = 1\nsed = 2", "acquisition.virtual.sed = 2: unknown key"),
        ("steady_window_s = 2.0", "steady_window_s = 2.0\nwindow = 2",
         "processing.window = 2: unknown key"),
        ('id = "l020"', 'id = "l020"\nlenght_m = 0.02',
         "runs[1].lenght_m = 0.02: unknown key; check the spelling; the keys here are: "
         "activation_s, change_duration_s, change_s, columns, damping_change, drift, "
         "duration_s, excitation_hz, expected_note, expected_peak_m_s2, id, "
         "identify_high_hz, identify_low_hz, label, length_m, note, pendulum, policy, "
         "reference, sample_rate_hz, source, steady_window_s, stiffness_change, "
         "table_accel_amplitude_m_per_s2, time_column, units, update_s, window_s"),
    ],
)  # fmt: skip
def test_unknown_keys_are_rejected(tmp_path: Path, old: str, new: str, message: str) -> None:
    assert old in CAMPAIGN_TOML
    assert error(tmp_path, CAMPAIGN_TOML.replace(old, new, 1)).startswith(message)


def test_unknown_top_level_table_and_study_key(tmp_path: Path) -> None:
    assert error(tmp_path, CAMPAIGN_TOML + "\n[extra]\nx = 1\n") == (
        "extra = {'x': 1}: unknown key; check the spelling; the keys here are: acquisition, "
        "campaign, processing, runs, stand, studies"
    )
    study = (
        '\n[[studies]]\nkind = "activation"\nlength_m = 0.02\nexcitation_hz = 5.0\n'
        "activation_s = [0.0]\nduration_s = 9.0\nrepeat = 2\n"
    )
    assert error(tmp_path, CAMPAIGN_TOML + study).startswith(
        "studies[0].repeat = 2: unknown key; check the spelling; the keys here are: activation_s"
    )


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("sample_rate_hz = 1000", "sample_rate_hz = -5",
         "acquisition.sample_rate_hz = -5.0: must be greater than 0; use a larger value"),
        ("sample_rate_hz = 1000", 'sample_rate_hz = "fast"',
         "acquisition.sample_rate_hz = 'fast': must be a finite number; write a plain number "
         "such as 0.05"),
        ("duration_s = 4", "duration_s = true",
         "acquisition.duration_s = True: must be a finite number; write a plain number"),
        ('name = "frame"\nrole = "frame"', 'name = "frame"\nrole = "frme"',
         "acquisition.channels[1].role = 'frme': must be one of table, frame, pendulum, length, "
         "other; pick one of those"),
        ('name = "frame"', 'name = "table"',
         "acquisition.channels[1].name = 'table': must be unique and not 'time_s'; give every "
         "channel its own name"),
        ("steady_window_s = 2.0", "steady_window_s = 2.0\nsettling_band = 1.5",
         "processing.settling_band = 1.5: must be less than 1; use a smaller value"),
        ('reference = "ref"', 'reference = "nope"',
         "runs[1].reference = 'nope': must name another run of this campaign; use one of: "
         "l020, ref"),
        ('reference = "ref"', 'reference = "ref"\ncolumns = { tabel = "x" }',
         "runs[1].columns.tabel = 'x': names no declared channel; use one of: frame, table"),
        ('reference = "ref"', 'reference = "ref"\nunits = { frame = 5 }',
         "runs[1].units = {'frame': 5}: must be an inline table of strings; e.g. "
         '{ frame = "g" }'),
        ('backend = "virtual"', 'backend = "daqmx"',
         "acquisition.channels[0].physical_channel = None: is required for the daqmx backend; "
         'add physical_channel = ... to this channel, or use backend = "virtual"'),
        ("frame_mass_kg = 0.7\n", "",
         "stand.frame_mass_kg is missing: it is required; add frame_mass_kg = <number> under "
         "[stand]"),
        ('reference = "ref"', 'reference = "nope"',
         "runs[1].reference = 'nope': must name another run of this campaign; use one of: "
         "l020, ref"),
    ],
)  # fmt: skip
def test_errors_name_key_value_rule_and_fix(
    tmp_path: Path, old: str, new: str, message: str
) -> None:
    assert old in CAMPAIGN_TOML
    assert error(tmp_path, CAMPAIGN_TOML.replace(old, new, 1)).startswith(message)


def test_missing_tables(tmp_path: Path) -> None:
    no_campaign = CAMPAIGN_TOML.split("[stand]")[1]
    assert error(tmp_path, "[stand]" + no_campaign) == (
        "campaign is missing: it is required; add a [campaign] table"
    )
    no_runs = CAMPAIGN_TOML.split("[[runs]]")[0]
    assert error(tmp_path, no_runs) == "runs is missing: it is required; add [[runs]] blocks"


@pytest.mark.parametrize(
    ("key", "old", "bad"),
    [
        ("campaign.id", 'id = "demo"', "../demo"),
        ("campaign.id", 'id = "demo"', "a/b"),
        ("campaign.id", 'id = "demo"', ".."),
        ("runs[1].id", 'id = "l020"', "a/b"),
        ("runs[1].id", 'id = "l020"', "../l020"),
        ("runs[1].id", 'id = "l020"', "L020"),
        ("acquisition.channels[0].name", 'name = "table"', "tab le"),
        ("runs[1].reference", 'reference = "ref"', "../ref"),
    ],
)
def test_ids_that_could_escape_folders_are_rejected(
    tmp_path: Path, key: str, old: str, bad: str
) -> None:
    text = CAMPAIGN_TOML.replace(old, old.split("=")[0] + f'= "{bad}"', 1)
    assert error(tmp_path, text) == (
        f"{key} = {bad!r}: must match [a-z0-9][a-z0-9_-]* (it names folders and files); use "
        "lower-case letters, digits, '-' and '_' only (no '/', '..', spaces)"
    )


@pytest.mark.parametrize("bad", ["../x", "a/b", "..", "", "x.y", "X", "-a", 5])
def test_validate_id_and_layout_refuse_unsafe_ids(tmp_path: Path, bad: object) -> None:
    with pytest.raises(ConfigError, match="is not a valid id"):
        validate_id(bad)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="is not a valid id"):
        Layout(tmp_path).raw_run("demo", bad)  # type: ignore[arg-type]


def test_unreadable_files(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"missing\.toml: campaign file not found$"):
        load_campaign(tmp_path / "missing.toml")
    broken = write_campaign(tmp_path, CAMPAIGN_TOML + "\n[[runs]\n", "broken")
    with pytest.raises(ConfigError, match=r"broken\.toml: not valid TOML \(Expected"):
        load_campaign(broken)


def test_resolve_campaign_by_id_or_path(tmp_path: Path) -> None:
    path = write_campaign(tmp_path)
    assert resolve_campaign("demo", tmp_path) == tmp_path / "campaigns" / "demo.toml"
    assert resolve_campaign(str(path), tmp_path) == path
    with pytest.raises(ConfigError, match=r"campaign 'nope' not found"):
        resolve_campaign("nope", tmp_path)
    with pytest.raises(ConfigError, match="is not a valid id"):
        resolve_campaign("../demo", tmp_path)


def test_sha256_follows_the_bytes(tmp_path: Path) -> None:
    a = load(tmp_path / "a", CAMPAIGN_TOML)
    b = load(tmp_path / "b", CAMPAIGN_TOML + "\n# a comment\n")
    assert a.sha256 != b.sha256
    assert a.sha256 == load(tmp_path / "c", textwrap.dedent(CAMPAIGN_TOML)).sha256


def test_a_run_without_a_damper_setting_is_foreign_data(tmp_path: Path) -> None:
    text = CAMPAIGN_TOML.replace('label = "l = 2 cm"\nlength_m = 0.02\n', "")
    run = load_campaign(write_campaign(tmp_path, text)).run("l020")
    assert run.length_m is None and not run.has_damper_setting


def test_a_misspelt_required_key_is_pointed_at(tmp_path: Path) -> None:
    text = CAMPAIGN_TOML.replace("frame_mass_kg = 0.7", "frame_mas_kg = 0.7")
    with pytest.raises(ConfigError) as err:
        load_campaign(write_campaign(tmp_path, text))
    assert str(err.value).endswith(
        "stand.frame_mass_kg is missing: it is required; add frame_mass_kg = <number> under "
        "[stand] (is stand.frame_mas_kg a misspelling of it?)"
    )


FOREIGN_TOML = """\
[campaign]
id = "foreign"
title = "Recordings made elsewhere"

[[runs]]
id = "without"
source = "a.csv"
columns = { frame = "Acceleration" }
units = { frame = "m/s^2" }

[[runs]]
id = "with"
reference = "without"
source = "b.csv"
columns = { frame = "With TMD", extra = "Other" }
"""


def test_foreign_recordings_need_neither_stand_nor_acquisition(tmp_path: Path) -> None:
    campaign = load_campaign(write_campaign(tmp_path, FOREIGN_TOML, "foreign"))
    assert campaign.stand is None and not campaign.simulates
    assert not campaign.acquisition.declared
    assert campaign.acquisition.backend is None and campaign.acquisition.sample_rate_hz is None
    assert [(c.name, c.role) for c in campaign.acquisition.channels] == [
        ("frame", "frame"),
        ("extra", "other"),
    ]
    assert campaign.run("with").source == (tmp_path / "campaigns" / "b.csv").resolve()


def test_a_foreign_campaign_cannot_record_or_run_studies(tmp_path: Path) -> None:
    no_source = FOREIGN_TOML.replace('source = "b.csv"\n', "")
    assert error(tmp_path, no_source) == (
        "runs[1].source is missing: run 'with' has no recording to ingest and the campaign has "
        'no [acquisition] to record it with; add source = "<file>" (relative to the campaign '
        "file), or an [acquisition] table"
    )
    no_channels = (
        FOREIGN_TOML.replace('columns = { frame = "Acceleration" }\n', "")
        .replace('columns = { frame = "With TMD", extra = "Other" }\n', "")
        .replace('units = { frame = "m/s^2" }\n', "")
    )
    assert error(tmp_path / "b", no_channels).startswith("no channels: a campaign declares")
    bad_name = FOREIGN_TOML.replace("extra =", '"Bad Name" =')
    assert "a channel name must match" in error(tmp_path / "c", bad_name)


def test_the_virtual_stand_needs_a_stand(tmp_path: Path) -> None:
    text = CAMPAIGN_TOML.replace(STAND_TOML, "")
    message = error(tmp_path, text)
    assert message.startswith("stand is missing: the virtual stand simulates the runs it records")
    assert "(ref, l020)" in message


def test_every_missing_key_is_reported_at_once(tmp_path: Path) -> None:
    text = CAMPAIGN_TOML.replace("frame_mass_kg = 0.7\n", "").replace(
        "pendulum_mass_kg = 0.1\n", "frame_mass = 0.7\n"
    )
    text = text.replace("sample_rate_hz = 1000\n", "").replace('id = "l020"\n', "")
    message = error(tmp_path, text)
    assert message.startswith("4 problems: (1) stand.frame_mass_kg is missing")
    # the misspelt key is proposed once, for the key it is closest to, and never a key present
    assert "(is stand.frame_mass a misspelling of it?)" in message
    assert message.count("misspelling") == 1
    assert "frame_stiffness_n_per_m a misspelling" not in message
    assert "(3) acquisition.sample_rate_hz is missing" in message
    assert "(4) runs[1].id is missing" in message


def test_a_hint_never_proposes_a_key_that_is_present(tmp_path: Path) -> None:
    text = CAMPAIGN_TOML.replace("pendulum_mass_kg = 0.1\n", "")
    assert error(tmp_path, text) == (
        "stand.pendulum_mass_kg is missing: it is required; add pendulum_mass_kg = <number> "
        "under [stand]"
    )


def test_expected_values_of_a_run(tmp_path: Path) -> None:
    text = CAMPAIGN_TOML.replace(
        'reference = "ref"', 'reference = "ref"\nexpected_peak_m_s2 = 1.9\nexpected_note = "paper"'
    )
    run = load(tmp_path, text).run("l020")
    assert run.expected_peak_m_s2 == 1.9 and run.expected_note == "paper"
    bad = text.replace("expected_peak_m_s2 = 1.9", "expected_peak_m_s2 = -1")
    message = error(tmp_path / "b", bad)
    assert message.startswith("runs[1].expected_peak_m_s2 = -1.0: must be greater")


def test_channels_declared_for_recordings_made_elsewhere_need_no_rate_or_duration(
    tmp_path: Path,
) -> None:
    """[[acquisition.channels]] of a campaign whose runs all have a source (a sensitivity, a
    DC coupling to state): no sample rate or duration is asked for; a run aptmd would record
    still needs both."""
    text = """
[campaign]
id = "lab"

[[acquisition.channels]]
name = "frame"
role = "frame"
coupling = "dc"

[[runs]]
id = "shock"
source = "shock.csv"
columns = { frame = "a" }
"""
    campaign = load_campaign(write_campaign(tmp_path, text, "lab"))
    assert campaign.acquisition.sample_rate_hz is None
    assert campaign.acquisition.channels[0].coupling == "dc"
    recorded = text + '\n[[runs]]\nid = "ref"\npendulum = "absent"\nexcitation_hz = 5.0\n'
    with pytest.raises(ConfigError, match=r"acquisition\.sample_rate_hz is missing"):
        load_campaign(write_campaign(tmp_path, recorded, "lab"))
