"""Sphinx configuration: the pages are Markdown (MyST), the API reference
comes from the docstrings (autodoc). Built with warnings as errors by .ci/run."""

project = "lyapmj"
author = "the lyapmj authors"
extensions = ["myst_parser", "sphinx.ext.autodoc", "sphinx.ext.napoleon"]
source_suffix = {".md": "markdown"}
exclude_patterns = ["_build"]
myst_heading_anchors = 3
autodoc_member_order = "bysource"
autodoc_typehints = "description"
html_theme = "alabaster"
nitpicky = False
autodoc_inherit_docstrings = False      # a base class's docstrings document the base

# The scenario-file reference is printed from the readers' own declaration of
# the keys (lyapmj.schema), at every build, so that it cannot drift from them.
from pathlib import Path  # noqa: E402

from lyapmj import schema  # noqa: E402

_page = Path(__file__).with_name("scenario-file.md")
if not _page.exists() or _page.read_text() != schema.reference():
    _page.write_text(schema.reference())
