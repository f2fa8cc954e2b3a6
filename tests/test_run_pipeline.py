"""`aptmd run`: end to end from an empty folder, incremental, locked, parallel, checkable."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import CAMPAIGN_TOML, write_campaign
from typer.testing import CliRunner

from pipeline.cli import app
from pipeline.layout import Layout
from pipeline.stages.run import campaign_lock
from pipeline.store import read_raw_run, write_run

pytestmark = pytest.mark.slow
runner = CliRunner()


def aptmd(root: Path, *args: str) -> tuple[int, str, str]:
    result = runner.invoke(app, ["--root", str(root), *args])
    return result.exit_code, result.stdout, result.stderr


def run_json(root: Path, *args: str) -> dict:
    code, out, err = aptmd(root, "run", "--json", *args)
    assert code == 0, err
    return json.loads(out)


def statuses(summary: dict, campaign: str = "demo") -> dict[str, str]:
    doc = next(c for c in summary["campaigns"] if c["id"] == campaign)
    return {s["key"]: s["status"] for s in doc["steps"]}


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One campaign taken from an empty folder to its reports (shared: it takes seconds)."""
    root = tmp_path_factory.mktemp("built")
    write_campaign(root)
    summary = run_json(root)
    assert summary["ok"], summary
    return root


def copy_root(src: Path, dst: Path) -> Path:
    import shutil

    shutil.copytree(src, dst, symlinks=True)
    return dst


def test_end_to_end_from_an_empty_folder(built: Path) -> None:
    layout = Layout(built)
    for rid in ("ref", "l020"):
        assert read_raw_run(layout.raw_run("demo", rid)).meta["status"] == "complete"
        assert layout.sim_run("demo", rid).exists()
        assert layout.clean_run("demo", rid).exists()
    assert layout.metrics("demo").exists()
    assert layout.report_html("demo").stat().st_size > 10_000
    assert layout.report_pdf("demo").read_bytes().startswith(b"%PDF")


def test_a_rerun_with_no_change_skips_everything(built: Path, tmp_path: Path) -> None:
    root = copy_root(built, tmp_path / "r")
    summary = run_json(root)
    steps = statuses(summary)
    assert steps and set(steps.values()) == {"skipped"}, steps
    code, out, _ = aptmd(root, "run")
    assert code == 0
    assert "up to date" in out and "report.pdf" in out
    assert f"demo: {len(steps)} skipped\n" in out
    assert out.endswith("report.pdf\n")  # the report paths come last
    assert runner.invoke(app, ["--root", str(root), "-q", "run"]).output == ""  # only errors


def test_temporary_files_of_a_killed_run_are_removed_by_the_next(
    built: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """SIGKILL or a power cut while a step writes leaves its hidden temporary file (hundreds of
    MB for a long run). The next `aptmd run` removes those untouched for ten minutes, and
    leaves the recent ones (a writer may still be at them) and everything else."""
    import logging
    import os
    import time

    root = copy_root(built, tmp_path / "r")
    layout = Layout(root)
    old = time.time() - 3600
    stale = [
        layout.sim_run("demo", "l020").with_name(".l020.parquet.k1ll3d.tmp"),
        layout.raw_dir("demo") / ".ref.parquet.p0wer.tmp",
        layout.reports_dir("demo") / ".report.pdf.cut.tmp",
    ]
    fresh = layout.clean_run("demo", "ref").with_name(".ref.parquet.writing.tmp")
    for path in [*stale, fresh]:
        path.write_bytes(b"x" * 1000)
    for path in stale:
        os.utime(path, (old, old))
    kept = sorted(p for p in root.rglob("*") if p.is_file() and p not in stale)
    with caplog.at_level(logging.INFO, logger="aptmd.run"):
        assert set(statuses(run_json(root)).values()) == {"skipped"}
    assert sorted(p for p in root.rglob("*") if p.is_file() and p.name != "manifest.json") == [
        p for p in kept if p.name != "manifest.json"
    ]
    assert not any(p.exists() for p in stale) and fresh.exists()
    assert "removed 1 temporary file(s) of 0.0 MB left by a killed process" in caplog.text


def test_a_changed_raw_run_redoes_only_what_depends_on_it(built: Path, tmp_path: Path) -> None:
    root = copy_root(built, tmp_path / "r")
    layout = Layout(root)
    path = layout.raw_run("demo", "l020")
    raw = read_raw_run(path)
    changed = {k: v * 1.01 for k, v in raw.channels.items()}
    write_run(path, raw.time_s, changed, raw.channel_meta, raw.meta, replace=True)
    steps = statuses(run_json(root))
    assert steps["simulate/l020"] == "done"
    assert steps["simulate/ref"] == "skipped"
    assert steps["process"] == "done" and steps["clean/l020"] == "done"
    assert steps["clean/ref"] == "skipped"
    assert steps["figures/l020"] == "done" and steps["figures/ref"] == "skipped"
    assert steps["campaign-figures"] == "done" and steps["report"] == "done"


def test_the_report_from_kept_figures_is_the_one_aptmd_report_draws(
    built: Path, tmp_path: Path
) -> None:
    """`aptmd run` draws each run's figures in a step of its own and the report step assembles
    them; `aptmd report` draws them itself: the same bytes."""
    root = copy_root(built, tmp_path / "r")
    layout = Layout(root)
    assert layout.run_figures("demo", "l020").exists()
    made = [p.read_bytes() for p in (layout.report_html("demo"), layout.report_pdf("demo"))]
    code, _, err = aptmd(root, "report", "demo")
    assert code == 0, err
    assert [p.read_bytes() for p in (layout.report_html("demo"), layout.report_pdf("demo"))] == made


def test_a_damaged_or_edited_kept_figure_is_drawn_again(built: Path, tmp_path: Path) -> None:
    """By its step, which finds its output is not what it wrote; and by ``aptmd report``, which
    draws the figures with the same functions before it renders."""
    from pipeline.config import load_campaign
    from pipeline.stages.report import report_campaign

    root = copy_root(built, tmp_path / "r")
    layout = Layout(root)
    html = layout.report_html("demo").read_bytes()
    kept = layout.run_figures("demo", "l020") / "figures.json"
    drawn = kept.read_bytes()
    kept.write_bytes(b"not JSON")
    layout.report_html("demo").unlink()
    steps = statuses(run_json(root))
    assert steps["figures/l020"] == "done" and kept.read_bytes() == drawn
    assert steps["report"] == "done" and layout.report_html("demo").read_bytes() == html
    kept.write_bytes(b"not JSON")
    campaign = load_campaign(root / "campaigns" / "demo.toml")
    report_campaign(campaign, layout, formats="html")
    assert kept.read_bytes() == drawn
    assert layout.report_html("demo").read_bytes() == html
    svg = layout.run_figures("demo", "l020") / "time_history.svg"  # edited by hand
    svg.write_bytes(svg.read_bytes().replace(b"</svg>", b"<!-- edited --></svg>"))
    steps = statuses(run_json(root))  # drawn again as it was: the report has nothing new
    assert steps["figures/l020"] == "done" and steps["report"] == "skipped"
    assert svg.read_bytes().count(b"edited") == 0
    assert layout.report_html("demo").read_bytes() == html


def test_a_processing_key_change_reprocesses_without_resimulating(
    built: Path, tmp_path: Path
) -> None:
    root = copy_root(built, tmp_path / "r")
    write_campaign(root, CAMPAIGN_TOML.replace("steady_window_s = 2.0", SETTLING_BAND_CHANGED))
    steps = statuses(run_json(root))
    assert steps["simulate/ref"] == steps["simulate/l020"] == "skipped"
    assert steps["clean/ref"] == steps["process"] == steps["report"] == "done"


def test_a_cleaning_key_change_resimulates_the_measured_drives(built: Path, tmp_path: Path) -> None:
    """The matching case is driven by the table channel cleaned as the clean step cleans it:
    the steady window (whose probe decides the filter and the DC offset) changes it, and a
    fresh run from the same files must give what the incremental one gives."""
    root = copy_root(built, tmp_path / "r")
    write_campaign(root, CAMPAIGN_TOML.replace("steady_window_s = 2.0", "steady_window_s = 1.5"))
    steps = statuses(run_json(root))
    assert steps["simulate/ref"] == steps["simulate/l020"] == "done"
    code, _, err = aptmd(root, "run", "--check")
    assert code == 0, err


SETTLING_BAND_CHANGED = "steady_window_s = 2.0\nsettling_band = 0.1"
"""A processing key that only the measurements read (not the cleaning)."""


def test_a_stand_parameter_change_resimulates_every_run(built: Path, tmp_path: Path) -> None:
    root = copy_root(built, tmp_path / "r")
    write_campaign(root, CAMPAIGN_TOML.replace("1.759292", "2.0"))
    steps = statuses(run_json(root))
    assert steps["simulate/ref"] == steps["simulate/l020"] == "done"
    assert "acquire/ref" not in steps  # raw runs are never re-recorded


def test_force_redoes_everything_but_recording(built: Path, tmp_path: Path) -> None:
    root = copy_root(built, tmp_path / "r")
    steps = statuses(run_json(root, "--force"))
    assert {k: v for k, v in steps.items() if v != "done"} == {}
    assert not any(k.startswith("acquire") for k in steps)


def test_the_run_announces_its_steps_before_any_ends(built: Path, tmp_path: Path) -> None:
    """What the progress bar counts: every step of the graph is announced once, before the
    first ends; each then ends once (done here, as everything is forced)."""
    from pipeline.stages.run import StepResult, run_pipeline

    root = copy_root(built, tmp_path / "r")
    announced: list[int] = []
    ended: list[str] = []

    def on_step(cid: str, item: StepResult) -> None:
        assert announced, "a step ended before the steps were announced"
        ended.append(item.key)

    results = run_pipeline([root / "campaigns" / "demo.toml"], root, force=True,
                           on_step=on_step, on_plan=announced.append)  # fmt: skip
    assert [r.status for r in results] == ["ok"]
    assert announced == [len(ended)] and len(set(ended)) == len(ended)
    assert {k.split("/")[0] for k in ended} == {
        "clean", "simulate", "figures", "process", "campaign-figures", "report"
    }  # fmt: skip
    assert ended[-1] == "report"


def test_the_tables_and_figures_start_as_soon_as_what_they_need_has_ended(
    built: Path, tmp_path: Path
) -> None:
    """A run's figures are planned once its clean and simulate steps have ended, behind the
    steps waiting already; the campaign tables once every derive step has ended, and the
    campaign figures once the tables are written, each ahead of the run figures still waiting
    (they are the longer steps, and the report needs them all)."""
    root = copy_root(built, tmp_path / "r")
    doc = run_json(root, "--force")["campaigns"][0]
    order = [s["key"] for s in doc["steps"] if s["status"] == "done"]
    kinds = [k.split("/")[0] for k in order]
    tables = kinds.index("process")
    assert {"clean", "simulate"} <= set(kinds[:tables]) <= {"clean", "simulate", "studies"}
    assert kinds[tables + 1] == "campaign-figures"
    assert set(kinds[tables + 2 : -1]) == {"figures"} and order[-1] == "report"
    assert kinds.count("figures") == kinds.count("clean")


def test_kept_figures_are_svg_files_the_report_embeds_and_follow_the_tables(
    built: Path, tmp_path: Path
) -> None:
    """The figure steps keep SVG files with a JSON description under processed/<id>/figures/;
    the report embeds them. Changed tables redraw the campaign figures (their step reads
    them); a damaged description is not used."""
    from pipeline.config import load_campaign
    from pipeline.report.figure_files import read_campaign_figures

    root = copy_root(built, tmp_path / "r")
    layout = Layout(root)
    campaign = load_campaign(root / "campaigns" / "demo.toml")
    kept = read_campaign_figures(campaign, layout)
    assert kept is not None and kept.spectra is not None and kept.length is not None
    svg = layout.campaign_figures("demo") / "spectra.svg"
    assert svg.read_text(encoding="utf-8") == kept.spectra.svg
    assert kept.spectra.svg in layout.report_html("demo").read_text(encoding="utf-8")
    assert not list(root.rglob("*.pickle"))

    metrics = layout.metrics("demo")
    made = metrics.read_bytes()
    metrics.write_bytes(made + b"\n")  # edited by hand: not what the process step wrote
    steps = statuses(run_json(root))
    assert steps["process"] == "done" and metrics.read_bytes() == made  # made again
    assert steps["campaign-figures"] == "skipped"  # its input is what it was drawn from
    (layout.campaign_figures("demo") / "figures.json").write_bytes(b"not JSON")
    assert read_campaign_figures(campaign, layout) is None


def test_a_failing_campaign_does_not_stop_the_others(built: Path, tmp_path: Path) -> None:
    root = copy_root(built, tmp_path / "r")
    bad = CAMPAIGN_TOML.replace('id = "demo"', 'id = "broken"').replace(
        'reference = "ref"\n', 'reference = "ref"\nsource = "missing.csv"\n'
    )
    write_campaign(root, bad, name="broken")
    code, out, _err = aptmd(root, "run", "--json")
    assert code == 1
    summary = json.loads(out)
    by_id = {c["id"]: c for c in summary["campaigns"]}
    assert by_id["broken"]["status"] == "failed"
    assert "missing.csv" in by_id["broken"]["error"]
    assert by_id["demo"]["status"] == "ok"


def test_a_held_lock_gives_one_clear_error(built: Path, tmp_path: Path) -> None:
    root = copy_root(built, tmp_path / "r")
    with campaign_lock(Layout(root), "demo", wait_s=0):
        code, _, err = aptmd(root, "run", "demo")
    assert code == 1
    assert "being processed by another aptmd process" in err
    assert "Traceback" not in err


def test_two_concurrent_runs_on_one_campaign(tmp_path: Path) -> None:
    root = tmp_path / "r"
    write_campaign(root)
    cmd = [
        sys.executable,
        "-m",
        "pipeline.cli",
        "--root",
        str(root),
        "run",
        "--wait",
        "120",
        "--json",
    ]
    procs = [
        subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for _ in range(2)
    ]
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    docs = [json.loads(out) for out, _ in outs]
    acquired = [k for d in docs for k, v in statuses(d).items() if k.startswith("acquire")]
    assert sorted(acquired) == ["acquire/l020", "acquire/ref"]  # each run recorded once


RECORD, DERIVE = {"acquire", "ingest", "recover"}, {"simulate", "clean"}


def needs(later: str, earlier: str) -> bool:
    """Whether step ``later`` needs step ``earlier`` to have ended (keys ``kind[/run]``)."""
    kind, _, run = later.partition("/")
    first, _, first_run = earlier.partition("/")
    if kind == "report":
        return first != "report"
    if first in RECORD:  # a recording is read by its own run's steps and the campaign's
        if kind in RECORD or kind == "studies":
            return False
        return not run or run == first_run
    if kind == "figures":
        return first in ("clean", "simulate") and first_run == run
    if kind == "process":
        return first in DERIVE
    if kind == "campaign-figures":
        return first == "process"
    return False


def assert_steps_in_order(steps: list[dict], serial: bool) -> None:
    """The summary's timeline: every step that ran says when it began (from the start of the
    run), no step starts before those it needs have ended, and a serial run overlaps
    nothing."""
    done = [s for s in steps if s["status"] == "done"]
    assert done and all(s["started_s"] is not None and s["started_s"] >= 0 for s in done)
    assert all(s["started_s"] is None for s in steps if s["status"] != "done")
    slack = 0.005  # rounding of the times to the millisecond
    for a in done:
        for b in done:
            if needs(b["key"], a["key"]) or (serial and a["started_s"] < b["started_s"]):
                assert a["started_s"] + a["seconds"] <= b["started_s"] + slack, (a, b)


def test_jobs_2_gives_the_same_files_as_serial(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")  # pins the recorded start times
    roots = [tmp_path / "serial", tmp_path / "parallel"]
    for root, jobs in zip(roots, ("1", "2"), strict=True):
        write_campaign(root)
        summary = run_json(root, "--jobs", jobs)
        assert summary["ok"]
        assert_steps_in_order(summary["campaigns"][0]["steps"], serial=jobs == "1")
    a, b = (Layout(r) for r in roots)
    for rid in ("ref", "l020"):
        assert a.raw_run("demo", rid).read_bytes() == b.raw_run("demo", rid).read_bytes()
        assert a.sim_run("demo", rid).read_bytes() == b.sim_run("demo", rid).read_bytes()
    assert a.metrics("demo").read_bytes() == b.metrics("demo").read_bytes()
    assert a.report_html("demo").read_bytes() == b.report_html("demo").read_bytes()


KILLED_AFTER_ONE_STEP = """
import os, sys
from pathlib import Path
from pipeline.stages import run
run.SAVE_EVERY_S = 0.0
def on_step(cid, item):
    if item.status == "done":
        print(item.key, flush=True)
        os._exit(9)  # as the kernel kills a process: no clean-up, no finally
root = Path(sys.argv[1])
run.run_pipeline([root / "campaigns" / "demo.toml"], root, on_step=on_step)
"""


def test_a_killed_run_keeps_the_steps_it_finished(built: Path, tmp_path: Path) -> None:
    root = copy_root(built, tmp_path / "r")
    campaign = root / "campaigns" / "demo.toml"
    text = campaign.read_text()
    campaign.write_text(text.replace("steady_window_s = 2.0", SETTLING_BAND_CHANGED))
    killed = subprocess.run(
        [sys.executable, "-c", KILLED_AFTER_ONE_STEP, str(root)],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert killed.returncode == 9, killed.stderr
    finished = killed.stdout.strip()
    assert finished in ("clean/ref", "clean/l020")  # the wave of the changed processing key
    steps = statuses(run_json(root))
    other = "clean/l020" if finished == "clean/ref" else "clean/ref"
    assert steps[finished] == "skipped" and steps[other] == "done", steps


def test_check_passes_on_fresh_reports_and_fails_on_stale_ones(built: Path, tmp_path: Path) -> None:
    root = copy_root(built, tmp_path / "r")
    code, _out, err = aptmd(root, "run", "--check")
    assert code == 0, err
    html = Layout(root).report_html("demo")
    html.write_text(html.read_text().replace("Demo series", "Edited by hand"))
    code, _, err = aptmd(root, "run", "--check")
    assert code == 1
    assert f"Error: {html}: differs from what the data and code produce" in err


def test_check_accepts_a_pdf_drawn_otherwise_from_the_same_html(
    built: Path, tmp_path: Path
) -> None:
    import weasyprint

    from pipeline.report.render import pdf_source_id, print_html, render_pdf, source_id

    root = copy_root(built, tmp_path / "r")
    layout = Layout(root)
    html = layout.report_html("demo").read_text(encoding="utf-8")
    pdf = layout.report_pdf("demo")
    # as another machine's text libraries may draw it (here with a serif font), the same HTML
    other = weasyprint.HTML(string=print_html(html)).write_pdf(
        stylesheets=[weasyprint.CSS(string="* { font-family: serif !important; }")],
        pdf_identifier=source_id(html).encode("ascii"),
    )
    assert other != pdf.read_bytes() and pdf_source_id(other) == pdf_source_id(pdf.read_bytes())
    pdf.write_bytes(other)
    code, out, err = aptmd(root, "run", "--check")
    assert code == 0, err
    assert f"{pdf}: drawn from the same HTML report by other versions of WeasyPrint" in out
    # a PDF drawn from another HTML is stale, whatever renders it
    pdf.write_bytes(render_pdf(html.replace("Demo series", "Edited by hand")))
    code, _, err = aptmd(root, "run", "--check")
    assert code == 1
    assert f"Error: {pdf}: differs from what the data and code produce" in err


def test_dask_local_cluster_gives_the_same_results(built: Path, tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    root = tmp_path / "d"
    write_campaign(root)
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
    ) as cluster:
        summary = run_json(root, "--scheduler", cluster.scheduler_address)
    assert summary["ok"], summary
    a, b = Layout(built), Layout(root)
    assert a.metrics("demo").read_bytes() == b.metrics("demo").read_bytes()
    np.testing.assert_array_equal(
        read_raw_run(a.sim_run("demo", "l020")).channels["frame"],
        read_raw_run(b.sim_run("demo", "l020")).channels["frame"],
    )


def test_a_library_that_cannot_be_imported_does_not_stop_the_worker_preload() -> None:
    from pipeline.stages.worker_imports import LIBRARIES, preload

    assert preload(("json", "no_such_library_anywhere")) == ["no_such_library_anywhere"]
    assert "weasyprint" in LIBRARIES and "pipeline.stages.process" in LIBRARIES


def test_a_run_with_nothing_to_do_starts_no_worker(
    built: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A no-change `aptmd run --jobs 2` ends as quickly as a serial one: the pool (its fork
    server importing every library) is started by the first step that runs, and none does."""
    from pipeline.stages import run

    def no_pool(*args: object, **kwargs: object) -> None:
        raise AssertionError("a worker pool was started")

    monkeypatch.setattr(run._Pool, "submit", no_pool)
    root = copy_root(built, tmp_path / "r")
    results = run.run_pipeline([root / "campaigns" / "demo.toml"], root, jobs=2)
    assert [r.status for r in results] == ["ok"]
    assert {s.status for s in results[0].steps} == {"skipped"}


def test_the_main_process_does_not_preload_the_workers_libraries() -> None:
    """Entering the executor does not import the workers' libraries in the main process."""
    probe = (
        "import sys\n"
        "from pipeline.stages.run import executor\n"
        "with executor(2):\n"
        "    pass\n"
        "print(sorted(m for m in ('pipeline.stages.worker_imports', 'weasyprint', 'pandas')"
        " if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert out.stdout.strip() == "[]", out.stderr


def _alive(pid: int) -> bool:
    """Whether the process runs (a zombie that nobody reaps has ended)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


STEP_PROBE = """\
import os, time


def timed(name):
    began = time.time()
    time.sleep(0.2)
    return name, os.getpid(), began, time.time()
"""


def test_the_pool_runs_two_steps_at_once_in_worker_processes(tmp_path: Path) -> None:
    """`executor(2)`: steps go to two worker processes (never this one), two at a time."""
    (tmp_path / "probe_steps.py").write_text(STEP_PROBE)
    script = (
        "import json, os, sys\n"
        f"sys.path.insert(0, {str(tmp_path)!r})\n"
        "from probe_steps import timed\n"
        "from pipeline.stages.run import executor\n"
        "with executor(2) as (pool, places):\n"
        "    futures = [pool.submit(timed, f'r{i}') for i in range(6)]\n"
        "    out = [f.result() for f in futures]\n"
        "print(json.dumps({'main': os.getpid(), 'places': places, 'steps': out}))\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": str(tmp_path)})  # fmt: skip
    assert done.returncode == 0, done.stderr
    doc = json.loads(done.stdout)
    assert doc["places"] == 2 and sorted(r[0] for r in doc["steps"]) == [f"r{i}" for i in range(6)]
    pids = {r[1] for r in doc["steps"]}
    assert len(pids) == 2 and doc["main"] not in pids
    events = sorted([(r[2], 1) for r in doc["steps"]] + [(r[3], -1) for r in doc["steps"]])
    running = [sum(change for _, change in events[: i + 1]) for i in range(len(events))]
    assert max(running) == 2


def test_the_pool_falls_back_to_spawned_workers_where_there_is_no_fork_server(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Windows (the usual NI-DAQmx lab PC) has neither fork nor a fork server."""
    import multiprocessing

    from pipeline.stages.run import executor

    asked = []
    real = multiprocessing.get_context

    def context(method: str | None = None) -> object:
        asked.append(method)
        return real(method)

    monkeypatch.setattr(multiprocessing, "get_all_start_methods", lambda: ["spawn"])
    monkeypatch.setattr(multiprocessing, "get_context", context)
    with executor(jobs=2) as (pool, _):
        done = [pool.submit(repr, name).result() for name in ("a", "b")]
    assert done == ["'a'", "'b'"] and asked == ["spawn"]


def test_jobs_0_means_one_worker_per_core(
    built: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import os

    from pipeline.stages import run

    asked = {}

    def fake_pipeline(paths: list[Path], root: Path, **options: object) -> list:
        asked.update(options)
        return []

    monkeypatch.setattr(run, "run_pipeline", fake_pipeline)
    code, _, err = aptmd(copy_root(built, tmp_path / "r"), "run", "--jobs", "0")
    assert code == 0, err
    assert asked["jobs"] == os.cpu_count()


@pytest.mark.parametrize(
    ("signame", "status", "message"),
    [
        ("SIGINT", 130, "Error: interrupted"),
        ("SIGTERM", 143, "Error: terminated"),
        ("SIGHUP", 129, "Error: hangup (the terminal closed)"),
    ],
    ids=["ctrl-c", "systemctl stop", "terminal closed"],
)
def test_a_signal_stops_a_parallel_run_promptly_and_cleanly(
    built: Path, tmp_path: Path, signame: str, status: int, message: str
) -> None:
    """Ctrl-C (SIGINT to the terminal's process group), or SIGTERM to every process (as
    systemd stops a service), during `aptmd run --jobs 2`: one error line, exit 130 or 143, the
    queued steps cancelled, no worker left behind, no temporary file, the finished steps
    recorded; the next run completes."""
    import os
    import shutil
    import signal
    import time

    signum = getattr(signal, signame)

    root = copy_root(built, tmp_path / "r")
    for folder in ("processed", "reports"):  # the raw runs stay: everything else is to do
        shutil.rmtree(root / folder)
    cmd = [sys.executable, "-m", "pipeline.cli", "--root", str(root), "run"]
    proc = subprocess.Popen(
        [*cmd, "--jobs", "2"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group, as a terminal gives it
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        assert proc.stdout is not None
        for line in proc.stdout:  # interrupt once the first step is done
            if " done " in line:
                finished = line.split()[1]
                break
        os.killpg(proc.pid, signum)
        started = time.monotonic()
        _, err = proc.communicate(timeout=60)
    finally:  # a failed step of the test must not leave the run behind
        _kill_session(proc)
    assert proc.returncode == status and err.strip() == message, err  # no worker traceback
    assert time.monotonic() - started < 5  # about half a second here
    assert _group_ends(proc.pid, within_s=10)  # the whole group, workers included
    left = [p for p in root.rglob("*") if ".tmp" in p.name]
    assert not left, left
    manifest = json.loads(Layout(root).manifest("demo").read_text())
    assert finished in manifest["steps"], sorted(manifest["steps"])  # not redone next time
    done = subprocess.run([*cmd, "--json"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    steps = next(c for c in json.loads(done.stdout)["campaigns"] if c["id"] == "demo")["steps"]
    again = next(s for s in steps if s["key"] == finished)
    assert again["status"] == "skipped", (again, manifest["steps"][finished])


def _group_ends(pgid: int, within_s: float) -> bool:
    """Whether every process of the group has ended (and been reaped) within the time."""
    import os
    import time

    deadline = time.monotonic() + within_s
    while time.monotonic() < deadline:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.1)
    return False


def test_a_worker_killed_by_the_system_fails_the_run_with_a_clear_message(
    tmp_path: Path,
) -> None:
    """A worker process killed in the middle of a step (the out-of-memory killer, say): the run
    ends with exit status 1 and says what happened, no traceback; the next run completes."""
    import os
    import signal

    root = tmp_path / "r"
    longer = CAMPAIGN_TOML.replace("sample_rate_hz = 1000", "sample_rate_hz = 5000")
    longer = longer.replace("duration_s = 4", "duration_s = 60")
    more = "".join(
        f'\n[[runs]]\nid = "l0{cm}0"\nlength_m = 0.0{cm}\nexcitation_hz = 5.0\n' for cm in (3, 5)
    )
    write_campaign(root, longer + more)  # steps enough for the pool to get some
    assert aptmd(root, "acquire", "demo", "--yes")[0] == 0
    cmd = [sys.executable, "-m", "pipeline.cli", "--root", str(root), "run"]
    proc = subprocess.Popen(
        [*cmd, "--jobs", "2"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        os.kill(_busy_worker(proc.pid, within_s=60), signal.SIGKILL)
        _, err = proc.communicate(timeout=120)
    finally:  # a failed step of the test must not leave the run behind
        _kill_session(proc)
    assert proc.returncode == 1, err
    assert "a worker process died" in err and "Traceback" not in err
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr


def test_a_run_killed_outright_leaves_no_pool_process_behind(tmp_path: Path) -> None:
    """SIGKILL of the main process alone (the out-of-memory killer): the fork server and the
    workers end within seconds, a worker's step unwinding as on SIGTERM, instead of waiting
    forever for work that will never come (and holding hundreds of MB each)."""
    import contextlib
    import os
    import signal
    import time

    root = tmp_path / "r"
    longer = CAMPAIGN_TOML.replace("sample_rate_hz = 1000", "sample_rate_hz = 5000")
    write_campaign(root, longer.replace("duration_s = 4", "duration_s = 60"))
    assert aptmd(root, "acquire", "demo", "--yes")[0] == 0
    cmd = [sys.executable, "-m", "pipeline.cli", "--root", str(root), "run", "--jobs", "2"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)  # fmt: skip
    try:
        _busy_worker(proc.pid, within_s=60)
        os.kill(proc.pid, signal.SIGKILL)
        _, err = proc.communicate(timeout=60)  # the helpers hold the pipe until they end
        deadline = time.monotonic() + 20
        while _session_processes(proc.pid) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert _session_processes(proc.pid) == []
        # the resource tracker removes the pool's semaphores without a warning about them
        assert "leaked semaphore" not in err and "resource_tracker" not in err, err
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)


def _busy_worker(sid: int, within_s: float) -> int:
    """The pid of a pool worker of the session (a child of the fork server) once it is
    running a step: it has used 0.1 s of processor time since it was forked."""
    import time

    deadline = time.monotonic() + within_s
    while time.monotonic() < deadline:
        rows = _session_processes(sid)
        servers = {pid for pid, _, args in rows if "multiprocessing.forkserver" in args}
        for pid, ppid, _ in rows:
            if ppid in servers and _cpu_s(pid) >= 0.1:
                return pid
        time.sleep(0.01)
    raise AssertionError("no pool worker ran a step")


def _cpu_s(pid: int) -> float:
    """A process's processor time (user and system, its own since it was forked) in
    seconds; 0 once it has ended."""
    import os

    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _kill_session(proc: subprocess.Popen[str]) -> None:
    import os
    import signal

    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()


def _session_processes(sid: int) -> list[tuple[int, int, str]]:
    """(pid, parent pid, command line) of every process of the session, read from /proc (ps
    truncates command lines to the terminal width, COLUMNS, even when piped)."""
    rows = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
            args = (stat.parent / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:  # ended meanwhile
            continue
        if int(fields[3]) == sid:  # after the name: state, ppid, pgrp, session
            rows.append((int(stat.parent.name), int(fields[1]), args))
    return rows


def test_a_check_removes_the_scratch_roots_of_checks_killed_outright(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A SIGKILLed ``aptmd run --check`` left its scratch root (a regenerated copy of the
    campaign's processed files) in the temporary folder for good; the next check removes those
    whose process is gone, and nothing else."""
    import tempfile

    from pipeline.stages.check import check_reports

    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)  # fmt: skip
    dead = tmp / f"aptmd-check-{int(gone.stdout)}-abcd1234"
    (dead / "processed" / "demo" / "clean").mkdir(parents=True)
    (dead / "processed" / "demo" / "clean" / "ref.parquet").write_bytes(b"x" * 1000)
    live = tmp / f"aptmd-check-{os.getpid()}-abcd1234"  # a check running beside this one
    live.mkdir()
    other = tmp / "aptmd-check-notapid"  # not named by a check of this kind: left alone
    other.mkdir()
    made = []
    real = tempfile.TemporaryDirectory

    def scratch(*args: Any, **kwargs: Any) -> tempfile.TemporaryDirectory[str]:
        made.append(kwargs["prefix"])
        return real(*args, **kwargs)

    monkeypatch.setattr(tempfile, "TemporaryDirectory", scratch)
    assert check_reports([], tmp_path) == ([], [])
    assert not dead.exists() and live.is_dir() and other.is_dir()
    assert made == [f"aptmd-check-{os.getpid()}-"]
    assert sorted(p.name for p in tmp.iterdir()) == sorted([live.name, other.name])


CTRL_C_WHILE_THE_SERVER_IMPORTS = """
import builtins, os, signal
real = builtins.__import__

def importing(name, *args, **kwargs):
    if name == "scipy.integrate":  # one of the libraries the fork server preloads
        os.kill(os.getpid(), signal.SIGINT)
    return real(name, *args, **kwargs)

builtins.__import__ = importing
import pipeline.stages.worker_imports
"""


def test_ctrl_c_while_the_fork_server_imports_prints_no_traceback() -> None:
    """Ctrl-C reaches the whole process group of ``aptmd run --jobs 2``, the fork server
    included, which multiprocessing protects from it only after its preload: a Ctrl-C in the
    seconds of its imports printed a ``KeyboardInterrupt`` traceback on the terminal under
    the run's ``Error: interrupted``."""
    result = subprocess.run([sys.executable, "-c", CTRL_C_WHILE_THE_SERVER_IMPORTS],
                            capture_output=True, text=True, timeout=120)  # fmt: skip
    assert result.returncode == 0 and "Traceback" not in result.stderr, result.stderr


def test_a_scheduler_that_is_not_an_address_is_one_line(tmp_path: Path) -> None:
    """``--scheduler local`` (no port) ended in Dask's ``ValueError: missing port number in
    address 'local'`` traceback."""
    pytest.importorskip("distributed")
    write_campaign(tmp_path)
    result = CliRunner().invoke(app, ["--root", str(tmp_path), "run", "--scheduler", "local"])
    assert result.exit_code == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.output, result.output
    assert lines[0].startswith("Error: --scheduler 'local': not a Dask scheduler address (")
    assert "tcp://127.0.0.1:8786" in lines[0]
