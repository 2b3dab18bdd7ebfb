"""Sphinx configuration of the t2biped documentation site.

Build: ``sphinx-build -W -b html docs docs/_build/html`` (warnings are
errors; ``tests/test_docs.py`` runs exactly that). Install the tools with
``pip install -e ".[docs]"``.
"""

from __future__ import annotations

import io
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))  # the source tree, also without an install
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import t2biped  # noqa: E402

project = "t2biped"
author = "the t2biped authors"
copyright = "2026, the t2biped authors"
release = version = t2biped.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "myst_parser",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store"]
templates_path: list[str] = []

# MyST: anchors for ## and ### headings, so pages can link to sections.
myst_heading_anchors = 3
myst_enable_extensions = ["dollarmath"]

# autodoc: members in source order, __all__ respected, type hints in the
# description (the signatures stay readable).
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {"members": True, "show-inheritance": True}
napoleon_google_docstring = True
napoleon_numpy_docstring = True

# Cross-references to names Sphinx cannot resolve (numpy, pinocchio, our own
# private helpers) stay plain text instead of warnings.
nitpicky = False

# napoleon's "Attributes" sections as :ivar: fields: an attribute that is
# also a property (SRUKF.K, ParticleFilter.weights) is then described once.
napoleon_use_ivar = True

# Suppressed warning categories, each for a documented reason:
suppress_warnings = [
    # "more than one target found for cross-reference 'q'": docstrings write
    # short names (q, qd, x) that several classes have as attributes; Sphinx
    # leaves them as plain text, which is what they mean.
    "ref.python",
]

# Docstrings that are not valid reStructuredText (plain-text tables, |x| read
# as a substitution, a*b read as emphasis) are shown verbatim, as a literal
# block, instead of breaking the -W build: the modules are written for
# ``help()`` first. The build lists them in verbatim-docstrings.txt in its
# output folder, and tests/test_docs.py keeps the count from growing. Our
# own pages and the modules in STRICT_MODULES must parse cleanly.
STRICT_MODULES = ("t2biped.figures",)
VERBATIM: list[str] = []

_IGNORED = ("Unknown interpreted text role", "Unknown directive type", "No role entry",
            "No directive entry", "Duplicate implicit target name", "Trying")


def _rst_problems(text: str, env) -> list[str]:
    """Warnings and errors docutils reports on ``text`` parsed alone.

    Sphinx's roles and directives are looked up through the build's
    environment while it reads, so the scratch document carries ``env``.
    """
    from docutils.parsers.rst import Parser
    from docutils.utils import new_document

    try:
        from docutils.frontend import get_default_settings
    except ImportError:  # docutils < 0.19
        from docutils.frontend import OptionParser

        settings = OptionParser(components=(Parser,)).get_default_values()
    else:
        settings = get_default_settings(Parser)
    stream = io.StringIO()
    settings.report_level, settings.halt_level, settings.warning_stream = 2, 5, stream
    settings.file_insertion_enabled = settings.raw_enabled = False
    settings.env = env
    document = new_document("<docstring>", settings)
    Parser().parse(text, document)
    from docutils import nodes

    # |x| parses as a substitution; the error comes later, at transform time.
    subs = [f"undefined substitution |{node.astext()}|" for node in document.findall(nodes.substitution_reference)]
    return subs + [line for line in stream.getvalue().splitlines()
            if ("WARNING" in line or "ERROR" in line or "SEVERE" in line)
            and not any(tag in line for tag in _IGNORED)]


def _verbatim_if_broken(app, what, name, obj, options, lines) -> None:
    if not lines or name.startswith(STRICT_MODULES):
        return
    if _rst_problems("\n".join(lines), app.env):
        VERBATIM.append(name)
        lines[:] = ["::", ""] + ["    " + line for line in lines] + [""]


def _write_verbatim_list(app, exception) -> None:
    """``verbatim-docstrings.txt`` in the output folder: the objects shown verbatim."""
    if exception is None:
        Path(app.outdir, "verbatim-docstrings.txt").write_text(
            "".join(f"{name}\n" for name in sorted(set(VERBATIM))), encoding="utf-8")


def setup(app) -> None:
    # After napoleon (priority 500): it sees, and we check, the final reST.
    app.connect("autodoc-process-docstring", _verbatim_if_broken, priority=900)
    app.connect("build-finished", _write_verbatim_list)

html_theme = "alabaster"
html_title = f"t2biped {release}"
html_static_path: list[str] = ["_static"]
#: Wide tables scroll inside the text column (docs/_static/tables.css).
html_css_files = ["tables.css"]
html_theme_options = {
    "description": "Wang et al. (2013) T2FLC + SRUKF biped walking, rebuilt on Pinocchio",
    "fixed_sidebar": True,
}
