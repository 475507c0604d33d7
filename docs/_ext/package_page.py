"""A Sphinx directive that writes one package's API page: ``.. package-page:: drake_coop.iqc``.

The page holds the package's docstring, the public names its face exports (linked to where they
are documented) and then, for every module of the package (subpackages included, found by
walking the package, so that a new module appears without editing the page), a section with that
module's docstring and its public members: the names of its ``__all__`` that are defined in the
module itself. A name re-exported by a package face is documented once, in its own module.
"""

from __future__ import annotations

import ast
import importlib
import inspect
import pkgutil

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.errors import PycodeError
from sphinx.pycode import ModuleAnalyzer
from sphinx.util.docutils import SphinxDirective
from sphinx.util.nodes import nested_parse_with_titles

__all__ = ["PackagePage", "modules_of", "public_members", "skip_foreign_members", "setup"]


def modules_of(package: str) -> list[str]:
    """``package`` and every module below it (sorted; a subpackage just before its modules)."""
    pkg = importlib.import_module(package)
    names = [package]
    if hasattr(pkg, "__path__"):
        names += sorted(m.name for m in pkgutil.walk_packages(pkg.__path__, package + "."))
    return names


def _assigns(module, name: str) -> bool:
    """Whether ``module``'s source binds ``name`` at module level by an assignment or a definition
    (not an import)."""
    if module.__name__ not in _ASSIGNED:
        try:
            tree = ast.parse(inspect.getsource(module))
        except (OSError, TypeError, SyntaxError):
            tree = ast.Module(body=[], type_ignores=[])
        names = set()
        for node in tree.body:
            targets = node.targets if isinstance(node, ast.Assign) else [node.target] \
                if isinstance(node, (ast.AnnAssign, ast.AugAssign)) else []
            names |= {t.id for t in targets if isinstance(t, ast.Name)}
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                names.add(node.name)  # e.g. a pydrake template made by a decorator
        _ASSIGNED[module.__name__] = names
    return name in _ASSIGNED[module.__name__]


_ASSIGNED: dict[str, set] = {}


def _home(module, name: str) -> str:
    """The module where ``module.<name>`` is documented: its own module for drake_coop classes and
    functions; for other objects (numbers, dicts, type aliases, pydrake templates) the module of
    the same top-level package that assigns it and exports it, else ``module`` itself."""
    obj = getattr(module, name, None)
    home = getattr(obj, "__module__", None)
    if (isinstance(home, str) and home.startswith("drake_coop") and not inspect.ismodule(obj)
            and (inspect.isclass(obj) or inspect.isroutine(obj))):
        return home
    top = ".".join(module.__name__.split(".")[:2])
    for sub in modules_of(top):
        candidate = importlib.import_module(sub)
        if (name in getattr(candidate, "__all__", ()) and getattr(candidate, name, None) is obj
                and _assigns(candidate, name)):
            return sub
    return module.__name__


def public_members(module) -> list[str]:
    """The names of ``module.__all__`` documented in ``module`` itself (not re-exported)."""
    return [name for name in getattr(module, "__all__", ()) if _home(module, name) == module.__name__]


def _data_doc(module, name) -> bool:
    """Whether ``name`` has a doc comment (``#:``) or docstring in its module's source."""
    try:
        docs = ModuleAnalyzer.for_module(module.__name__).find_attr_docs()
    except PycodeError:
        return False
    return ("", name) in docs


def _directive(module, name) -> list[str]:
    obj = getattr(module, name)
    target = f"{module.__name__}.{name}"
    if inspect.isclass(obj):
        kind = "exception" if issubclass(obj, BaseException) else "class"
        return [f".. auto{kind}:: {target}", "   :members:", ""]
    if inspect.isroutine(obj):
        return [f".. autofunction:: {target}", ""]
    if type(obj).__module__.startswith("pydrake"):  # TemplateClass / TemplateSystem instances
        return [f".. py:data:: {target}", "", f"   A pydrake ``{type(obj).__name__}``: the scalar-templated class "
                f"``{name}[T]`` (``T`` = float, AutoDiffXd, Expression).", ""]
    if _data_doc(module, name):
        return [f".. autodata:: {target}", "   :no-value:", ""]
    value = repr(obj)  # an undocumented constant: its value, never its type's docstring
    value = value if len(value) <= 90 and "\n" not in value else f"<{type(obj).__name__}>"
    return [f".. py:data:: {target}", f"   :value: {value}", ""]


def _exports(module) -> list[str]:
    """Cross references to every name of a package face's ``__all__``, at its defining module."""
    refs = []
    for name in getattr(module, "__all__", ()):
        obj = getattr(module, name, None)
        role = "class" if inspect.isclass(obj) else "func" if inspect.isroutine(obj) else "data"
        refs.append(f":py:{role}:`~{_home(module, name)}.{name}`")
    return refs


def _title(text: str, char: str) -> list[str]:
    return [text, char * len(text), ""]


class PackagePage(SphinxDirective):
    """``.. package-page:: drake_coop.pkg``: the package docstring, its exports, its modules."""

    required_arguments = 1
    has_content = False

    def run(self):
        package = self.arguments[0]
        lines: list[str] = []
        for name in modules_of(package):
            module = importlib.import_module(name)
            self.env.note_dependency(getattr(module, "__file__", "") or "")
            is_face = hasattr(module, "__path__")
            depth = name.count(".") - package.count(".")
            if depth:
                lines += _title(f"``{name}``", "=-~^"[min(depth, 4) - 1])
            lines += [f".. automodule:: {name}", "   :no-members:", ""]
            if is_face and getattr(module, "__all__", None):
                lines += [f"Exported by ``{name}``: " + ", ".join(_exports(module)) + ".", ""]
            for member in public_members(module):
                lines += _directive(module, member)
        node = nodes.container()
        nested_parse_with_titles(self.state, StringList(lines, source=f"<package-page {package}>"), node)
        return node.children


def skip_foreign_members(app, what, name, obj, skip, options):
    """Class members defined outside drake_coop (e.g. the ``set`` matplotlib generates for every
    Artist subclass) are documented by their own project, not here."""
    home = getattr(obj, "__module__", None)
    if what in ("class", "exception") and isinstance(home, str) and not home.startswith("drake_coop"):
        return True
    return None


def setup(app):
    app.add_directive("package-page", PackagePage)
    app.connect("autodoc-skip-member", skip_foreign_members)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
