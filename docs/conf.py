"""Sphinx configuration of aptmd's documentation (built with warnings as errors in CI).

Pages are MyST Markdown (docs/*.md, every one included by the index's glob); the tutorial and the
notebook page are MyST-NB notebooks executed at every build, so they cannot rot. The CLI and
campaign-file references are generated from the Typer app and the campaign loader by the local
extension ``_ext/aptmd_docs.py``, written into cli.md and campaign-file.md (so that they read
whole without a build) and checked at every build; the API reference comes from the numpydoc
docstrings.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))

import pipeline  # noqa: E402

os.environ["APTMD_DOCS"] = str(HERE)  # where the executed pages find the tutorial's files

project = "aptmd"
author = "aptmd contributors"
copyright = "aptmd contributors"
release = version = pipeline.__version__

extensions = [
    "myst_nb",
    "numpydoc",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx.ext.intersphinx",
    "aptmd_docs",
]
source_suffix = {".md": "myst-nb"}
root_doc = "index"
exclude_patterns = ["_build", "**/.ipynb_checkpoints"]
templates_path: list[str] = []
html_static_path = ["_static"]
html_theme = "pydata_sphinx_theme"
html_title = "aptmd"
html_theme_options = {"navigation_depth": 2, "show_toc_level": 2}

myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3

# the notebooks run at every build (in a cache under _build, keyed by their content)
nb_execution_mode = "cache"
nb_execution_cache_path = str(HERE / "_build" / ".jupyter_cache")
nb_execution_raise_on_error = True
nb_execution_timeout = 600
nb_execution_show_tb = True
nb_merge_streams = True

autosummary_generate = True
autodoc_typehints = "none"  # the numpydoc sections say the types
autodoc_default_options = {"members": True}
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
numpydoc_validation_checks: set[str] = set()

intersphinx_mapping: dict[str, tuple[str, None]] = {}
nitpicky = False
suppress_warnings = ["mystnb.unknown_mime_type"]
