"""Escaping text for each output format dockbench writes: one function per format.

Owns: making any string -- a controller id, a sea state's name, an error message, read from
a run directory that may have been made or edited by anyone -- safe in the format it is
written to: a terminal, GitHub workflow commands, XML 1.0, a TOML key, a Markdown table cell,
a CSV cell. Ids and names are checked where they enter (``dockbench.ids``); the writers
escape anyway, because a run directory read back is data. Does not own HTML, which Jinja2's
autoescape handles in the reports.
"""

from __future__ import annotations

import re
import unicodedata

__all__ = ["terminal", "github_data", "github_property", "xml_chars", "toml_key", "markdown_cell", "csv_cell"]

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


def github_data(text: object) -> str:
    """The message of a GitHub workflow command (``::error title=...::MESSAGE``), escaped as
    GitHub's runner unescapes it (``%`` -> ``%25``, CR -> ``%0D``, LF -> ``%0A``), and other
    control characters as :func:`terminal` does: one line that cannot start a second command.

    Args:
        text: anything; ``str(text)`` is escaped.

    Returns:
        The escaped message, one line.
    """
    s = str(text).replace("%", "%25").replace("\r", "%0D").replace("\n", "%0A")
    return terminal(s)


def github_property(text: object) -> str:
    """A property value of a workflow command (``title=VALUE``): :func:`github_data`, plus
    ``:`` -> ``%3A`` and ``,`` -> ``%2C``, which would end the value.

    Args:
        text: anything; ``str(text)`` is escaped.

    Returns:
        The escaped property value, one line.
    """
    return github_data(text).replace(":", "%3A").replace(",", "%2C")


_XML_ILLEGAL = re.compile("[^\t\n\r\u0020-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")


def xml_chars(text: object) -> str:
    """``text`` with each character XML 1.0 cannot carry (controls other than tab, LF, CR;
    lone surrogates; U+FFFE, U+FFFF) replaced by its Python escape (``\\x00``); the markup
    characters are left to the XML writer (``xml.etree`` escapes them).

    Args:
        text: anything; ``str(text)`` is escaped.

    Returns:
        Text every character of which XML 1.0 allows.
    """
    return _XML_ILLEGAL.sub(lambda m: _escaped(m.group()), str(text))


_TOML_BARE = re.compile(r"[A-Za-z0-9_-]+")
_TOML_SHORT = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r"}


def toml_key(key: str) -> str:
    """``key`` as one TOML key: bare when it is letters, digits, ``_`` and ``-``, else a
    basic string with ``"``, ``\\``, every control character and what :func:`terminal`
    escapes written as escapes (``\\u001B``), so that a dot in a name (``ss.3``) is not a
    dotted key and the file shows a reviewer what it holds.

    Args:
        key: The key.

    Returns:
        The key as TOML writes it: bare, or a quoted basic string.

    Raises:
        ValueError: ``key`` holds a lone surrogate, which no TOML document can hold.
    """
    if _TOML_BARE.fullmatch(key):
        return key
    out = []
    for ch in key:
        if ch in _TOML_SHORT:
            out.append(_TOML_SHORT[ch])
        elif "\ud800" <= ch <= "\udfff":
            raise ValueError(f"{key!r} holds a lone surrogate, which TOML cannot write")
        elif _unsafe_on_terminal(ch):
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


_MD_SPECIAL = re.compile(r"([\\`*_\[\]<>!&~|])")


def markdown_cell(text: object, *, code: bool = False) -> str:
    """``text`` as the content of one GitHub-flavoured Markdown table cell: one line
    (:func:`terminal`), no ``|`` that would end the cell, no inline markup, link or HTML.

    Args:
        text: the cell's text.
        code: show it as inline code (`` `lqr` ``) when it holds no backslash, backtick or
            ``|`` (every valid id); otherwise, and without ``code``, Markdown's special
            characters are backslash-escaped.

    Returns:
        The cell's Markdown.
    """
    s = terminal(text)
    if code and not set(s) & set("\\`|"):
        return f"`{s}`"
    return _MD_SPECIAL.sub(r"\\\1", s)


_FORMULA_START = ("=", "+", "-", "@", "\t", "\r")


def csv_cell(value: object) -> object:
    """A CSV cell that a spreadsheet will not run as a formula: a text cell starting with
    ``=``, ``+``, ``-``, ``@``, tab or CR gets a leading ``'`` (OWASP's CSV-injection advice).
    Numbers (a negative one too), None and booleans are returned unchanged.

    Args:
        value: A cell's value.

    Returns:
        ``value``, or for such a text cell ``"'" + value``.
    """
    if isinstance(value, str) and value.startswith(_FORMULA_START):
        return "'" + value
    return value
