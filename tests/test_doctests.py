"""The examples in the docstrings of pipeline.model and pipeline.signal run, and say what they
print (the API reference shows them); their public functions have numpydoc Parameters and
Returns sections."""

from __future__ import annotations

import ast
import doctest
import importlib
import pkgutil
from pathlib import Path

import pytest

import pipeline.model
import pipeline.signal

MODULES = [
    name
    for package in (pipeline.model, pipeline.signal)
    for name in [package.__name__]
    + [f"{package.__name__}.{m.name}" for m in pkgutil.iter_modules(package.__path__)]
]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples_run(name: str) -> None:
    module = importlib.import_module(name)
    flags = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE
    result = doctest.testmod(module, optionflags=flags, report=False, verbose=False)
    assert result.failed == 0, f"{name}: {result.failed} of {result.attempted} examples failed"


def test_there_are_examples_to_run() -> None:
    attempted = sum(
        doctest.testmod(importlib.import_module(n), report=False).attempted for n in MODULES
    )
    assert attempted >= 10


def _sections_missing(path: Path) -> list[str]:
    """Public module-level functions of ``path`` whose docstring lacks a numpydoc Parameters
    section (when they take any) or a Returns section (Raises for a function returning None)."""
    missing = []
    for node in ast.parse(path.read_text(encoding="utf-8")).body:
        if not isinstance(node, ast.FunctionDef) or node.name.startswith("_"):
            continue
        doc = ast.get_docstring(node) or ""
        takes = bool(node.args.posonlyargs or node.args.args or node.args.kwonlyargs)
        returns_none = node.returns is not None and ast.unparse(node.returns) == "None"
        needed = ["Parameters"] if takes else []
        needed.append("Raises" if returns_none else "Returns")
        missing += [
            f"{path.name}:{node.lineno} {node.name}: no {s}"
            for s in needed
            if f"\n{s}\n{'-' * len(s)}\n" not in f"\n{doc}\n"
        ]
    return missing


@pytest.mark.parametrize("package", [pipeline.model, pipeline.signal], ids=["model", "signal"])
def test_public_functions_have_numpydoc_parameters_and_returns(package: object) -> None:
    folder = Path(package.__file__).parent
    modules = [p for p in sorted(folder.glob("*.py")) if not p.name.startswith("_")]
    missing = [m for p in modules for m in _sections_missing(p)]
    assert not missing, "\n".join(missing)
