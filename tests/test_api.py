"""pipeline.open_campaign: a campaign's runs, signals, tables and reports for notebooks, with the
command line's errors."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from conftest import STAND_TOML
from test_report_fixtures import store  # noqa: F401

import pipeline
from pipeline.errors import AptmdError, ConfigError, DataError
from pipeline.store import read_raw_run, read_table


def test_open_by_id_or_path_gives_the_runs_in_order(store) -> None:  # noqa: F811
    campaign, layout = store
    by_id = pipeline.open_campaign(campaign.id, root=layout.root)
    by_path = pipeline.open_campaign(campaign.path)  # root: above campaigns/
    for camp in (by_id, by_path):
        assert camp.id == campaign.id and camp.layout.root == layout.root
        assert list(camp) == [r.id for r in campaign.runs] == [r.id for r in camp.runs]
        assert camp["l020"].length_m == 0.02 and camp["ref"].config.pendulum == "absent"


def test_raw_and_simulated_signals_are_dataframes_with_their_metadata(store) -> None:  # noqa: F811
    campaign, layout = store
    run = pipeline.open_campaign(campaign.id, root=layout.root).run("l020")
    stored = read_raw_run(layout.raw_run(campaign.id, "l020"))
    raw = run.raw
    assert isinstance(raw, pd.DataFrame) and raw.index.name == "time_s"
    np.testing.assert_array_equal(raw.index.to_numpy(), stored.time_s)
    np.testing.assert_array_equal(raw["frame"].to_numpy(), stored.channels["frame"])
    assert raw.attrs["aptmd"] == stored.meta
    assert raw.attrs["channels"]["frame"]["role"] == "frame"
    sim = run.simulated
    assert {"table", "frame", "x_m", "phi_rad"} <= set(sim.columns)
    assert sim.attrs["aptmd"]


def test_tables_and_reports(store) -> None:  # noqa: F811
    campaign, layout = store
    camp = pipeline.open_campaign(campaign.id, root=layout.root)
    pd.testing.assert_frame_equal(camp.metrics, read_table(layout.metrics(campaign.id)))
    pd.testing.assert_frame_equal(camp.errors, read_table(layout.errors(campaign.id)))
    rows = camp.run("l020").metrics
    assert set(rows["run"]) == {"l020"} and set(rows["channel"]) == {"table", "frame"}
    assert camp.fitted is None
    assert camp.report_paths == {}
    html = layout.report_html(campaign.id)
    html.parent.mkdir(parents=True, exist_ok=True)
    html.write_text("<html></html>")
    assert camp.report_paths == {"html": html}


def test_missing_pieces_are_the_clis_errors(
    store,  # noqa: F811
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    campaign, layout = store
    layout.clean_run(campaign.id, "l020").unlink(missing_ok=True)
    camp = pipeline.open_campaign(campaign.id, root=layout.root)
    with pytest.raises(DataError, match=r"no cleaned run yet; run `aptmd process demo` first"):
        _ = camp.run("l020").clean
    with pytest.raises(ConfigError, match=r"no run 'nope' in this campaign \(runs: ref, l020\)"):
        _ = camp["nope"]
    tmp_path = tmp_path_factory.mktemp("empty-root")
    with pytest.raises(ConfigError, match="campaign 'absent' not found"):
        pipeline.open_campaign("absent", root=tmp_path)
    with pytest.raises(ConfigError, match="is not a valid id"):
        pipeline.open_campaign("../x", root=tmp_path)
    empty = pipeline.open_campaign(campaign.path, root=tmp_path)  # a root with no data yet
    with pytest.raises(DataError, match=r"no raw run yet; run `aptmd acquire demo` first"):
        _ = empty.run("ref").raw
    with pytest.raises(AptmdError, match="no metrics table yet"):
        _ = empty.metrics


def test_simulated_on_a_campaign_that_simulates_nothing_says_so(tmp_path) -> None:
    """Without [stand] `aptmd simulate` cannot run, and a foreign run has no matching case: the
    error says so instead of sending the user to `aptmd simulate` first."""
    (tmp_path / "campaigns").mkdir()
    path = tmp_path / "campaigns" / "lab.toml"
    path.write_text(
        '[campaign]\nid = "lab"\n\n[[runs]]\nid = "shock"\nsource = "shock.lvm"\n'
        'columns = { frame = "acc" }\n'
    )
    camp = pipeline.open_campaign("lab", root=tmp_path)
    with pytest.raises(ConfigError) as err:
        _ = camp["shock"].simulated
    message = str(err.value)
    assert "the campaign has no [stand], so it simulates nothing" in message
    assert "docs/model.md" in message and "run `aptmd simulate" not in message
    path.write_text(path.read_text().replace("[[runs]]", STAND_TOML + "\n[[runs]]"))
    camp = pipeline.open_campaign("lab", root=tmp_path)
    with pytest.raises(ConfigError, match=r"run 'shock' has no damper setting .* no matching"):
        _ = camp["shock"].simulated
