"""The examples in the docstrings of pipeline.model and pipeline.signal run, and say what they
print (the API reference shows them)."""

from __future__ import annotations

import doctest
import importlib
import pkgutil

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
