"""The documentation site: Sphinx builds it with warnings as errors, every
public module has its API page, and every example on its pages runs.

The build needs the ``docs`` extra (sphinx, myst-parser; also in ``test``);
without it those tests skip and say why. The pages' doctests need only the
package.
"""

from __future__ import annotations

import doctest
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = sorted(DOCS.glob("*.md"))
#: Docstrings shown verbatim because they are not valid reST (docs/conf.py);
#: fix one and lower this, never raise it for a new module.
MAX_VERBATIM = 19


def _public_modules() -> set[str]:
    names = set()
    for path in (ROOT / "src" / "t2biped").rglob("*.py"):
        parts = list(path.relative_to(ROOT / "src").with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        elif parts[-1] == "__main__" or parts[-1].startswith("_"):
            continue
        elif path.read_text().startswith('"""moved to '):  # an old path's alias, not a module
            continue
        names.add(".".join(parts))
    return names - {"t2biped"}


def test_every_public_module_has_an_api_entry():
    documented = set()
    for rst in (DOCS / "api").glob("*.rst"):
        documented |= set(re.findall(r"^\.\. automodule:: (\S+)", rst.read_text(), re.M))
    assert _public_modules() - documented == set()
    assert documented - _public_modules() == set()


@pytest.mark.parametrize("page", PAGES, ids=[p.name for p in PAGES])
def test_page_examples_run(page, monkeypatch):
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "1")
    result = doctest.testfile(str(page), module_relative=False, raise_on_error=False, verbose=False,
                              optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples of {page.name} failed"


def test_pages_have_examples():
    """Not a vacuous doctest run: the Python pages hold examples."""
    counts = {p.name: p.read_text().count(">>> ") for p in PAGES}
    assert counts["python-api.md"] >= 20 and counts["dask.md"] >= 4 and counts["figures.md"] >= 3, counts


def test_sphinx_builds_with_warnings_as_errors(tmp_path):
    pytest.importorskip("sphinx", reason="sphinx is not installed (pip install -e '.[docs]')")
    pytest.importorskip("myst_parser", reason="myst-parser is not installed (pip install -e '.[docs]')")
    out = tmp_path / "html"
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, "-m", "sphinx", "-W", "-q", "-b", "html", str(DOCS), str(out)],
                          capture_output=True, text=True, timeout=300, env=env, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    for page in ["index", "getting-started", "python-api", "model", "results", "dask", "figures",
                 "api/index", "api/sim", "api/estimation", "api/viz"]:
        assert (out / f"{page}.html").is_file(), page
    # The API pages carry the docstrings: a class and a function of each kind.
    sim = (out / "api" / "sim.html").read_text()
    assert 'id="t2biped.sim.SimConfig"' in sim and 'id="t2biped.sim.simulate"' in sim
    est = (out / "api" / "estimation.html").read_text()
    assert 'id="t2biped.estimation.srukf.SRUKF"' in est
    # Every image the pages show was copied from docs/img.
    for name in {m for p in PAGES for m in re.findall(r"\]\(img/([^)\s]+)\)", p.read_text())}:
        assert (out / "_images" / name).is_file(), name
    verbatim = (out / "verbatim-docstrings.txt").read_text().split()
    assert len(verbatim) <= MAX_VERBATIM, verbatim
    assert not [n for n in verbatim if n.startswith("t2biped.figures")]
