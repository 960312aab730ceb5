"""Sphinx configuration of the rampc documentation.

Build: ``python -m pip install -e '.[docs]' && python -m sphinx -W -b html docs docs/_build/html``.
Warnings are errors: a broken cross-reference, an undocumented public name, an equation row of ``theory.md``
without an API link that resolves, or a failing gallery example fails the build.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))
os.environ.setdefault("MPLBACKEND", "Agg")

import rampc  # noqa: E402

project = "rampc"
author = "rampc developers"
copyright = "2026, rampc developers"
release = version = rampc.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx.ext.doctest",
    "numpydoc",
    "myst_parser",
    "sphinx_gallery.gen_gallery",
    "rampc_docs",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "**.ipynb_checkpoints", "auto_examples/*.ipynb", "auto_examples/*.py",
                    "auto_examples/*.zip", "auto_examples/*.json", "auto_examples/*.md5", "sg_execution_times.rst"]
templates_path = ["_templates"]
root_doc = "index"

myst_enable_extensions = ["colon_fence", "dollarmath"]
myst_heading_anchors = 3

autosummary_generate = True
autosummary_imported_members = True
autodoc_default_options = {"members": True, "inherited-members": False, "show-inheritance": False}
autodoc_typehints = "none"  # numpydoc renders the documented types; signatures stay readable
autodoc_member_order = "bysource"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

sphinx_gallery_conf = {
    "examples_dirs": str(HERE.parent / "examples"),
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"/plot_",
    "abort_on_example_error": True,
    "only_warn_on_example_error": False,
    "download_all_examples": False,
    "remove_config_comments": True,
    "within_subsection_order": "FileNameSortKey",
    "show_memory": False,
    "plot_gallery": "True",
}

html_theme = "pydata_sphinx_theme"
html_title = f"rampc {release}"
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
    "icon_links": [],
    "secondary_sidebar_items": ["page-toc"],
}
html_static_path: list[str] = []
html_show_sourcelink = False
suppress_warnings: list[str] = []
nitpicky = True  # a cross-reference that does not resolve is a warning (an error under -W)
nitpick_ignore = [("py:class", "enum.Enum")]  # the standard library is not cross-referenced (no network)


def _public_bases(app, name, obj, options, bases):
    """A class's private bases (rampc._inputs.ReadOnlyRecord: read-only arrays) are not part of the API (``object``
    when nothing else is left, as on every other class's page)."""
    bases[:] = [b for b in bases if not getattr(b, "__module__", "").startswith("rampc._")] or [object]


def setup(app):
    app.connect("autodoc-process-bases", _public_bases)
