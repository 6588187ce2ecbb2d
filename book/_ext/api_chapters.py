"""The API reference (``book/api.md``) and the chapters: each module's page links to the chapters
that import the module.

A chapter is a notebook of ``notebooks/``; it *uses* a module of ``mcs`` when one of its code cells
imports the module or a name from it, or reaches the module through a name it imported
(``from mcs.reports import report`` and then ``report.mean_interval(...)`` uses
``mcs.reports.report`` and ``mcs.reports.table``, where ``mean_interval`` is defined). The map is read
from the notebooks at every build, so it cannot drift from them, and every link is a ``:doc:``
reference, so a chapter renamed or removed is a build warning (an error under ``make book``).

The extension also

- lists, on the page of a package with ``__all__``, each name it exports with a link to the entry of
  the module that defines it;
- keeps the generated stubs (``book/api/``) buildable: with ``only_build_toc_files`` the table of
  contents' extension excludes every source file that ``_toc.yml`` does not list, and the stubs of an
  earlier build are such files; the autosummary toctrees of ``book/api.md`` list them instead;
- leaves out of a constant's entry a value too long to read (a registry, a large table);
- lets the one-line summaries of autosummary's tables run past "eq.", "Fig." and "Sec.".
"""

from __future__ import annotations

import ast
import functools
import importlib
import importlib.util
import inspect
import json
import re
import sys
from pathlib import Path

from sphinx.ext import autosummary
from sphinx.ext.autodoc import DataDocumenter
from sphinx.util.inspect import object_description

REPO_ROOT = Path(__file__).resolve().parents[2]
# the book documents the package of its own checkout, whichever mcs the environment has installed
if str(REPO_ROOT) not in sys.path[:1]:
    sys.path.insert(0, str(REPO_ROOT))
NOTEBOOKS = REPO_ROOT / "notebooks"
STUB_DIR = "book/api"  # autosummary's :toctree: in book/api.md, relative to the repository root
# the HTML class of the "Chapters that use it" line, which tests/test_api_reference.py reads
CHAPTERS_CLASS = "api-chapters"
LONGEST_VALUE = 100  # characters of a constant's value shown in its entry
MAGIC = re.compile(r"^\s*[%!]")  # IPython magics and shell lines, not Python
# autosummary's one-line summaries end at the first ". " that is not after one of these; the docstrings
# cite the paper's "eq. 4", "Fig. 3" and "Sec. II" inside their first sentences
ABBREVIATIONS = ("eq.", "Eq.", "Fig.", "Figs.", "Sec.")


def chapter_number(docname: str) -> int:
    """The chapter number of ``notebooks/NN_name``: ``NN``."""
    return int(Path(docname).name.split("_", 1)[0])


def _is_module(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except (ImportError, ValueError):
        return False


def _home(obj) -> str | None:
    """The module of mcs that defines ``obj`` (a module: itself), or None."""
    if inspect.ismodule(obj):
        name = obj.__name__
    else:
        name = getattr(obj, "__module__", None)
    return name if isinstance(name, str) and (name == "mcs" or name.startswith("mcs.")) else None


def _attribute_chain(node: ast.Attribute) -> tuple[str, list[str]] | None:
    """``report.table.interval`` -> ``("report", ["table", "interval"])``; None when not rooted at a name."""
    attributes = []
    while isinstance(node, ast.Attribute):
        attributes.append(node.attr)
        node = node.value
    return (node.id, attributes[::-1]) if isinstance(node, ast.Name) else None


def modules_used(source: str) -> set[str]:
    """The modules of mcs that the code ``source`` uses (see the module docstring)."""
    tree = ast.parse("\n".join("" if MAGIC.match(line) else line for line in source.splitlines()))
    used: set[str] = set()
    bound: dict[str, object] = {}  # names bound to objects of mcs by an import
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == "mcs":
                    used.add(alias.name)
                    root = alias.asname or alias.name.split(".")[0]
                    target = alias.name if alias.asname else root
                    bound[root] = importlib.import_module(target)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            if node.module.split(".")[0] != "mcs":
                continue
            used.add(node.module)
            module = importlib.import_module(node.module)
            for alias in node.names:
                full = f"{node.module}.{alias.name}"
                obj = importlib.import_module(full) if _is_module(full) else getattr(module, alias.name)
                bound[alias.asname or alias.name] = obj
                if home := _home(obj):
                    used.add(home)
    for node in ast.walk(tree):
        chain = _attribute_chain(node) if isinstance(node, ast.Attribute) else None
        if chain is None or chain[0] not in bound:
            continue
        obj = bound[chain[0]]
        for attribute in chain[1]:
            if not inspect.ismodule(obj) or not hasattr(obj, attribute):
                break
            obj = getattr(obj, attribute)
            if home := _home(obj):
                used.add(home)
    return used


def notebook_code(path: Path) -> str:
    """The code cells of a notebook, one after the other."""
    cells = json.loads(path.read_text(encoding="utf-8"))["cells"]
    return "\n".join("".join(cell["source"]) for cell in cells if cell["cell_type"] == "code")


@functools.lru_cache(maxsize=1)
def chapters_by_module() -> dict[str, tuple[str, ...]]:
    """``{module: (docname of each chapter that uses it, in the book's order)}``."""
    chapters: dict[str, list[str]] = {}
    for path in sorted(NOTEBOOKS.glob("[0-9][0-9]_*.ipynb")):
        docname = path.relative_to(REPO_ROOT).with_suffix("").as_posix()
        for module in modules_used(notebook_code(path)):
            chapters.setdefault(module, []).append(docname)
    return {module: tuple(docs) for module, docs in sorted(chapters.items())}


def chapter_link(docname: str) -> str:
    """A reST link to the chapter ``docname``, with its number where it has one (chapters 1-11)."""
    link = f":doc:`/{docname}`"
    number = chapter_number(docname)
    return f"chapter {number}, {link}" if number else link


def chapters_lines(module: str) -> list[str]:
    """The "Chapters that use it" line of a module's page, as reST; none for a module no chapter uses."""
    docs = chapters_by_module().get(module)
    if not docs:
        return []
    links = "; ".join(chapter_link(doc) for doc in docs)
    return [f".. container:: {CHAPTERS_CLASS}", "", f"   **Chapters that use it:** {links}.", ""]


def _defining_module(package, name: str) -> str | None:
    """The submodule of ``package`` whose top level assigns ``name`` (for a constant it exports)."""
    for module in sorted(m for m in _all_modules() if m.startswith(package.__name__ + ".")):
        spec = importlib.util.find_spec(module)
        if spec is None or spec.origin is None:
            continue
        tree = ast.parse(Path(spec.origin).read_text(encoding="utf-8"))
        for node in tree.body:
            targets = node.targets if isinstance(node, ast.Assign) else [getattr(node, "target", None)]
            if any(isinstance(t, ast.Name) and t.id == name for t in targets):
                return module
    return None


@functools.lru_cache(maxsize=1)
def _all_modules() -> tuple[str, ...]:
    import pkgutil

    import mcs

    return tuple(m.name for m in pkgutil.walk_packages(mcs.__path__, "mcs."))


def exports_lines(module) -> list[str]:
    """The names a package exports (its ``__all__``), each linked to its entry, as reST."""
    names = getattr(module, "__all__", None)
    if not names or not hasattr(module, "__path__"):
        return []
    items = []
    for name in names:
        if not hasattr(module, name):
            continue
        obj = getattr(module, name)
        if inspect.ismodule(obj):
            items.append(f":mod:`{name} <{obj.__name__}>`")
        elif inspect.isclass(obj) or inspect.isfunction(obj):
            items.append(f":obj:`{name} <{obj.__module__}.{obj.__qualname__}>`")
        elif (home := _defining_module(module, name)) and name in documented_constants(home):
            items.append(f":data:`{name} <{home}.{name}>`")
        else:
            items.append(f"``{name}``")
    return [".. rubric:: Exported names", "", ", ".join(items) + ".", ""]


@functools.lru_cache(maxsize=None)
def documented_constants(module: str) -> frozenset[str]:
    """The module-level names of ``module`` with a doc comment (``#:``) or docstring: autosummary's
    ``attributes``, which the module template documents."""
    from sphinx.pycode import ModuleAnalyzer

    docs = ModuleAnalyzer.for_module(module).find_attr_docs()
    return frozenset(name for namespace, name in docs if namespace == "")


def add_book_links(app, what, name, obj, options, lines) -> None:
    """``autodoc-process-docstring``: the chapters below a module's first paragraph, its exports at
    the end."""
    if what != "module" or not name.startswith("mcs"):
        return
    extra = chapters_lines(name)
    if extra:
        first_blank = next((i for i, line in enumerate(lines) if not line.strip()), len(lines))
        lines[first_blank:first_blank] = ["", *extra]
    exports = exports_lines(obj)
    if exports:
        lines.extend(["", *exports])


def keep_stubs_buildable(app, config) -> None:
    """``config-inited``, after sphinx-external-toc: the stubs of an earlier build stay sources."""
    config["exclude_patterns"] = [
        pattern for pattern in config["exclude_patterns"] if not pattern.startswith(STUB_DIR + "/")
    ]


class ShortValueDataDocumenter(DataDocumenter):
    """A constant's entry, with its value only when that is short enough to read."""

    priority = DataDocumenter.priority + 1

    def should_suppress_value_header(self) -> bool:
        if super().should_suppress_value_header():
            return True
        return len(object_description(self.object)) > LONGEST_VALUE


def setup(app):
    app.setup_extension("sphinx.ext.autodoc")
    known = autosummary.WELL_KNOWN_ABBREVIATIONS
    autosummary.WELL_KNOWN_ABBREVIATIONS = (*known, *(a for a in ABBREVIATIONS if a not in known))
    app.connect("config-inited", keep_stubs_buildable, priority=950)
    app.connect("autodoc-process-docstring", add_book_links)
    app.add_autodocumenter(ShortValueDataDocumenter, override=True)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
