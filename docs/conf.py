"""Sphinx configuration of the activeslam documentation site.

Build it with ``python -m sphinx -W --keep-going -b html docs docs/_build/html``. The pages
are MyST Markdown, the API reference comes from the docstrings (numpy style, through
napoleon), and the gallery runs the scripts in ``examples/``. Cross-references to numpy,
scipy, filterpy, pluggy and hypothesis link out only when their inventories can be reached:
an offline build leaves them as plain text and still passes ``-W``.
"""

from __future__ import annotations

import os
import urllib.request
from concurrent.futures import ThreadPoolExecutor
from importlib.metadata import version as installed_version
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

project = "activeslam"
author = "activeslam developers"
copyright = "activeslam developers"
release = installed_version("activeslam")
version = release

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.intersphinx",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "sphinx_gallery.gen_gallery",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = [
    "_build",
    "benchmarks",
    "figures/*.txt",
    "gallery/*.ipynb",
    "gallery/*.py",
    "gallery/*.zip",
]
suppress_warnings = [
    "config.cache",  # sphinx-gallery's configuration holds functions
    "misc.highlighting_failure",  # a TOML sample with "[[...]]" for "a matrix here" is left uncoloured
]

# MyST: GitHub's heading anchors, so the pages' #links work here as on GitHub.
myst_heading_anchors = 4
myst_enable_extensions = ["dollarmath", "colon_fence"]

# The API reference: numpy-style docstrings, members in source order, type hints in the
# description rather than the signature (they are long).
autodoc_default_options = {"members": True, "member-order": "bysource", "show-inheritance": True}
autodoc_typehints = "description"
autodoc_typehints_format = "short"
napoleon_google_docstring = False
napoleon_numpy_docstring = True
napoleon_use_rtype = False

html_theme = "furo"
html_title = f"activeslam {release}"
html_static_path: list[str] = []

# Inventories of the libraries the docstrings name, each kept only when it can be reached:
# CI and a laptop without internet build the same site, with those names as plain text.
LIBRARIES = {
    "python": "https://docs.python.org/3",
    "numpy": "https://numpy.org/doc/stable",
    "scipy": "https://docs.scipy.org/doc/scipy",
    "filterpy": "https://filterpy.readthedocs.io/en/latest",
    "pluggy": "https://pluggy.readthedocs.io/en/stable",
    "hypothesis": "https://hypothesis.readthedocs.io/en/latest",
    "matplotlib": "https://matplotlib.org/stable",
}
INVENTORY_TIMEOUT = 5.0
"""Seconds to wait for an inventory before the build goes on without it."""


def reachable(url: str) -> bool:
    """Whether ``url``'s ``objects.inv`` answers (set ``ACTIVESLAM_DOCS_OFFLINE=1`` to skip)."""
    if os.environ.get("ACTIVESLAM_DOCS_OFFLINE"):
        return False
    try:
        with urllib.request.urlopen(f"{url}/objects.inv", timeout=INVENTORY_TIMEOUT) as answer:
            return bool(answer.status == 200)
    except (OSError, ValueError):
        return False


with ThreadPoolExecutor(len(LIBRARIES)) as pool:
    found = dict(zip(LIBRARIES, pool.map(reachable, LIBRARIES.values()), strict=True))
intersphinx_mapping = {name: (url, None) for name, url in LIBRARIES.items() if found[name]}
intersphinx_timeout = INVENTORY_TIMEOUT

# The gallery: every examples/plot_*.py runs and its figures are kept; the other scripts
# there (longer measurements) are shown without running. plugin-example/ and scenarios/
# are a distribution and data, not gallery scripts.
EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
sphinx_gallery_conf = {
    "examples_dirs": str(EXAMPLES),
    "gallery_dirs": "gallery",
    "filename_pattern": r"/plot_",
    "ignore_pattern": r"(plugin-example|scenarios)/",
    "within_subsection_order": "FileNameSortKey",
    "download_all_examples": False,
    "remove_config_comments": True,
    "image_scrapers": ("matplotlib",),
    "matplotlib_animations": False,
    "show_memory": False,
    "abort_on_example_error": True,
    "only_warn_on_example_error": False,
    "reset_modules": ("matplotlib",),
    "capture_repr": (),  # a block that ends on a call (ax.legend()) shows its figure, not its repr
    "copyfile_regex": "",
}

# Every cross-reference into activeslam must resolve (a renamed function fails the build);
# names of other libraries link out where their inventory was reached and are plain text
# otherwise.
nitpicky = True
nitpick_ignore_regex = [(r"py:.*", r"(?!activeslam\b|activeslam_plugins\b).*")]
