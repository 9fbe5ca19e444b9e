"""Sphinx configuration of the skdroso documentation.

Build with ``sphinx-build -W --keep-going -b html docs docs/_build/html``.
Nothing is fetched from the network: there is no intersphinx mapping, so
references to scikit-learn, numpy or joblib render as plain literals.
"""

import os
import sys
import warnings
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(ROOT))  # the package, when it is not installed

import skdroso  # noqa: E402

# -- Project -----------------------------------------------------------------

project = "skdroso"
author = "The skdroso developers"
copyright = "2024, The skdroso developers"
release = skdroso.__version__
version = ".".join(release.split(".")[:2])

# -- General -----------------------------------------------------------------

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "sphinx_gallery.gen_gallery",
]

templates_path = ["_templates"]
exclude_patterns = ["_build"]
root_doc = "index"
default_role = "literal"
nitpicky = False  # no intersphinx: references outside skdroso cannot resolve

# -- Autodoc / autosummary / numpydoc -----------------------------------------

autosummary_generate = True
autosummary_imported_members = False
autodoc_default_options = {"member-order": "bysource"}
autodoc_typehints = "none"

# Members are listed by the class template (docs/_templates/autosummary/class.rst),
# so numpydoc must not add a second, autosummary-based list of them.
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_attributes_as_param_list = True
numpydoc_xref_param_type = False
# Fail the build on the parts of a docstring users read first.
numpydoc_validation_checks = {
    "GL06",  # unknown section
    "GL07",  # sections in the wrong order
    "PR01",  # a parameter is not documented
    "PR02",  # a documented parameter does not exist
    "PR03",  # parameters documented in the wrong order
    "RT01",  # no Returns section
    "SA04",  # See Also entry without a description
}
numpydoc_validation_exclude = {r"\.__init__$"}

# -- Sphinx-gallery -----------------------------------------------------------

sphinx_gallery_conf = {
    "examples_dirs": str(ROOT / "examples"),
    "gallery_dirs": str(DOCS / "auto_examples"),
    "filename_pattern": r"/plot_",
    "ignore_pattern": r"__init__\.py",
    "within_subsection_order": "FileNameSortKey",
    "doc_module": ("skdroso",),
    "backreferences_dir": str(DOCS / "gen_modules" / "backreferences"),
    "reference_url": {"skdroso": None},
    "abort_on_example_error": True,
    "only_warn_on_example_error": False,
    "download_all_examples": False,
    "show_memory": False,
    "min_reported_time": 1,
    "matplotlib_animations": False,
    "image_scrapers": ("matplotlib",),
    "remove_config_comments": True,
}

# examples plot with the Agg backend; their warnings about it are noise
warnings.filterwarnings(
    "ignore", category=UserWarning, message="Matplotlib is currently using agg"
)

# -- HTML ----------------------------------------------------------------------

html_theme = "pydata_sphinx_theme"
html_title = f"skdroso {release}"
html_show_sourcelink = False
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
    "navbar_align": "left",
    "footer_start": ["copyright"],
    "footer_end": [],
    "secondary_sidebar_items": ["page-toc"],
}
html_sidebars = {"changelog": [], "getting_started": []}



def _skip_foreign_member(app, what, name, obj, skip, options):
    """Document the methods skdroso defines, not those inherited from elsewhere.

    Inherited scikit-learn methods (``get_params``, ``set_fit_request``,
    ``set_output``, ...) and the methods of built-in exceptions are documented
    upstream, and their docstrings point to labels of scikit-learn's own site.
    """
    if what == "class":
        module = getattr(obj, "__module__", None) or ""
        if not module.startswith("skdroso"):
            return True
    return skip


def setup(app):
    app.connect("autodoc-skip-member", _skip_foreign_member)
