"""What code a step runs: the fingerprint of the package modules and libraries behind it.

A step's results follow from its inputs and from the code that computed them. The modules a
step runs are those its entry module imports, directly or through others, at the top of a
module or inside a function (read from the source text, so nothing is imported here); their
source files, the data files they read (the report templates) and the versions of the
libraries they import that shape their output make the fingerprint. Changing a metric makes
the steps that measure stale, and leaves the simulations alone.

Each module's file is read and hashed once per process.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import re
import sys
from collections.abc import Mapping
from functools import cache
from pathlib import Path

PACKAGE = "pipeline"
PACKAGE_DIR = Path(__file__).resolve().parent

DATA_FILES = {"pipeline.report.render": "report/templates"}
"""Folders of files that a module reads as code (relative to the package)."""

LIBRARIES = {
    "numpy": "numpy",
    "scipy": "scipy",
    "pandas": "pandas",
    "pyarrow": "pyarrow",
    "matplotlib": "matplotlib",
    "jinja2": "Jinja2",
    "weasyprint": "weasyprint",
    "nptdms": "npTDMS",
    "nidaqmx": "nidaqmx",
}
"""Importable name -> distribution of the libraries whose version can change a result."""


def _module_file(name: str) -> Path | None:
    """The source file of package module ``name`` (None when it is not one)."""
    if name != PACKAGE and not name.startswith(PACKAGE + "."):
        return None
    rel = Path(*name.split(".")[1:])
    for path in (PACKAGE_DIR / rel / "__init__.py", (PACKAGE_DIR / rel).with_suffix(".py")):
        if path.is_file():
            return path
    return None


IMPORT = re.compile(
    r"^[ \t]*(?:from[ \t]+([\w.]+)[ \t]+import[ \t]+(\([^)]*\)|[^\n]*)|import[ \t]+([^\n]+))",
    re.MULTILINE,
)


@cache
def _imports(name: str) -> tuple[frozenset[str], frozenset[str], frozenset[str]]:
    """What module ``name`` imports: package modules, the packages that hold it (whose
    ``__init__`` runs first; their own imports are not followed, as the module does not use
    them) and top-level third-party names."""
    path = _module_file(name)
    if path is None:
        return frozenset(), frozenset(), frozenset()
    ours: set[str] = set()
    theirs: set[str] = set()
    for base, names, plain in IMPORT.findall(path.read_text(encoding="utf-8")):
        if base:
            words = re.findall(r"[\w]+(?:[ \t]+as[ \t]+\w+)?", names.split("#")[0])
            targets = [base, *(f"{base}.{w.split()[0]}" for w in words)]
        else:
            targets = [part.split()[0] for part in plain.split("#")[0].split(",") if part.strip()]
        for target in targets:
            if _module_file(target) is not None:
                ours.add(target)
            elif target.split(".")[0] != PACKAGE:
                theirs.add(target.split(".")[0])
    parents = {".".join(name.split(".")[:i]) for i in range(1, name.count(".") + 1)}
    return frozenset(ours), frozenset(parents), frozenset(theirs)


@cache
def closure(entry: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """Every package module ``entry`` runs (itself included) and the libraries they import,
    each sorted."""
    seen: set[str] = set()
    held: set[str] = set()
    libraries: set[str] = set()
    todo = [entry]
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        ours, parents, theirs = _imports(name)
        libraries |= theirs
        todo.extend(ours - seen)
        held |= parents
    return tuple(sorted(seen | held)), tuple(sorted(libraries & LIBRARIES.keys()))


@cache
def _file_hash(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@cache
def _version(distribution: str) -> str | None:
    try:
        return importlib.metadata.version(distribution)
    except importlib.metadata.PackageNotFoundError:
        return None


@cache
def code_print(*entries: str) -> dict[str, str]:
    """The fingerprint of the code behind ``entries`` (module names): one hash of the package
    source and data files it runs, one of the library versions (and Python's minor version)."""
    modules: set[str] = set()
    libraries: set[str] = set()
    for entry in entries:
        mods, libs = closure(entry)
        modules.update(mods)
        libraries.update(libs)
    files = {m: _module_file(m) for m in modules}
    sources = {str(p.relative_to(PACKAGE_DIR)): _file_hash(p) for p in files.values() if p}
    for module, folder in DATA_FILES.items():
        if module in modules:
            for path in sorted((PACKAGE_DIR / folder).rglob("*")):
                if path.is_file():
                    sources[str(path.relative_to(PACKAGE_DIR))] = _file_hash(path)
    versions = {name: _version(LIBRARIES[name]) for name in sorted(libraries)}
    versions["python"] = "{}.{}".format(*sys.version_info[:2])
    return {"source": _digest(sources), "libraries": _digest(versions)}


def _digest(mapping: Mapping[str, str | None]) -> str:
    text = "\n".join(f"{k}={v}" for k, v in sorted(mapping.items()))
    return hashlib.sha256(text.encode()).hexdigest()
