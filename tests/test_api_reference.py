"""The API reference (``book/api.md``): every module of ``mcs`` has a page, generated from its
docstrings by autosummary into ``book/api/`` at build time, and each page links to the chapters that
import the module (``book/_ext/api_chapters.py``).

Here, without a build: the page is in the back matter of ``_toc.yml`` and lists every module once, in
the order of the package's wings; the chapter map reads the imports of the chapters; no other page
has a toctree (the book's toctrees come from ``_toc.yml``, and ``_config.yml`` silences the warning
for the autosummary toctrees of ``book/api.md``); the generated pages are not committed; and no
docstring of a constant, an attribute or a property opens with ``words: words``, which napoleon
would print as its type.

With ``MCS_BOOK_HTML`` set (``make book-check``, after ``make book``), in the built HTML: every module
has its page, every public class, function and method of ``mcs`` an entry on it, every module that a
chapter imports a link to that chapter, and no page shows a docutils problem or a path of the
machine that built it.
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import json
import os
import pkgutil
import re
import subprocess
from pathlib import Path

import pytest
import yaml

import mcs

REPO_ROOT = Path(__file__).resolve().parent.parent
API_PAGE = REPO_ROOT / "book" / "api.md"
BOOK_HTML = os.environ.get("MCS_BOOK_HTML")
# the wings of the README's "Layout", bottom up, then the package itself and its command line
WINGS = ("core", "model", "envs", "agents", "baselines", "analysis", "experiments", "reports")

needs_build = pytest.mark.skipif(
    not BOOK_HTML, reason="checks the built book: run `make book-check` (sets MCS_BOOK_HTML)"
)


def load_extension():
    spec = importlib.util.spec_from_file_location(
        "api_chapters", REPO_ROOT / "book" / "_ext" / "api_chapters.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


api_chapters = load_extension()


def all_modules() -> list[str]:
    return ["mcs", *sorted(m.name for m in pkgutil.walk_packages(mcs.__path__, "mcs."))]


def wing(module: str) -> int:
    """The position of ``module``'s wing in WINGS; the package and its command line come last."""
    parts = module.split(".")
    return WINGS.index(parts[1]) if len(parts) > 1 and parts[1] in WINGS else len(WINGS)


def listed_modules() -> list[tuple[str, str]]:
    """(section heading, module) of every entry of the autosummary directives of book/api.md."""
    entries, heading, in_directive = [], None, False
    for line in API_PAGE.read_text(encoding="utf-8").splitlines():
        if line.startswith("## "):
            heading = line[3:]
        if line.startswith(".. autosummary::"):
            in_directive = True
            continue
        if in_directive:
            if line.startswith("```"):
                in_directive = False
            elif re.match(r"^   [a-z_][\w.]*$", line):
                entries.append((heading, line.strip()))
    return entries


def notebook_imports(path: Path) -> set[str]:
    """The modules named by ``from mcs... import`` and ``import mcs...`` lines of a notebook's code."""
    code = api_chapters.notebook_code(path)
    found = set(re.findall(r"^\s*from (mcs[\w.]*) import", code, flags=re.MULTILINE))
    found |= set(re.findall(r"^\s*import (mcs[\w.]*)", code, flags=re.MULTILINE))
    return found


def chapters() -> list[Path]:
    return sorted((REPO_ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb"))


# ------------------------------------------------------------------ without a build


def test_the_api_page_is_in_the_back_matter():
    toc = yaml.safe_load((REPO_ROOT / "_toc.yml").read_text(encoding="utf-8"))
    back = [part for part in toc["parts"] if part.get("caption") == "Back matter"]
    assert len(back) == 1, "_toc.yml has no single part captioned 'Back matter'"
    assert "book/api" in [entry.get("file") for entry in back[0]["chapters"]]
    assert not back[0].get("numbered"), "the back matter is not numbered"


def test_every_module_is_listed_once_in_the_order_of_the_wings():
    entries = listed_modules()
    modules = [module for _, module in entries]
    assert sorted(modules) == sorted(all_modules()), (
        f"missing from book/api.md: {sorted(set(all_modules()) - set(modules))}; "
        f"not modules of mcs: {sorted(set(modules) - set(all_modules()))}"
    )
    assert len(set(modules)) == len(modules), "a module is listed twice"
    order = [wing(module) for module in modules]
    assert order == sorted(order), "the sections do not follow the wings bottom up"
    sections: dict[str, list[str]] = {}
    for heading, module in entries:
        sections.setdefault(heading, []).append(module)
    for heading, members in sections.items():
        package = f"mcs.{WINGS[wing(members[0])]}" if wing(members[0]) < len(WINGS) else "mcs"
        assert members[0] == package, f"section {heading!r} does not open with its wing {package}"
        assert f"`{package}`" in heading, f"section {heading!r} does not name {package}"


def test_every_autosummary_writes_its_pages_where_the_extension_expects_them():
    text = API_PAGE.read_text(encoding="utf-8")
    directives = text.count(".. autosummary::")
    assert directives == len(WINGS) + 1
    assert text.count("   :toctree: api\n") == directives
    assert api_chapters.STUB_DIR == "book/api"


def test_the_generated_pages_are_not_committed():
    try:
        tracked = subprocess.run(
            ["git", "ls-files", "book/api"], cwd=REPO_ROOT, capture_output=True, check=True, text=True
        ).stdout
        ignored = subprocess.run(["git", "check-ignore", "-q", "book/api/mcs.rst"], cwd=REPO_ROOT).returncode
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    assert tracked == "", f"generated API pages are committed:\n{tracked}"
    assert ignored == 0, "book/api/ (regenerated by every build) is not ignored by git"


def test_the_stubs_of_an_earlier_build_stay_sources():
    config = {"exclude_patterns": ["_build", "book/api/mcs.rst", "book/_templates/autosummary/module.rst"]}
    api_chapters.keep_stubs_buildable(None, config)
    assert config["exclude_patterns"] == ["_build", "book/_templates/autosummary/module.rst"]


def test_no_page_but_the_api_reference_has_a_toctree():
    pattern = re.compile(r"\{toctree\}|\.\. toctree::|:toctree:")
    offenders = []
    for path in sorted((REPO_ROOT / "book").glob("*.md")) + chapters():
        text = path.read_text(encoding="utf-8")
        if path.suffix == ".ipynb":
            cells = json.loads(text)["cells"]
            text = "\n".join("".join(cell["source"]) for cell in cells if cell["cell_type"] == "markdown")
        if pattern.search(text) and path != API_PAGE:
            offenders.append(path.relative_to(REPO_ROOT).as_posix())
    assert not offenders, f"toctrees outside book/api.md (the table of contents is _toc.yml): {offenders}"


def test_modules_used_follows_imports_and_names():
    source = "\n".join(
        [
            "%matplotlib inline",
            "import mcs",
            "from mcs.reports import report",
            "from mcs import HAPPOConfig as H",
            "from mcs.model.channel import uplink_rate",
            "report.mean_interval([1.0, 2.0])",
            "mcs.model.energy.flight_power(1.0)",
            "import numpy as np",
        ]
    )
    assert api_chapters.modules_used(source) == {
        "mcs",
        "mcs.reports",
        "mcs.reports.report",
        "mcs.reports.table",  # where mean_interval is defined, re-exported by report
        "mcs.agents.happo.config",  # where HAPPOConfig is defined, re-exported by mcs
        "mcs.model",
        "mcs.model.channel",
        "mcs.model.energy",
    }


def test_the_chapter_map_holds_every_import_of_every_chapter():
    by_module = api_chapters.chapters_by_module()
    missing = []
    for path in chapters():
        docname = path.relative_to(REPO_ROOT).with_suffix("").as_posix()
        for module in notebook_imports(path):
            if docname not in by_module.get(module, ()):
                missing.append(f"{docname} imports {module}")
    assert not missing, "\n".join(missing)
    assert "notebooks/02_channel" in by_module["mcs.model.channel"]
    assert "notebooks/08_happo" in by_module["mcs.agents.happo.trainer"]  # through HAPPOTrainer


def test_chapter_links_name_the_chapter_number():
    assert api_chapters.chapter_link("notebooks/02_channel") == "chapter 2, :doc:`/notebooks/02_channel`"
    assert api_chapters.chapter_link("notebooks/00_getting_started") == ":doc:`/notebooks/00_getting_started`"
    assert api_chapters.chapters_lines("mcs.core.atomic") == []  # no chapter imports it


# the colon napoleon splits a constant's, an attribute's or a property's first line on (one that is
# not inside a role or a literal)
_MARKUP = re.compile(r":[\w:+.-]+:`[^`]+`|``.+?``|`[^`]+`")
_BARE_COLON = re.compile(r"(?<!:):(?!:)")


def inline_type_lines() -> list[str]:
    from sphinx.pycode import ModuleAnalyzer

    found = []
    for name in all_modules():
        for (namespace, attribute), lines in ModuleAnalyzer.for_module(name).find_attr_docs().items():
            if lines and _BARE_COLON.search(_MARKUP.sub("", lines[0])):
                found.append(f"{name}.{namespace + '.' if namespace else ''}{attribute}: {lines[0]!r}")
        module = importlib.import_module(name)
        for cls in vars(module).values():
            if not (inspect.isclass(cls) and cls.__module__ == name):
                continue
            for attribute, value in vars(cls).items():
                if isinstance(value, property) and value.__doc__:
                    first = inspect.cleandoc(value.__doc__).splitlines()[0]
                    if _BARE_COLON.search(_MARKUP.sub("", first)):
                        found.append(f"{name}.{cls.__name__}.{attribute}: {first!r}")
    return found


def test_no_constant_or_property_docstring_opens_with_a_type():
    found = inline_type_lines()
    assert not found, (
        "napoleon reads 'words: words' on the first line of these docstrings as a type; reword:\n"
        + "\n".join(found)
    )


def test_the_inline_type_check_sees_a_colon():
    assert _BARE_COLON.search(_MARKUP.sub("", "The registry: name -> method"))
    assert not _BARE_COLON.search(_MARKUP.sub("", "The registry, name -> :class:`Method` (``a: b``)"))


# ------------------------------------------------------------------ the built book


def html_dir() -> Path:
    path = Path(BOOK_HTML)
    return path if path.is_absolute() else REPO_ROOT / path


def module_page(module: str) -> str:
    path = html_dir() / "book" / "api" / f"{module}.html"
    assert path.is_file(), f"{module} has no page in the built API reference ({path})"
    return path.read_text(encoding="utf-8")


def public_entries(module: str) -> list[str]:
    """The full names of the public classes and functions that ``module`` defines, and of the public
    methods and properties of those classes."""
    names = []
    for name, obj in vars(importlib.import_module(module)).items():
        if name.startswith("_") or not (inspect.isclass(obj) or inspect.isfunction(obj)):
            continue
        if obj.__module__ != module:
            continue
        names.append(f"{module}.{name}")
        if inspect.isclass(obj):
            names.extend(
                f"{module}.{name}.{member}"
                for member, value in vars(obj).items()
                if not member.startswith("_") and (inspect.isfunction(value) or isinstance(value, property))
            )
    return names


@needs_build
def test_every_module_has_its_page_and_a_link_from_the_api_page():
    index = (html_dir() / "book" / "api.html").read_text(encoding="utf-8")
    for module in all_modules():
        assert f'id="module-{module}"' in module_page(module), f"the page of {module} does not document it"
        assert f'href="api/{module}.html"' in index, f"book/api.html does not link to {module}"


@needs_build
def test_every_public_class_function_and_method_has_an_entry():
    missing = [
        name
        for module in all_modules()
        for name in public_entries(module)
        if f'id="{name}"' not in module_page(module)
    ]
    assert len(public_entries("mcs.model.channel")) >= 5
    assert not missing, f"{len(missing)} public names without an entry in the API reference: {missing[:20]}"


def chapter_links(page: str) -> set[str]:
    """The chapters that the "Chapters that use it" line of a module's page links to."""
    blocks = re.findall(rf'<div class="{api_chapters.CHAPTERS_CLASS}[^"]*">(.*?)</div>', page, flags=re.S)
    assert len(blocks) <= 1, "more than one line of chapters"
    hrefs = re.findall(r'href="\.\./\.\./(notebooks/[^"#]+)\.html"', blocks[0]) if blocks else []
    return set(hrefs)


@needs_build
def test_every_module_a_chapter_imports_links_to_that_chapter():
    expected: dict[str, set[str]] = {}
    for path in chapters():
        for module in notebook_imports(path):
            expected.setdefault(module, set()).add(path.relative_to(REPO_ROOT).with_suffix("").as_posix())
    assert len(expected) >= 20
    for module, docs in sorted(expected.items()):
        linked = chapter_links(module_page(module))
        assert docs <= linked, f"{module}: no link to {sorted(docs - linked)}"
    by_module = api_chapters.chapters_by_module()
    for module in all_modules():
        assert chapter_links(module_page(module)) == set(by_module.get(module, ())), module


@needs_build
def test_api_pages_show_no_problems_and_no_paths_of_the_build_machine():
    problems = []
    for page in [html_dir() / "book" / "api.html", *sorted((html_dir() / "book" / "api").glob("*.html"))]:
        text = page.read_text(encoding="utf-8")
        for marker in ('class="problematic"', "system-message", str(REPO_ROOT)):
            if marker in text:
                problems.append(f"{page.name}: {marker}")
    assert not problems, problems
