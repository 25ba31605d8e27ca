"""dockbench.reports: HTML and PDF reports built from a run directory (store + summary).

``build_reports(run_dir, formats=("html", "pdf"))`` is what ``dockbench run`` calls at the end
of a run and what ``dockbench report DIR`` calls to rebuild them from the store alone.
This module stays light at import (no matplotlib, jinja2 or scipy): ``dockbench --help``
imports the reports' CLI registration.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

__all__ = ["build_reports", "FORMATS"]

FORMATS = ("html", "pdf")


def build_reports(run_dir: str | Path, formats: Iterable[str] = FORMATS) -> list[Path]:
    """Write ``DIR/report.html`` and/or ``DIR/report.pdf``; return the paths written.

    Raises ``RunDirectoryError`` if ``run_dir`` is not a readable run directory and
    ``ConfigError`` for an unknown format. Each file is replaced atomically.
    """
    from dockbench.reports.builder import build_reports as _build

    return _build(run_dir, formats)
