"""Escaping text for each output format dockbench writes: one function per format.

Owns: making any string -- a controller id, a sea state's name, an error message, read from
a run directory that may have been made or edited by anyone -- safe in the format it is
written to: a terminal (or a log). Ids and names are checked where they enter
(``dockbench.ids``); the writers escape anyway, because a run directory read back is data.
Does not own HTML, which Jinja2's autoescape handles in the reports.
"""

from __future__ import annotations

import unicodedata

__all__ = ["terminal"]

_BIDI = frozenset("\u061c\u200e\u200f\u202a\u202b\u202c\u202d\u202e\u2066\u2067\u2068\u2069")


def _unsafe_on_terminal(ch: str) -> bool:
    """C0 and C1 controls and DEL (Cc), lone surrogates (Cs), line and paragraph separators
    (Zl, Zp) and the bidirectional overrides that reorder what a reader sees."""
    return unicodedata.category(ch) in ("Cc", "Cs", "Zl", "Zp") or ch in _BIDI


def _escaped(ch: str) -> str:
    """``ch`` as Python writes it in a literal: ``\\x1b``, ``\\n``, ``\\u202e``, ``\\ud800``."""
    return ascii(ch)[1:-1]


def terminal(text: object, *, multiline: bool = False) -> str:
    """``text`` safe to print on a terminal or into a log: every control character (C0, C1,
    DEL -- so no ANSI escape sequence), lone surrogate, line separator and bidi override is
    replaced by its Python escape (``\\x1b``, ``\\u202e``).

    Args:
        text: anything; ``str(text)`` is escaped.
        multiline: keep ``\\n`` (a block of lines meant as such); otherwise a newline is
            escaped too, so one cell or message stays one line.

    Returns:
        The escaped text: printable characters, spaces (and ``\\n`` if ``multiline``).
    """
    s = str(text)
    if s.isprintable() and "\u2028" not in s and "\u2029" not in s and not _BIDI.intersection(s):
        return s  # the common case: nothing to do
    return "".join(_escaped(ch) if _unsafe_on_terminal(ch) and not (multiline and ch == "\n") else ch
                   for ch in s)
