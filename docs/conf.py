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

