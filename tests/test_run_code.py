"""`aptmd run` trusts a result only while the code that made it is the same: a copy of the
package is edited (a metric, a solver constant, a template string) and exactly the steps that
run the edited code are redone, and `aptmd run --check` fails first."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import write_campaign

from pipeline.code import closure, code_print

pytestmark = pytest.mark.slow
PACKAGE = Path(__file__).resolve().parents[1] / "pipeline"


def test_the_closure_follows_imports_inside_functions_and_not_unrelated_modules() -> None:
    simulate, _ = closure("pipeline.stages.simulate")
    process, libraries = closure("pipeline.stages.process")
    assert "pipeline.model.solve_lti" in simulate and "pipeline.signal.metrics" not in simulate
    assert "pipeline.adaptive.study" not in simulate  # a run's matching case: not the studies
    assert "pipeline.adaptive.study" in closure("pipeline.stages.studies")[0]
    assert "pipeline.signal.metrics" in process and "pipeline.model.solve_lti" not in process
    assert "pipeline.report.render" in closure("pipeline.stages.report")[0]
    assert "numpy" in libraries and "weasyprint" not in libraries
    assert code_print("pipeline.stages.simulate") != code_print("pipeline.stages.process")


class Copy:
    """A copy of the package and a campaign folder, run with ``python -m pipeline.cli``."""

    def __init__(self, tmp: Path) -> None:
        self.package = tmp / "pkg" / "pipeline"
        shutil.copytree(PACKAGE, self.package, ignore=shutil.ignore_patterns("__pycache__"))
        self.tmp = tmp  # the working folder: the one before PYTHONPATH on sys.path
        self.root = tmp / "root"
        write_campaign(self.root)
        self.env = {**os.environ, "PYTHONPATH": str(tmp / "pkg"), "SOURCE_DATE_EPOCH": "1700000000"}

    def aptmd(self, *args: str) -> subprocess.CompletedProcess[str]:
        cmd = [sys.executable, "-m", "pipeline.cli", "--root", str(self.root), *args]
        return subprocess.run(
            cmd, capture_output=True, text=True, env=self.env, cwd=self.tmp, timeout=300
        )

    def run(self) -> dict[str, str]:
        done = self.aptmd("run", "--json")
        assert done.returncode == 0, done.stderr
        (doc,) = json.loads(done.stdout)["campaigns"]
        return {s["key"]: s["status"] for s in doc["steps"]}

    def edit(self, relative: str, old: str, new: str) -> None:
        path = self.package / relative
        text = path.read_text(encoding="utf-8")
        assert text.count(old) == 1, (relative, old)
        path.write_text(text.replace(old, new), encoding="utf-8")


def redone(steps: dict[str, str]) -> set[str]:
    return {key for key, status in steps.items() if status == "done"}


def test_editing_the_code_redoes_exactly_the_steps_that_run_it(tmp_path: Path) -> None:
    copy = Copy(tmp_path)
    where = subprocess.run(
        [sys.executable, "-c", "import pipeline; print(pipeline.__file__)"],
        capture_output=True, text=True, env=copy.env, cwd=tmp_path, check=True,
    )  # fmt: skip
    assert Path(where.stdout.strip()).parent == copy.package  # the copy runs, not the project
    first = copy.run()
    assert "report" in redone(first)
    assert set(copy.run().values()) == {"skipped"}

    # a metric: the runs are measured again, nothing is simulated again
    copy.edit(
        "signal/metrics.py", "return float(np.max(np.abs(", "return 1.5 * float(np.max(np.abs("
    )
    checked = copy.aptmd("run", "--check")
    assert checked.returncode == 1
    # the first output that differs: the first run's measurements, before the tables
    first = copy.root / "processed" / "demo" / "summaries" / "ref.json"
    assert checked.stderr == f"Error: {first}: differs from what the data and code produce\n"
    steps = copy.run()
    assert {"clean/ref", "clean/l020", "process", "report"} <= redone(steps)
    assert steps["simulate/ref"] == steps["simulate/l020"] == "skipped"
    assert copy.aptmd("run", "--check").returncode == 0

    # a solver constant: the runs are simulated again, not cleaned again
    copy.edit("model/solve_lti.py", "MAX_MODAL_CONDITION = 1e7", "MAX_MODAL_CONDITION = 1e8")
    steps = copy.run()
    assert {"simulate/ref", "simulate/l020"} <= redone(steps)
    assert steps["clean/ref"] == steps["clean/l020"] == "skipped"

    # a template string: only the report
    copy.edit("report/templates/report.html.j2", "aptmd report</title>", "aptmd Report</title>")
    checked = copy.aptmd("run", "--check")
    html = copy.root / "reports" / "demo" / "report.html"
    assert checked.stderr == f"Error: {html}: differs from what the data and code produce\n"
    steps = copy.run()
    assert redone(steps) == {"report"}, steps
    assert "aptmd Report</title>" in html.read_text(encoding="utf-8")
