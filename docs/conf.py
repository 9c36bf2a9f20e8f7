"""Sphinx configuration: the user guide, theory, verification and performance pages (MyST
Markdown) and the API reference from the numpydoc docstrings. ``make docs`` builds it with
warnings as errors; numbers in the pages come from benchmarks/results/*.json (_ext/quoted.py)."""

import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent / "_ext"))
os.environ.setdefault("PYVISTA_OFF_SCREEN", "true")

from voxmodal.fem import __version__  # noqa: E402

project = "voxmodal"
author = "the voxmodal developers"
copyright = "2026, the voxmodal developers"
version = release = __version__

extensions = ["sphinx.ext.autodoc", "sphinx.ext.mathjax", "sphinx.ext.viewcode", "numpydoc",
              "myst_parser", "quoted"]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
exclude_patterns = ["_build"]
myst_enable_extensions = ["dollarmath", "colon_fence"]
myst_heading_anchors = 3

autodoc_default_options = {"members": True, "undoc-members": False}
autodoc_typehints = "none"          # the signatures show them; numpydoc's sections say the rest
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_validation_checks = set()

html_theme = "alabaster"
html_static_path = []
html_theme_options = {"description": "voxel muscle FEM, modes and real-time playback",
                      "page_width": "1100px"}


def _plain_bars(app, what, name, obj, options, lines):
    """The docstrings write absolute values and norms as |x| (plain-text math): keep those
    bars literal, not reST substitutions — outside ``literals``, which take no escapes."""
    import re

    for i, line in enumerate(lines):
        if "|" in line and not line.lstrip().startswith(("|", "+")):
            parts = re.split(r"(``.*?``)", line)
            lines[i] = "".join(p if p.startswith("``") else p.replace("|", r"\|")
                               for p in parts)


def setup(app):
    app.connect("autodoc-process-docstring", _plain_bars)
