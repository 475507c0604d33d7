"""Sphinx configuration of the drake_coop API reference.

Build (from the repository root, warnings are errors)::

    sphinx-build -W -b html docs docs/_build
"""

import os
import sys

_here = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(_here, "_ext"))
sys.path.insert(0, os.path.dirname(_here))  # the checkout's drake_coop first (also when not installed)

import drake_coop  # noqa: E402

project = "drake_coop"
author = "drake_coop contributors"
copyright = "drake_coop contributors"
version = release = drake_coop.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "numpydoc",
    "package_page",
]

root_doc = "index"
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store"]
templates_path = []
html_static_path = []
html_theme = "alabaster"
html_theme_options = {"description": "Robust synthesis for cooperative systems, on Drake", "page_width": "1100px"}

# autodoc: members are written by the ``package-page`` directive (docs/_ext/package_page.py), one
# page per package, each module's public names (its ``__all__``) where they are defined.
autodoc_member_order = "bysource"
autodoc_typehints = "signature"
autodoc_preserve_defaults = True
autodoc_inherit_docstrings = False
autoclass_content = "class"

# numpydoc renders the Parameters / Returns / ... sections; no member tables or stub pages.
numpydoc_show_class_members = False
numpydoc_show_inherited_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
numpydoc_attributes_as_param_list = True

# ``default_role`` is what single backquotes mean in the docstrings (``x`` is literal anyway).
default_role = "code"
