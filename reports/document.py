"""The report as data: sections of paragraphs, tables and figures, rendered twice (HTML, PDF).

Owns: the block types both renderers understand, so that the HTML page and the PDF carry the
same content by construction, and number formatting shared by them. Strings here are plain
text (never markup): the HTML renderer escapes them, the PDF renderer draws them verbatim.
Does not own: what goes into a report (``content``, ``compare``) or rendering.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

__all__ = ["Cell", "Paragraph", "KeyValues", "Table", "FigureBlock", "Section", "Document",
           "fmt", "fmt_ci", "fmt_pct_ci", "fmt_p", "cell"]


@dataclass(frozen=True)
class Cell:
    """One table cell: its text and the value it sorts by (None sorts last)."""

    text: str
    sort: float | str | None = None
    tone: str = ""
    """"", "good", "bad" or "muted": a hint for colour in HTML (PDF ignores it)."""


def cell(text: Any, sort: float | str | None = None, tone: str = "") -> Cell:
    if isinstance(sort, float) and not math.isfinite(sort):
        sort = None
    return Cell("" if text is None else str(text), sort, tone)


@dataclass
class Paragraph:
    text: str
    kind: str = "p"
    """"p" (prose), "note" (a remark), "warn" (something the reader must not miss) or "pass"/"fail"."""


@dataclass
class KeyValues:
    """A two-column list of facts (provenance, header)."""

    items: list[tuple[str, str]]
    mono: bool = False


@dataclass
class Table:
    columns: list[str]
    groups: list[tuple[str | None, list[list[Cell]]]]
    """(label, rows): rows of a labelled group are shown apart (e.g. the privileged bound)."""
    caption: str = ""
    sortable: bool = True
    key: str = ""
    text_columns: tuple[int, ...] = ()
    """Columns shown as text (left-aligned, wrapping) even though they sort by a number."""

    @property
    def rows(self) -> list[list[Cell]]:
        return [r for _, rows in self.groups for r in rows]


@dataclass
class FigureBlock:
    key: str
    draw: Callable[[Any], None]
    """Draws into a matplotlib Figure or SubFigure of ``size_in``."""
    size_in: tuple[float, float]
    caption: str = ""
    alt: str = ""


Block = Paragraph | KeyValues | Table | FigureBlock


@dataclass
class Section:
    key: str
    title: str
    blocks: list[Block] = field(default_factory=list)


@dataclass
class Document:
    title: str
    subtitle: str
    sections: list[Section]
    built: str = ""
    """When the report was built (the one line allowed to differ between rebuilds)."""
    footer: str = ("from the run directory alone (results.sqlite, manifest.json, summary.json); "
                   "rebuild with `dockbench report DIR`")


def fmt(v: Any, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    if isinstance(v, int) and not isinstance(v, bool):
        return str(v)
    return f"{float(v):.{digits}f}"


def fmt_ci(v: Any, ci: Sequence[float] | None, digits: int = 3) -> str:
    """``0.321 [0.300, 0.340]``; the point alone without an interval; ``–`` without a value,
    and for an end of the interval that the sample cannot give (``0.45 [0.31, –]``)."""
    if v is None:
        return "–"
    if not ci or all(x is None for x in ci):
        return fmt(v, digits)
    return f"{fmt(v, digits)} [{fmt(ci[0], digits)}, {fmt(ci[1], digits)}]"


def fmt_pct_ci(p: float | None, ci: Sequence[float] | None) -> str:
    if p is None:
        return "–"
    if not ci:
        return f"{100 * p:.1f}"
    return f"{100 * p:.1f} [{100 * ci[0]:.1f}, {100 * ci[1]:.1f}]"


def fmt_p(p: float | None) -> str:
    if p is None or not math.isfinite(p):
        return "–"
    return "<0.001" if p < 1e-3 else f"{p:.3f}"
