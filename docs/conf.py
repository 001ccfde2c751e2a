"""Sphinx configuration of formnav's documentation site (``make docs``).

Built offline: no intersphinx, MathJax served from the site itself
(``sphinx-mathjax-offline``), the API pages generated from the docstrings by
``docs/_ext/formnav_sphinx.py``.  ``make docs`` runs
``sphinx-build -W --keep-going -n -j auto -b html docs docs/_build/html``.
"""

from __future__ import annotations

import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS / "_ext"))
sys.path.insert(0, str(DOCS.parent / "src"))  # the checkout's sources, installed or not

import formnav  # noqa: E402  (after the path set-up)

project = "formnav"
author = "formnav developers"
copyright = "formnav developers"
release = formnav.__version__
version = release

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "numpydoc",
    "sphinx.ext.mathjax",
    "sphinx-mathjax-offline",  # MathJax 3 copied into _static/mathjax: no network
    "sphinx.ext.viewcode",
    "formnav_sphinx",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "_ext", "studies/*.py", "studies/*.yaml", "**/.*"]

# --- MyST: the Markdown pages as GitHub shows them -------------------------------------
myst_enable_extensions = ["dollarmath", "amsmath"]
myst_dmath_double_inline = True
# `[text](page.md#some-heading)` and `(#some-heading)` links, as GitHub makes the anchors.
myst_heading_anchors = 4
# Links keep working on GitHub and in the site, with no warning suppressed: a link to a file
# outside docs/ (`../src/...`, `../benchmarks/peers/README.md`) is a download of that file;
# the links of an included file (the README, examples/README.md) are resolved from that
# file's folder, to a page of the site or to the page that includes the linked file
# (formnav_sphinx.IncludedLinks).
formnav_included_pages = {"README.md": "quickstart", "examples/README.md": "examples"}

# --- autodoc and numpydoc --------------------------------------------------------------
autodoc_member_order = "bysource"
add_module_names = False  # each module has its own section: `car_rates(...)`, not the full path
python_use_unqualified_type_names = True  # `ArrayOrFloat` in signatures, linked
autodoc_typehints = "signature"
autodoc_preserve_defaults = True
# The array aliases of formnav._typing, by name (documented on the Internals page) rather
# than expanded into numpy's long generic types in every signature.
autodoc_type_aliases = {
    "FloatArray": "formnav._typing.FloatArray",
    "IntArray": "formnav._typing.IntArray",
    "BoolArray": "formnav._typing.BoolArray",
    "ArrayOrFloat": "formnav._typing.ArrayOrFloat",
}
autosummary_generate = False  # the API pages are written by formnav_sphinx's directives
numpydoc_show_class_members = False  # members are documented by autodoc itself
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
numpydoc_validation_checks: set[str] = set()  # ruff's pydocstyle (numpy) checks the style

# --- nitpicky (-n): every reference to formnav must resolve ---------------------------
# Without intersphinx (the build is offline) references to other projects' objects cannot
# resolve; they are ignored by package, and only they.
nitpick_ignore_regex = [
    (
        r"py:.*",
        r"(numpy|np|npt|numba|scipy|pandas|pd|pyarrow|pa|matplotlib|mpl|shapely|pydantic"
        r"|pydantic_core|yaml|dask|distributed|tqdm|PIL|imageio_ffmpeg|pytest|hypothesis"
        r"|gymnasium|gym|pettingzoo)"
        r"(\..*)?",
    ),
    # the standard library (no intersphinx mapping either)
    (
        r"py:.*",
        r"(typing|collections|collections\.abc|pathlib|os|io|math|enum|types|argparse"
        r"|contextlib|concurrent\.futures|json|logging|dataclasses|functools|signal"
        r"|subprocess|tempfile|threading|multiprocessing|warnings)(\..*)?",
    ),
]

# The TypeVar of kernel(fn: F) -> F and jit: not documented objects of their own.
nitpick_ignore = [
    ("py:class", "formnav._kern.F"),
    ("py:class", "formnav._jit.F"),
]

# --- HTML -------------------------------------------------------------------------------
html_theme = "furo"
html_title = f"formnav {release}"
html_static_path: list[str] = []
html_css_files: list[str] = []
html_show_sourcelink = False
# the math is rendered by the MathJax copied beside the pages (sphinx-mathjax-offline)
mathjax_path = "mathjax/tex-chtml.js"
