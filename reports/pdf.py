"""The PDF renderer: the same :class:`Document` as the HTML page, paginated on A4 with
matplotlib's PDF backend -- text as real (extractable, TrueType-embedded) text, tables as
text, figures as vector graphics.

Owns: a small flow layout (measure every block in inches, fill pages top to bottom, split
long tables across pages with their header repeated, keep a figure with its caption) and
drawing it. Text is drawn with ``parse_math=False`` so user strings survive verbatim.
Does not own: content or statistics.
"""

from __future__ import annotations

import io
import textwrap
from collections.abc import Callable
from dataclasses import dataclass

from dockbench.reports.document import Document, FigureBlock, KeyValues, Paragraph, Table

__all__ = ["render_pdf", "PAGE_IN"]

PAGE_IN = (8.27, 11.69)  # A4 portrait
_MARGIN = (0.55, 0.55, 0.6, 0.6)  # left, right, top, bottom
_W = PAGE_IN[0] - _MARGIN[0] - _MARGIN[1]
_BODY_PT, _SMALL_PT = 8.5, 7.5
_SANS, _MONO = "DejaVu Sans", "DejaVu Sans Mono"
_COLORS = {"p": "#1d2329", "note": "#5b6670", "warn": "#b42318", "fail": "#b42318", "pass": "#1a7f37"}
_MAX_COL_CHARS = 56


def _line_in(pt: float) -> float:
    return pt * 1.32 / 72.0


def _wrap(text: str, width: int) -> list[str]:
    out: list[str] = []
    for para in str(text).splitlines() or [""]:
        out += textwrap.wrap(para, width=max(width, 8), break_long_words=True,
                             break_on_hyphens=False, replace_whitespace=False) or [""]
    return out


@dataclass
class _Flow:
    """A measured piece of a page: its height and how to draw it at a given top (inches)."""

    height: float
    draw: Callable[..., None]
    figure: FigureBlock | None = None
    keep_with_next: bool = False


def _text_flow(text: str, *, pt: float = _BODY_PT, color: str = "#1d2329", weight: str = "normal",
               family: str = _SANS, indent: float = 0.0, space_after: float = 0.06,
               keep_with_next: bool = False) -> _Flow:
    chars = int((_W - indent) * 72 / (pt * (0.60 if family == _MONO else 0.52)))
    lines = _wrap(text, chars)
    lh = _line_in(pt)

    def draw(page, top: float) -> None:
        for i, line in enumerate(lines):
            page.text(_MARGIN[0] + indent, PAGE_IN[1] - top - (i + 0.8) * lh, line, fontsize=pt,
                      color=color, weight=weight, family=family, parse_math=False,
                      transform=page.dpi_scale_trans, va="baseline")

    return _Flow(len(lines) * lh + space_after, draw, keep_with_next=keep_with_next)


def _kv_flows(b: KeyValues) -> list[_Flow]:
    key_w = min(max((len(k) for k, _ in b.items), default=8), 28) * _SMALL_PT * 0.55 / 72 + 0.15
    family = _MONO if b.mono else _SANS
    chars = int((_W - key_w) * 72 / (_SMALL_PT * (0.60 if b.mono else 0.52)))
    lh = _line_in(_SMALL_PT)
    flows = []
    for k, v in b.items:
        lines = _wrap(v, chars)

        def draw(page, top, k=k, lines=lines):
            y = PAGE_IN[1] - top - 0.8 * lh
            page.text(_MARGIN[0], y, k, fontsize=_SMALL_PT, color="#5b6670", family=_SANS,
                      parse_math=False, transform=page.dpi_scale_trans, va="baseline")
            for i, line in enumerate(lines):
                page.text(_MARGIN[0] + key_w, y - i * lh, line, fontsize=_SMALL_PT, family=family,
                          parse_math=False, transform=page.dpi_scale_trans, va="baseline")

        flows.append(_Flow(len(lines) * lh, draw))
    if flows:
        flows[-1].height += 0.08
    return flows


def _table_layout(t: Table) -> tuple[list[int], float]:
    """Column widths (characters) and the monospace font size that fits the page width."""
    widths = []
    for j, col in enumerate(t.columns):
        longest_word = max((len(w) for w in col.split()), default=1)
        cells = max((len(r[j].text) for r in t.rows if j < len(r)), default=0)
        cap = 10**6 if j == 0 else _MAX_COL_CHARS
        widths.append(max(min(max(cells, len(col) if len(col) <= 14 else 0), cap), longest_word, 1))
    total = sum(widths) + 2 * (len(widths) - 1)
    pt = max(4.2, min(7.5, _W * 72 / (0.602 * total)))
    if 0.602 * total * pt / 72 > _W:  # still too wide at the smallest size: narrow the widest columns
        room = int(_W * 72 / (0.602 * pt)) - 2 * (len(widths) - 1)
        while sum(widths) > room and max(widths[1:], default=0) > 12:
            j = 1 + max(range(len(widths) - 1), key=lambda i: widths[i + 1])
            widths[j] -= 1
    return widths, pt


def _table_flows(t: Table) -> list[_Flow]:
    """One monospace text line per table line (cells padded to their column), so a table
    costs a few text objects per row, and the extracted text reads row by row."""
    widths, pt = _table_layout(t)
    lh = _line_in(pt)
    numeric = [j not in t.text_columns and any(isinstance(r[j].sort, (int, float)) for r in t.rows if j < len(r))
               for j in range(len(widths))]

    def lines_of(texts: list[str], align: bool) -> list[str]:
        cells = [_wrap(s, widths[j]) if j else [s] for j, s in enumerate(texts)]
        n = max(len(c) for c in cells)
        out = []
        for i in range(n):
            parts = []
            for j, c in enumerate(cells):
                piece = c[i] if i < len(c) else ""
                parts.append(piece.rjust(widths[j]) if align and numeric[j] else piece.ljust(widths[j]))
            out.append("  ".join(parts).rstrip())
        return out

    def row_flow(lines: list[str], *, rule: bool = False, family: str = _MONO, weight: str = "normal") -> _Flow:
        def draw(page, top):
            y0 = PAGE_IN[1] - top
            for i, line in enumerate(lines):
                page.text(_MARGIN[0], y0 - (i + 0.8) * lh, line, fontsize=pt, family=family, weight=weight,
                          parse_math=False, transform=page.dpi_scale_trans, va="baseline")
            if rule:
                page.add_artist(_hline(page, y0 - len(lines) * lh - 0.02))

        return _Flow(len(lines) * lh + (0.04 if rule else 0.0), draw)

    header = row_flow(lines_of(list(t.columns), align=False), rule=True)
    flows: list[_Flow] = []
    for glabel, rows in t.groups:
        if glabel:
            flows.append(row_flow([glabel], family=_SANS, weight="bold"))
        flows += [row_flow(lines_of([c.text for c in r], align=True)) for r in rows]
    for f in flows:
        f.header = header  # type: ignore[attr-defined]  # repeated after a page break
    return [header, *flows]


def _hline(page, y_in: float):
    from matplotlib.lines import Line2D

    return Line2D([_MARGIN[0], PAGE_IN[0] - _MARGIN[1]], [y_in, y_in], transform=page.dpi_scale_trans,
                  color="#999999", lw=0.5)


def _figure_flow(b: FigureBlock) -> _Flow:
    scale = min(1.0, _W / b.size_in[0])
    return _Flow(b.size_in[1] * scale + 0.05, lambda page, top: None, figure=b, keep_with_next=True)


def _flows(doc: Document) -> list[_Flow]:
    flows: list[_Flow] = [
        _text_flow(doc.title, pt=16, weight="bold", space_after=0.04),
        _text_flow(doc.subtitle, pt=_BODY_PT, color="#5b6670", space_after=0.15)]
    for s in doc.sections:
        flows.append(_text_flow(s.title, pt=12, weight="bold", color="#1f5f8b", space_after=0.08,
                                keep_with_next=True))
        for b in s.blocks:
            if isinstance(b, Paragraph):
                flows.append(_text_flow(b.text, color=_COLORS.get(b.kind, "#1d2329"),
                                        weight="bold" if b.kind in ("pass", "fail") else "normal"))
            elif isinstance(b, KeyValues):
                flows += _kv_flows(b)
            elif isinstance(b, Table):
                tf = _table_flows(b)
                tf[0].keep_with_next = True
                flows += tf
                if b.caption:
                    flows.append(_text_flow(b.caption, pt=_SMALL_PT, color="#5b6670", space_after=0.14))
                else:
                    flows[-1].height += 0.12
            elif isinstance(b, FigureBlock):
                flows.append(_figure_flow(b))
                if b.caption:
                    flows.append(_text_flow(b.caption, pt=_SMALL_PT, color="#5b6670", space_after=0.16))
        flows.append(_Flow(0.12, lambda page, top: None))
    return flows


def _paginate(flows: list[_Flow]) -> list[list[_Flow]]:
    avail = PAGE_IN[1] - _MARGIN[2] - _MARGIN[3]
    pages: list[list[_Flow]] = [[]]
    used = 0.0
    i = 0
    while i < len(flows):
        f = flows[i]
        need = f.height
        j = i
        while flows[j].keep_with_next and j + 1 < len(flows):  # a heading with what follows it
            j += 1
            need += flows[j].height
        if need > avail:  # a chain longer than a page cannot be kept together
            need = f.height
        if used + need > avail and pages[-1]:
            pages.append([])
            used = 0.0
            header = getattr(f, "header", None)
            if header is not None and f is not header:
                pages[-1].append(header)
                used += header.height
        pages[-1].append(f)
        used += f.height
        i += 1
    return pages


def _draw_page(page, flows: list[_Flow], footer: str) -> None:
    """Text at absolute positions; figures in subfigures of one gridspec (constrained layout)."""
    avail = PAGE_IN[1] - _MARGIN[2] - _MARGIN[3]
    if any(f.figure is not None for f in flows):
        # one gridspec row per figure and one per run of text between figures: the layout
        # solver's cost grows with the rows, and text needs none
        rows: list[tuple[float, FigureBlock | None]] = []
        for f in flows:
            if f.figure is None and rows and rows[-1][1] is None:
                rows[-1] = (rows[-1][0] + f.height, None)
            else:
                rows.append((f.height, f.figure))
        rows.append((max(avail - sum(h for h, _ in rows), 0.01), None))
        gs = page.add_gridspec(len(rows), 1, height_ratios=[max(h, 1e-3) for h, _ in rows], hspace=0)
        for k, (_, fig) in enumerate(rows):
            if fig is not None:
                fig.draw(page.add_subfigure(gs[k]))
    top = _MARGIN[2]
    for f in flows:
        f.draw(page, top)
        top += f.height
    page.text(PAGE_IN[0] / 2, _MARGIN[3] / 2, footer, fontsize=6.5, color="#8a949c", ha="center",
              family=_SANS, parse_math=False, transform=page.dpi_scale_trans)


def render_pdf(doc: Document) -> bytes:
    """The document as PDF bytes (no creation date, so rebuilds differ only in their text)."""
    import matplotlib.pyplot as plt
    from matplotlib.backends.backend_pdf import PdfPages

    from dockbench.reports import plots

    pages = _paginate(_flows(doc))
    buf = io.BytesIO()
    rect = (_MARGIN[0] / PAGE_IN[0], _MARGIN[3] / PAGE_IN[1], _W / PAGE_IN[0],
            (PAGE_IN[1] - _MARGIN[2] - _MARGIN[3]) / PAGE_IN[1])
    with plt.rc_context(plots.STYLE), PdfPages(buf, metadata={
            "Title": doc.title, "Subject": doc.subtitle, "Creator": "dockbench", "CreationDate": None}) as pdf:
        for n, flows in enumerate(pages, 1):
            page = plt.figure(figsize=PAGE_IN)
            if any(f.figure is not None for f in flows):  # text-only pages need no layout engine
                page.set_layout_engine("constrained", rect=rect, h_pad=0.02, w_pad=0.02, hspace=0, wspace=0)
            try:
                _draw_page(page, flows, f"{doc.title} — page {n} of {len(pages)}")
                pdf.savefig(page)
            finally:
                plt.close(page)
    return buf.getvalue()
