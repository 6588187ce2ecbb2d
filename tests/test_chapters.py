"""The results chapters read as a book: short visible cells, the paper's figures told apart from the
book's, and no reference to documents outside the book.

Chapters 9, 10 and 11 call ``mcs.reports.plotting``, ``mcs.reports.report`` and
``mcs.reports.comparisons``; a code cell that is longer than ``MAX_LINES`` lines must be tagged
``hide-input`` (the page then shows its output with a "show code" toggle), so the reader never
scrolls through plotting or table-formatting code.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

NOTEBOOKS = Path(__file__).resolve().parent.parent / "notebooks"
CHAPTERS = (
    "09_training_and_convergence.ipynb",
    "10_uavs_and_cpu_frequency.ipynb",
    "11_how_far_from_optimal.ipynb",
)
MAX_LINES = 10


def cells(name: str) -> list[dict]:
    return json.loads((NOTEBOOKS / name).read_text())["cells"]


def source(cell: dict) -> str:
    return "".join(cell["source"])


@pytest.mark.parametrize("name", CHAPTERS)
def test_no_long_visible_code_cell(name):
    long = [
        (cell.get("id"), len(source(cell).splitlines()))
        for cell in cells(name)
        if cell["cell_type"] == "code"
        and len(source(cell).splitlines()) > MAX_LINES
        and "hide-input" not in cell["metadata"].get("tags", [])
    ]
    assert not long, f"{name}: code cells over {MAX_LINES} lines without the hide-input tag: {long}"


@pytest.mark.parametrize("name", CHAPTERS)
def test_figure_cells_are_hidden_named_and_short(name):
    figures = [cell for cell in cells(name) if "figure" in cell["metadata"].get("mystnb", {})]
    assert figures
    for cell in figures:
        assert "hide-input" in cell["metadata"].get("tags", []), cell["metadata"]["mystnb"]["figure"]["name"]
        assert cell["metadata"]["mystnb"]["figure"]["name"].startswith("fig-ch")
        assert len(source(cell).splitlines()) <= 5  # a call of mcs.reports.plotting, not plotting code


@pytest.mark.parametrize("name", CHAPTERS)
def test_the_papers_figures_are_named_as_the_papers(name):
    """ "Fig. N" in the text is the paper's ("the paper's Fig. 5", "its Fig. 6"); the book's own figures
    are referred to with {numref}."""
    for cell in cells(name):
        if cell["cell_type"] != "markdown":
            continue
        text = " ".join(source(cell).split())
        for match in re.finditer(r"Fig\. \d", text):
            before = text[max(0, match.start() - 40) : match.start()]
            assert re.search(r"(paper's|its|paper's text for) (Fig\. \d and )?$", before), (
                f"{name}: 'Fig. N' not marked as the paper's: ...{before}{match.group(0)}"
            )
