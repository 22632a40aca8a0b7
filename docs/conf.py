"""Sphinx configuration of the sb3_friq documentation (``make docs``: ``sphinx-build -W``, warnings are errors)."""

from __future__ import annotations

import sys
from pathlib import Path

# Document the checkout this file belongs to, not whatever sb3_friq happens to be installed.
ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import sb3_friq  # noqa: E402

project = "sb3_friq"
author = "sb3_friq developers"
copyright = "2026, sb3_friq developers"
version = release = sb3_friq.__version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build"]

# MyST: $...$ math, ::: fences, explicit (label)= targets; headings get anchors for [text](page.md#anchor) links.
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3

# autodoc: the parameters come from the docstrings (":param name: ..."), in source order.
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_typehints_description_target = "documented"
autodoc_default_options = {"show-inheritance": True}

html_theme = "sphinx_rtd_theme"
html_title = f"sb3_friq {release}"
html_theme_options = {"navigation_depth": 3}
