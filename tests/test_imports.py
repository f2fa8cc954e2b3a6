"""The package imports its own modules at the top of each module.

A function may import a module of the package only where the importing module would otherwise
load a library it does not need (scipy for the virtual stand's light recorder, numpy for the
notebook API's light entry point): those places are listed here with the reason. The command
line imports its stages inside each command, so that ``aptmd --help`` starts quickly.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "pipeline"

LAZY = {
    ("acquire/virtual.py", "pipeline.model.parameters"): "the model loads scipy",
    ("acquire/virtual.py", "pipeline.model.solve_lti"): "the model loads scipy",
    ("acquire/virtual.py", "pipeline.model.stepper"): "the model loads scipy",
    ("api.py", "pipeline.store"): "`import pipeline` stays free of numpy",
    ("api.py", "pipeline.stages.simulation_files"): "`import pipeline` stays free of scipy",
    ("report/cleaning_view.py", "pipeline.stages.process"): "the process stage loads scipy",
    ("report/context.py", "pipeline.stages.process"): "the process stage loads scipy",
    ("report/details.py", "pipeline.stages.process_tables"): "the process stage loads scipy",
    ("report/details.py", "pipeline.store"): "the report's text stays free of numpy",
    ("report/model_view.py", "pipeline.model"): "the model loads scipy",
    ("report/sections.py", "pipeline.stages.measured_length"): "it loads scipy",
    ("stages/acquire.py", "pipeline.acquire.controlled"): "the controller loads scipy",
    ("stages/acquire.py", "pipeline.stages.simulation_files"): "it loads scipy",
}


def _function_imports() -> set[tuple[str, str]]:
    found = set()
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(PACKAGE).as_posix()
        if rel.startswith("cli/"):
            continue
        for fn in ast.walk(ast.parse(path.read_text())):
            if isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef):
                for node in ast.walk(fn):
                    if isinstance(node, ast.ImportFrom) and (node.module or "").startswith(
                        "pipeline"
                    ):
                        found.add((rel, str(node.module)))
    return found


def test_the_package_imports_its_modules_at_the_top() -> None:
    lazy = _function_imports()
    assert not lazy - LAZY.keys(), f"import these at the top of the module: {lazy - LAZY.keys()}"
    assert not LAZY.keys() - lazy, f"no longer imported in a function: {LAZY.keys() - lazy}"


def test_the_command_line_and_the_api_start_without_the_numerical_libraries() -> None:
    probe = (
        "import sys, pipeline, pipeline.config, pipeline.cli\n"
        "print(sorted(m for m in ('numpy', 'pandas', 'scipy', 'pyarrow', 'matplotlib')"
        " if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert out.stdout.strip() == "[]", out.stderr
