"""The HTML renderer: one self-contained page (inline CSS, inline SVG figures, a small inline
sorting script; nothing fetched from anywhere), from a :class:`Document`.

Owns: turning blocks into the Jinja2 template's context and figures into inline SVG. Every
string of the document is escaped by Jinja2's autoescape; the only markup not escaped is the
SVG matplotlib writes (which escapes its own text). Does not own: content or statistics.
"""

from __future__ import annotations

import re
from typing import Any

from dockbench import __version__
from dockbench.reports.document import Document, FigureBlock, KeyValues, Paragraph, Table

__all__ = ["render_html", "figure_to_svg"]


def _environment():
    import jinja2

    return jinja2.Environment(
        loader=jinja2.PackageLoader("dockbench.reports", "templates"),
        autoescape=True,  # every template here is HTML: escape always, whatever the file name
        undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True, keep_trailing_newline=True)


_SVG_ID = re.compile(r'(\bid="|url\(#|href="#)([^")]+)')
_SVG_TAG = re.compile(r"<[^>]+>")


def _scope_ids(svg: str, prefix: str) -> str:
    """Every element id of ``svg``, and every reference to one (``url(#..)``, ``href="#.."``),
    with ``prefix``: matplotlib numbers ids per figure (``figure_1``, ``axes_1``, glyphs and
    clip paths), so several inline figures would repeat them in one page. Only inside tags:
    text nodes keep what they say (matplotlib escapes their ``<``, so no tag starts in one)."""
    def in_tag(tag: re.Match) -> str:
        return _SVG_ID.sub(lambda m: f"{m.group(1)}{prefix}{m.group(2)}", tag.group())

    return _SVG_TAG.sub(in_tag, svg)


def figure_to_svg(block: FigureBlock, id_prefix: str = "") -> str:
    """Draw a figure block into a new figure of its size and return the inline SVG (its ids
    prefixed with ``id_prefix``)."""
    import matplotlib.pyplot as plt

    from dockbench.reports import plots

    with plt.rc_context(plots.STYLE):
        fig = plt.figure(figsize=block.size_in, layout="constrained")
        try:
            block.draw(fig)
        except Exception:
            plt.close(fig)
            raise
        svg = plots.figure_svg(fig)
    return _scope_ids(svg, id_prefix) if id_prefix else svg


def _text_columns(t: Table) -> list[bool]:
    """Columns with no numeric sort value anywhere are text (left-aligned)."""
    out = []
    for j in range(len(t.columns)):
        out.append(j in t.text_columns
                   or not any(isinstance(r[j].sort, (int, float)) for r in t.rows if j < len(r)))
    return out


def _blocks(doc: Document) -> list[dict[str, Any]]:
    from markupsafe import Markup

    sections = []
    figures = 0
    for s in doc.sections:
        blocks = []
        for b in s.blocks:
            if isinstance(b, Paragraph):
                blocks.append({"type": "paragraph", "obj": b})
            elif isinstance(b, KeyValues):
                blocks.append({"type": "keyvalues", "obj": b})
            elif isinstance(b, Table):
                blocks.append({"type": "table", "obj": b, "text_cols": _text_columns(b)})
            elif isinstance(b, FigureBlock):
                # matplotlib's SVG writer escapes its text nodes, so the markup is trusted here
                figures += 1
                svg = figure_to_svg(b, id_prefix=f"f{figures}-")
                blocks.append({"type": "figure", "obj": b, "svg": Markup(svg)})
        sections.append({"key": s.key, "title": s.title, "blocks": blocks})
    return sections


def render_html(doc: Document, template: str = "report.html.j2") -> str:
    return _environment().get_template(template).render(doc=doc, sections=_blocks(doc),
                                                        version=__version__)
