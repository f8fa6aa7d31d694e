"""Sphinx configuration of rbrlg's documentation: the API reference is built from the
docstrings (numpydoc), the theory page is docs/theory.md. Built in the test suite with
warnings as errors (tests/test_docs.py): ``sphinx-build -W -b html docs docs/_build``."""

import rbrlg

project = "rbrlg"
author = "rbrlg developers"
release = version = rbrlg.__version__
extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "myst_parser",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build"]
root_doc = "index"
html_theme = "alabaster"
html_static_path: list[str] = []
html_title = f"rbrlg {release}"

autosummary_generate = True
autodoc_typehints = "none"  # the signatures show the annotations; numpydoc the types in prose
autodoc_member_order = "bysource"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
# every documented parameter exists and every parameter is documented (classes list their
# fields under Attributes, so their constructors are not checked)
numpydoc_validation_checks = {"PR01", "PR02", "PR10"}
numpydoc_validation_exclude = {r"^rbrlg\.[A-Z]\w*$"}
myst_heading_anchors = 3
suppress_warnings = ["myst.header"]
nitpicky = False
