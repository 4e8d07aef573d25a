"""Sphinx configuration: the API reference from the docstrings (autodoc, napoleon), the markdown
pages (MyST) and a gallery of examples executed at every build (sphinx-gallery)."""

import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
os.environ.setdefault("MPLBACKEND", "Agg")

project = "so3control"
author = "the so3control developers"
copyright = "the so3control developers, MIT licence"
from so3control import __version__ as release  # noqa: E402

version = release
extensions = ["sphinx.ext.autodoc", "sphinx.ext.napoleon", "myst_parser", "sphinx_gallery.gen_gallery"]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "gallery/README.txt"]
myst_heading_anchors = 3
html_theme = "alabaster"
# wide enough for the scenario key table (``so3control.loop.scenario``, 111 columns) beside the
# sidebar (alabaster's 940 px page and basic's 800 px body scroll it); in a narrower window alabaster
# puts the sidebar below the page, and a literal block wider than the window scrolls in itself
html_theme_options = {"page_width": "1360px", "body_max_width": "none"}
html_static_path = []
autodoc_member_order = "bysource"
autodoc_default_options = {"members": True, "undoc-members": False}
autodoc_typehints = "none"  # the docstrings give units and shapes; signatures stay short
napoleon_google_docstring = True
napoleon_numpy_docstring = True
# every warning counts (make html builds with -W): the docstrings read well in help() and are valid
# reST too (an indented example follows "::"; a norm is written ‖x‖, since |x| is a substitution)

sphinx_gallery_conf = {
    "examples_dirs": "gallery",
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"/plot_",
    "download_all_examples": False,
    "remove_config_comments": True,
    "within_subsection_order": "FileNameSortKey",
    "abort_on_example_error": True,
}
