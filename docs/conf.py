"""Sphinx configuration of the hcbf-qp documentation site.

Built offline, warnings as errors (``python -m sphinx -W --keep-going -b html docs docs/_build/html``):
autodoc + autosummary for the API reference (numpy docstrings through napoleon), myst-parser for the
Markdown pages of ``docs/``, and myst-nb for the notebooks. The notebooks are shown as the test
suite executed them (``tests/test_notebooks.py`` writes executed copies to ``build/notebooks/``);
the site never re-runs them. Without those copies (docs built before the tests) the committed,
output-free notebooks are shown and the build says so.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

import hcbf_qp  # noqa: E402

project = "hcbf-qp"
author = "hcbf-qp developers"
copyright = "hcbf-qp developers, BSD-3-Clause"
release = version = hcbf_qp.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "myst_nb",
]
source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}
exclude_patterns = ["_build", "_templates", "img", "**.ipynb_checkpoints"]
root_doc = "index"

# Notebooks: shown as executed by the test suite, never executed here.
nb_execution_mode = "off"
myst_enable_extensions = ["dollarmath", "colon_fence"]
myst_heading_anchors = 3

autosummary_generate = True
autosummary_imported_members = False
templates_path = ["_templates"]
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_mock_imports = ["sdl2"]  # the bench's optional SDL binding
napoleon_numpy_docstring = True
napoleon_google_docstring = False
napoleon_use_rtype = False
napoleon_use_ivar = True  # an "Attributes" section must not describe a field autodoc documents too
napoleon_preprocess_types = False
# Docstrings refer to numpy/CasADi types by name; without intersphinx (the build is offline)
# those names cannot be resolved, which is not an error of ours. A short name that two classes
# define (``k``, the number of variables, on QPProblem and QPStructure) resolves to either: also
# not an error of the page that mentions it.
nitpicky = False
# The layer picture of ARCHITECTURE.md is a Mermaid block (GitHub draws it); Pygments has no
# Mermaid lexer, so the site shows its text.
suppress_warnings = ["myst.xref_missing", "myst.header", "ref.python", "misc.highlighting_failure"]

html_theme = "alabaster"
html_static_path: list[str] = []
html_title = f"hcbf-qp {release}"


def _copy_notebooks(app) -> None:  # type: ignore[no-untyped-def]
    """Copy the executed notebooks (or, failing that, the committed ones) into docs/notebooks/."""
    dest = HERE / "notebooks"
    dest.mkdir(exist_ok=True)
    executed = ROOT / "build" / "notebooks"
    for nb in sorted((ROOT / "notebooks").glob("*.ipynb")):
        src = executed / nb.name
        if not src.is_file():
            src = nb
            print(f"hcbf-qp docs: {nb.name} has no executed copy in build/notebooks/ (run the tests first)")
        shutil.copyfile(src, dest / nb.name)


def setup(app):  # type: ignore[no-untyped-def]
    """Sphinx hook: refresh docs/notebooks/ before reading the sources."""
    app.connect("builder-inited", _copy_notebooks)
