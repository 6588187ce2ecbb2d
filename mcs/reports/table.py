"""The book's table object and how its cells write numbers, method names and docstrings.

A :class:`Table` is shown as HTML in the book and as monospace text (at most ``width`` characters a
line, wide tables wrapped or split into column blocks) in ``text/plain``, so nbval checks the same
numbers in both forms. :func:`interval` and :func:`mean_interval` write a mean with its 95% interval, and
:func:`docstring` refills a docstring to the page's width (a method's display name is its registered
label, :func:`mcs.experiments.methods.label`).
The tables themselves are in :mod:`mcs.reports.report`, :mod:`mcs.reports.sweep_tables` and
:mod:`mcs.reports.comparisons`.
"""

from __future__ import annotations

import html
import inspect
import math
import textwrap
from dataclasses import dataclass

import numpy as np

from mcs.analysis.stats import mean_ci95
from mcs.core.validation import check_int
from mcs.reports.plotting import NOT_MEASURED

#: The widest printed line that fits the book's page in its monospace font.
TEXT_WIDTH = 80

PM = "\u00b1"  # the plus-minus sign of every interval in a table


@dataclass
class Table:
    """A table of strings shown as HTML in the book and as monospace text in ``text/plain``.

    ``align`` has one letter per column, ``"l"`` or ``"r"`` (default: the first column left, the others
    right). The text form wraps headers and long cells at spaces and, when the columns still do not fit
    in ``width`` characters, repeats the first column in blocks of the others. Book: chapter 9,
    "The committed runs", and every table of chapters 9 and 10.
    """

    columns: tuple[str, ...]
    rows: list[tuple[str, ...]]
    title: str = ""
    notes: tuple[str, ...] = ()
    align: str = ""
    width: int = 88

    def __post_init__(self) -> None:
        self.columns = tuple(str(c) for c in self.columns)
        if not self.columns:
            raise ValueError("Table.columns must name at least one column")
        self.rows = [tuple(str(cell) for cell in row) for row in self.rows]
        bad = [i for i, row in enumerate(self.rows) if len(row) != len(self.columns)]
        if bad:
            raise ValueError(f"Table.rows {bad} do not have one cell per column ({len(self.columns)})")
        self.align = self.align or "l" + "r" * (len(self.columns) - 1)
        if len(self.align) != len(self.columns) or set(self.align) - {"l", "r"}:
            raise ValueError(f"Table.align must be one 'l' or 'r' per column, got {self.align!r}")
        if self.width < 20:
            raise ValueError(f"Table.width must be at least 20 characters, got {self.width}")
        self.notes = tuple(self.notes)

    # ---- text
    def _column_widths(self) -> list[int]:
        """Each column as wide as its header and its longest cell; while the table is wider than
        ``width``, first headers wrap (down to their longest word or the column's longest cell), then
        the widest column's cells wrap at spaces (down to 12 characters or their longest word)."""

        def longest_word(texts) -> int:
            return max([len(w) for text in texts for w in text.split()] + [1])

        cells = [max([len(row[i]) for row in self.rows] + [0]) for i in range(len(self.columns))]
        widths = [max(len(c), w) for c, w in zip(self.columns, cells, strict=True)]
        excess = sum(widths) + 2 * (len(widths) - 1) - self.width
        floors = [max(cells[i], longest_word([c])) for i, c in enumerate(self.columns)]
        for i in sorted(range(len(widths)), key=lambda i: floors[i] - widths[i]):
            if excess <= 0:
                break
            cut = min(widths[i] - floors[i], excess)
            widths[i] -= cut
            excess -= cut
        floors = [
            max(min(12, w), longest_word([c, *(row[i] for row in self.rows)]))
            for i, (c, w) in enumerate(zip(self.columns, widths, strict=True))
        ]
        while excess > 0:  # one character at a time from the widest column that can still wrap
            shrinkable = [i for i in range(len(widths)) if widths[i] > floors[i]]
            if not shrinkable:
                break
            widths[max(shrinkable, key=lambda i: widths[i])] -= 1
            excess -= 1
        return widths

    def _render_block(self, columns: list[int], widths: list[int]) -> list[str]:
        def wrap(text: str, width: int) -> list[str]:
            return textwrap.wrap(text, width, break_long_words=False, break_on_hyphens=False) or [""]

        def line(cells: list[str], heading: bool = False) -> list[str]:
            parts = [wrap(cell, widths[i]) for cell, i in zip(cells, columns, strict=True)]
            height = max(len(p) for p in parts)
            out = []
            for k in range(height):
                pieces = []
                for p, i in zip(parts, columns, strict=True):
                    text = p[k] if k < len(p) else ""
                    right = self.align[i] == "r" and not heading
                    pieces.append(text.rjust(widths[i]) if right else text.ljust(widths[i]))
                out.append("  ".join(pieces).rstrip())
            return out

        head = line([self.columns[i] for i in columns], heading=True)
        rule = "  ".join("-" * widths[i] for i in columns)
        return head + [rule] + [text for row in self.rows for text in line([row[i] for i in columns])]

    def text(self) -> str:
        """The monospace text form (what ``repr`` and nbval's ``text/plain`` show)."""
        widths = self._column_widths()
        blocks, current = [], [0]
        for i in range(1, len(self.columns)):
            if current != [0] and sum(widths[j] + 2 for j in current) + widths[i] > self.width:
                blocks.append(current)
                current = [0]
            current.append(i)
        blocks.append(current)
        lines = textwrap.wrap(self.title, self.width) if self.title else []
        for k, block in enumerate(blocks):
            if k:
                lines.append("")
            lines += self._render_block(block, widths)
        for note in self.notes:
            lines += textwrap.wrap(note, self.width, break_long_words=False, break_on_hyphens=False)
        return "\n".join(lines)

    def __repr__(self) -> str:
        return self.text()

    def __str__(self) -> str:
        return self.text()

    # ---- HTML
    def _repr_html_(self) -> str:
        def cell(tag: str, text: str, i: int) -> str:
            style = ' style="text-align: right"' if self.align[i] == "r" and tag == "td" else ""
            return f"<{tag}{style}>{html.escape(text)}</{tag}>"

        head = "".join(cell("th", c, i) for i, c in enumerate(self.columns))
        body = "".join(
            "<tr>" + "".join(cell("td", c, i) for i, c in enumerate(row)) + "</tr>" for row in self.rows
        )
        title = f"<p><strong>{html.escape(self.title)}</strong></p>" if self.title else ""
        notes = "".join(f"<p>{html.escape(n)}</p>" for n in self.notes)
        return (
            f'<div class="mcs-table">{title}<table class="dataframe" style="font-size: 0.85em">'
            f"<thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>{notes}</div>"
        )


# --------------------------------------------------------------------------- the cells


def interval(mean: float, half: float, digits: int = 1) -> str:
    """``"mean ± half"`` rounded to ``digits`` decimals (chapter 9, "Statistics over seeds")."""
    if digits < 0:
        raise ValueError(f"digits must be >= 0, got {digits}")
    return f"{mean:.{digits}f} {PM} {half:.{digits}f}"


def interval_to_its_precision(mean: float, half: float) -> str:
    """``"mean ± half"`` with no more digits than the interval supports: the half-width to one significant
    digit (two where that digit is a 1), the mean to the same place, ``"950 ± 40"`` for 950.2 and 35.2.

    :func:`mcs.reports.runs.compare` prints the runs a reader trains this way: a training run carries the
    last-bit differences of another CPU's kernels through every update, so its tenths differ from machine to
    machine, while digits the interval supports stay put (book: Reproducing the book, "What reproduces
    bitwise, and where"). A NaN half-width (one episode) leaves the mean at one decimal.
    """
    if not math.isfinite(half):
        return interval(mean, half)
    if half <= 0:
        return interval(mean, half, 0)
    exponent = math.floor(math.log10(half))
    digits = 2 if f"{half:e}".startswith("1") else 1
    place = exponent - digits + 1  # the power of ten of the last digit kept
    scale = 10.0**place
    mean_r, half_r = round(mean / scale) * scale, round(half / scale) * scale
    decimals = max(0, -place)
    return f"{mean_r:.{decimals}f} {PM} {half_r:.{decimals}f}"


def mean_interval(values, digits: int = 1) -> str:
    """Mean and 95% t-interval of ``values``, ``"27.3 ± 0.5"``, or ``"not yet measured"`` for no values
    (chapter 9, "Statistics over seeds", eq. eq-ch9-ci; ``mcs.analysis.stats.mean_ci95``)."""
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        return NOT_MEASURED
    mean, half = mean_ci95(values)
    return interval(float(mean), float(half), digits)


def docstring(obj, width: int | None = None) -> str:
    """``obj``'s docstring with each paragraph refilled to ``width`` characters (default
    :data:`~mcs.reports.table.TEXT_WIDTH`), so that a chapter can print it inside the page (chapter 9, "The
    reward curves")."""
    width = TEXT_WIDTH if width is None else width
    check_int("width", width, 20)
    if not obj.__doc__:
        raise ValueError(f"obj: {obj!r} has no docstring")
    paragraphs = inspect.cleandoc(obj.__doc__).split("\n\n")
    return "\n\n".join(textwrap.fill(" ".join(p.split()), width, break_on_hyphens=False) for p in paragraphs)
