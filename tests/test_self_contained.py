"""The book and the package are self-contained: they cite only what their readers have.

- No text file of the repository refers to the team's internal working notes or to issue numbers
  of the tracker: every decision the code relies on is stated, with its reason, on the book's page
  ``book/decisions.md``, and the code points there (or at a chapter) by section name.
- Every ``decision-...`` label that a page or a chapter references exists on ``book/decisions.md``,
  and every entry of that page is referenced from a chapter or from a docstring or comment of the
  code, so no entry is an orphan.
- Every pointer of the form ``(book: Modelling decisions, 'Heading')``, ``(book: Errata, 'Heading')``
  or ``(book: chapter N, 'Heading')`` in ``mcs/`` and ``tests/`` names a heading that exists.

The forbidden patterns are assembled from pieces below, so that this file does not match them.
"""

from __future__ import annotations

import functools
import json
import re
import subprocess
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
SCANNED_DIRS = ("mcs", "tests", "notebooks", "book", "scripts", ".ci")
SCANNED_FILES = ("README.md", "_toc.yml", "_config.yml", "Makefile", "pyproject.toml")
SKIPPED_PARTS = {"_build", ".venv", ".git", "__pycache__", ".ipynb_checkpoints", ".pytest_cache", "runs"}
BINARY_SUFFIXES = {".png", ".jpg", ".jpeg", ".gif", ".pdf", ".pt", ".npz", ".npy", ".pkl", ".zip", ".gz"}

_WORD = "SP" + "EC"
# case-insensitive (matched against the lower-cased text): the word followed by " section", ".md" or
# "-<digit>"; the shared folder one level up; the word for a tracker entry followed by a number. Three
# patterns with a literal start each, which the regex engine searches fast.
FORBIDDEN_ANY_CASE = (
    re.compile(_WORD.lower() + r"(?: section|\.md|-[0-9])"),
    re.compile(r"\.\./" + "sha" + "red"),
    re.compile("iss" + r"ue [0-9]"),
)
# case-sensitive: the word in capitals on its own
FORBIDDEN_WORD = re.compile(r"\b" + _WORD + r"\b")
FORBIDDEN_PATH = "/" + "work" + "/" + "shared"

DECISIONS_PAGE = REPO_ROOT / "book" / "decisions.md"
ERRATA_PAGE = REPO_ROOT / "book" / "errata.md"
LABEL_TARGET = re.compile(r"^\((decision-[a-z0-9-]+)\)=\s*$", re.MULTILINE)
LABEL_USE = re.compile(r"(?<![\w(-])(decision-[a-z0-9]+(?:-[a-z0-9]+)*)")
HEADING = re.compile(r"^#{1,6} (.+?)\s*$", re.MULTILINE)
POINTER = re.compile(r"\(book: (Modelling decisions|Errata|chapter (\d+)), ['\"]([^'\"]+)['\"]")
EXTRA_HEADING = re.compile(r"(?:,| and) ['\"]([^'\"]+)['\"]")


def _git_files() -> list[str] | None:
    """Tracked files and untracked files that git does not ignore; None without a git checkout."""
    try:
        out = subprocess.run(
            ["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"],
            cwd=REPO_ROOT,
            capture_output=True,
            check=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    return [name for name in out.decode("utf-8").split("\0") if name]


def _walk_files() -> list[str]:
    names = []
    for top in SCANNED_DIRS:
        for path in (REPO_ROOT / top).rglob("*"):
            if path.is_file() and not SKIPPED_PARTS & set(path.relative_to(REPO_ROOT).parts):
                names.append(path.relative_to(REPO_ROOT).as_posix())
    names.extend(name for name in SCANNED_FILES if (REPO_ROOT / name).is_file())
    return names


@functools.lru_cache(maxsize=1)
def scanned_files() -> tuple[Path, ...]:
    names = _git_files()
    if names is None:
        names = _walk_files()
    chosen = []
    for name in sorted(set(names)):
        parts = Path(name).parts
        if not (name in SCANNED_FILES or parts[0] in SCANNED_DIRS):
            continue
        if SKIPPED_PARTS & set(parts) or Path(name).suffix.lower() in BINARY_SUFFIXES:
            continue
        path = REPO_ROOT / name
        if path.is_file():
            chosen.append(path)
    return tuple(chosen)


def read_text(path: Path) -> str | None:
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        return None  # not a text file


def offends(text: str) -> bool:
    lower = text.lower()
    return (
        any(pattern.search(lower) for pattern in FORBIDDEN_ANY_CASE)
        or (_WORD in text and FORBIDDEN_WORD.search(text) is not None)
        or FORBIDDEN_PATH in text
    )


def offending_lines(text: str) -> list[str]:
    if not offends(text):
        return []  # the common case, without splitting a large file into lines
    return [
        f"{number}: {line.strip()[:120]}" for number, line in enumerate(text.splitlines(), 1) if offends(line)
    ]


# ------------------------------------------------------------------ no internal references


def test_the_scan_sees_the_repository():
    names = {path.relative_to(REPO_ROOT).as_posix() for path in scanned_files()}
    for expected in (
        "mcs/envs/vector_env.py",
        "book/decisions.md",
        "book/errata.md",
        "tests/test_errata.py",
        "notebooks/06_pomdp_environment.ipynb",
        "README.md",
        "_toc.yml",
    ):
        assert expected in names, f"{expected} is not scanned"


def test_no_file_cites_internal_notes_or_issue_numbers():
    problems = {}
    for path in scanned_files():
        text = read_text(path)
        if text is None:
            continue
        lines = offending_lines(text)
        if lines:
            problems[path.relative_to(REPO_ROOT).as_posix()] = lines[:5]
    assert not problems, "references that readers cannot follow:\n" + "\n".join(
        f"{name}:{line}" for name, lines in problems.items() for line in lines
    )


@pytest.mark.parametrize(
    "line, bad",
    [
        ("as " + _WORD + " section 3 settles it", True),
        ("see " + _WORD.lower() + ".md", True),
        ("the " + _WORD + "-8 preset", True),
        ("(" + _WORD + ")", True),
        ("see ../" + "shared/notes", True),
        ("fixed in " + "Issue" + " 3", True),
        ("read " + FORBIDDEN_PATH + "/x", True),
        ("the kernelspec of the notebook", False),
        ("AGENT_SPACES and a Box spec", False),
        ("budget_spec: {}", False),
        ("an issue with the uplink", False),
    ],
)
def test_the_patterns(line, bad):
    assert bool(offending_lines(line)) is bad


# ------------------------------------------------------------------ the decision labels


@functools.lru_cache(maxsize=1)
def decision_labels() -> tuple[str, ...]:
    return tuple(LABEL_TARGET.findall(DECISIONS_PAGE.read_text(encoding="utf-8")))


def headings(text: str) -> set[str]:
    return {heading.strip() for heading in HEADING.findall(text)}


def notebook_markdown(path: Path) -> str:
    cells = json.loads(path.read_text(encoding="utf-8"))["cells"]
    return "\n".join("".join(cell["source"]) for cell in cells if cell["cell_type"] == "markdown")


def chapter_path(number: int) -> Path:
    matches = sorted((REPO_ROOT / "notebooks").glob(f"{number:02d}_*.ipynb"))
    assert len(matches) == 1, f"no single notebook for chapter {number}"
    return matches[0]


def label_heading(label: str) -> str:
    """The heading right below the target ``(label)=`` on the decisions page."""
    text = DECISIONS_PAGE.read_text(encoding="utf-8")
    after = text.split(f"({label})=", 1)[1].lstrip("\n")
    first = after.splitlines()[0]
    assert first.startswith("## "), f"({label})= is not directly above a heading"
    return first[3:].strip()


def code_pointers() -> list[tuple[Path, str, str]]:
    """(file, page, heading) of every ``(book: <page>, '<heading>' ...)`` pointer in mcs/ and tests/."""
    pointers = []
    for path in scanned_files():
        if path.suffix != ".py" or path.relative_to(REPO_ROOT).parts[0] not in ("mcs", "tests"):
            continue
        if path == Path(__file__).resolve():
            continue  # its docstring shows the form of a pointer
        text = re.sub(r"\n\s*#?\s*", " ", read_text(path) or "")  # pointers may wrap over lines
        for match in POINTER.finditer(text):
            page = match.group(1)
            pointers.append((path, page, match.group(3)))
            tail = text[match.end() : match.end() + 200].split(")", 1)[0]
            pointers.extend((path, page, extra) for extra in EXTRA_HEADING.findall(tail))
    return pointers


def test_the_decisions_page_has_its_entries():
    labels = decision_labels()
    assert len(labels) >= 15
    assert len(set(labels)) == len(labels), "a decision label is defined twice"
    for label in labels:
        label_heading(label)


def test_every_referenced_decision_label_exists():
    defined = set(decision_labels())
    sources = [
        path
        for path in scanned_files()
        if path.suffix in (".md", ".ipynb") and path.relative_to(REPO_ROOT).parts[0] in ("book", "notebooks")
    ]
    missing = {}
    for path in sources:
        text = notebook_markdown(path) if path.suffix == ".ipynb" else path.read_text(encoding="utf-8")
        used = set(LABEL_USE.findall(text)) - defined
        if used:
            missing[path.relative_to(REPO_ROOT).as_posix()] = sorted(used)
    assert not missing, f"decision labels referenced but not on book/decisions.md: {missing}"


def test_every_decision_entry_is_referenced_from_a_chapter_or_the_code():
    chapters = "\n".join(
        notebook_markdown(path) for path in sorted((REPO_ROOT / "notebooks").glob("*.ipynb"))
    )
    referenced_in_chapters = set(LABEL_USE.findall(chapters))
    pointed_at = {heading for _, page, heading in code_pointers() if page == "Modelling decisions"}
    orphans = [
        label
        for label in decision_labels()
        if label not in referenced_in_chapters and label_heading(label) not in pointed_at
    ]
    assert not orphans, f"entries of book/decisions.md that no chapter or docstring references: {orphans}"


def test_code_pointers_name_existing_headings():
    pages = {
        "Modelling decisions": headings(DECISIONS_PAGE.read_text(encoding="utf-8")),
        "Errata": headings(ERRATA_PAGE.read_text(encoding="utf-8")),
    }
    pointers = code_pointers()
    assert len(pointers) >= 30
    wrong = []
    for path, page, heading in pointers:
        if page.startswith("chapter"):
            names = headings(notebook_markdown(chapter_path(int(page.split()[1]))))
        else:
            names = pages[page]
        if heading not in names:
            wrong.append(f"{path.relative_to(REPO_ROOT)}: ({page}, {heading!r})")
    assert not wrong, "pointers to headings that do not exist:\n" + "\n".join(wrong)
