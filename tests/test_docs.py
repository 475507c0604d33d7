"""The documentation: the getting-started page runs as a doctest, and every module has a page.

The full build (``sphinx-build -W -b html docs docs/_build``, warnings are errors) is run by
``.ci/run`` after the tests; it takes a minute or two, too long for the test suite.
"""

from __future__ import annotations

import doctest
import importlib
import pkgutil
import re
import sys
from pathlib import Path

import pytest

import drake_coop

DOCS = Path(__file__).resolve().parents[1] / "docs"


def test_getting_started_runs_as_doctest():
    """Every ``>>>`` line of docs/getting_started.rst, with its printed output checked."""
    page = DOCS / "getting_started.rst"
    result = doctest.testfile(str(page), module_relative=False, report=True, verbose=False,
                              optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.attempted >= 40, f"only {result.attempted} examples found in {page}"
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples of {page} failed (printed above)"


def _pages() -> dict[str, str]:
    """API page file -> the package named by its ``package-page`` directive."""
    out = {}
    for rst in sorted((DOCS / "api").glob("*.rst")):
        found = re.findall(r"^\.\. package-page:: (\S+)\s*$", rst.read_text(encoding="utf-8"), re.M)
        assert len(found) == 1, f"{rst}: expected one package-page directive, found {found}"
        out[rst.stem] = found[0]
    return out


def test_every_module_is_on_an_api_page():
    """Each top-level package or module of drake_coop has its page, listed in the index."""
    pages = _pages()
    top = {m.name for m in pkgutil.iter_modules(drake_coop.__path__, "drake_coop.")}
    missing = sorted(top - set(pages.values()))
    assert not missing, f"no docs/api page for {missing}: add docs/api/<name>.rst (and list it in docs/index.rst)"
    index = (DOCS / "index.rst").read_text(encoding="utf-8")
    unlisted = sorted(stem for stem in pages if f"api/{stem}" not in index)
    assert not unlisted, f"docs/index.rst does not list {unlisted}"


def test_package_page_documents_each_public_name_once():
    """The directive documents a module's own ``__all__`` names; re-exports stay at their home."""
    sys.path.insert(0, str(DOCS / "_ext"))
    try:
        package_page = importlib.import_module("package_page")
    finally:
        sys.path.remove(str(DOCS / "_ext"))
    modules = package_page.modules_of("drake_coop.network")
    assert modules[0] == "drake_coop.network" and "drake_coop.network.cooperative" in modules
    face = importlib.import_module("drake_coop.network")
    assert "CooperativeSystem" in face.__all__
    assert package_page.public_members(face) == []  # re-exported, documented in network.cooperative
    coop = importlib.import_module("drake_coop.network.cooperative")
    assert "CooperativeSystem" in package_page.public_members(coop)


@pytest.mark.parametrize("command", ["sphinx-build -W -b html docs docs/_build"])
def test_readme_and_ci_give_the_docs_command(command):
    root = DOCS.parent
    assert command in (root / "README.md").read_text(encoding="utf-8")
    assert command in (root / ".ci" / "run").read_text(encoding="utf-8")
