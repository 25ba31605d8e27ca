"""Building a run's reports: read the run directory, compose the document, render, write.

Owns: format validation, the build timestamp, and atomic replacement of ``report.html`` /
``report.pdf`` (a reader never sees a half-written report; a failed build leaves the old one).
Does not own: content (``content``), rendering (``html``, ``pdf``) or reading (``rundata``).
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from pathlib import Path

from dockbench.errors import ConfigError, RunDirectoryError
from dockbench.rundir import atomic_write_bytes

__all__ = ["build_reports", "parse_formats", "write_output"]

_FORMATS = ("html", "pdf")


def parse_formats(formats: Iterable[str] | str) -> tuple[str, ...]:
    """``"html,pdf"`` or an iterable -> validated, de-duplicated formats in the given order."""
    items = formats.split(",") if isinstance(formats, str) else list(formats)
    out: list[str] = []
    for f in (str(x).strip().lower() for x in items):
        if not f:
            continue
        if f not in _FORMATS:
            raise ConfigError(f"unknown report format {f!r}; valid: {', '.join(_FORMATS)}")
        if f not in out:
            out.append(f)
    if not out:
        raise ConfigError(f"no report format given; valid: {', '.join(_FORMATS)}")
    return tuple(out)


def build_reports(run_dir: str | Path, formats: Iterable[str] | str = _FORMATS) -> list[Path]:
    from dockbench.reports.content import build_document
    from dockbench.reports.rundata import load_run

    fmts = parse_formats(formats)
    run = load_run(run_dir)
    doc = build_document(run, built=time.strftime("%Y-%m-%dT%H:%M:%S%z"))
    written = []
    for f in fmts:
        path = Path(run_dir) / f"report.{f}"
        if f == "html":
            from dockbench.reports.html import render_html

            write_output(path, render_html(doc).encode("utf-8"))
        else:
            from dockbench.reports.pdf import render_pdf

            write_output(path, render_pdf(doc))
        written.append(path)
    return written


def write_output(path: Path, data: bytes) -> None:
    """Atomic replace; an unwritable target is a ``RunDirectoryError`` (one line, exit 2)."""
    try:
        atomic_write_bytes(path, data)
    except OSError as exc:
        raise RunDirectoryError(f"cannot write {path}: {exc.strerror or exc}") from None
