"""``dockbench report`` and ``dockbench compare``: registered into the main CLI by ``register``.

Owns: the two subcommands' arguments and what they print. Light at import (argparse only):
``dockbench --help`` imports this module, so the builders are imported inside the commands.
Errors are ``DockbenchError`` subclasses; the main CLI prints them on one line (exit 2).
"""

from __future__ import annotations

import argparse

__all__ = ["register"]


def _cmd_report(args: argparse.Namespace) -> int:
    from dockbench.reports.builder import build_reports, parse_formats

    for path in build_reports(args.run_dir, parse_formats(args.format)):
        print(f"wrote {path}")
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    import time
    from pathlib import Path

    from dockbench.errors import ConfigError
    from dockbench.reports.compare import compare_runs, comparison_document, format_comparison

    if args.html is not None:
        target = Path(args.html)
        if target.is_dir() or not target.parent.is_dir():
            raise ConfigError(f"--html must name a file in an existing directory, got {args.html!r}")
    cmp = compare_runs(args.run_a, args.run_b, unpaired=args.unpaired)
    print(format_comparison(cmp), end="")
    if args.html is not None:
        from dockbench.reports.builder import write_output
        from dockbench.reports.html import render_html

        doc = comparison_document(cmp, built=time.strftime("%Y-%m-%dT%H:%M:%S%z"))
        write_output(Path(args.html), render_html(doc).encode("utf-8"))
        print(f"wrote {args.html}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report", help="(re)build a run's HTML and PDF reports from its store",
                       description="Build DIR/report.html and DIR/report.pdf from the run directory "
                                   "alone (results.sqlite, manifest.json, summary.json): no re-run.")
    p.add_argument("run_dir", metavar="DIR", help="run directory")
    p.add_argument("--format", default="html,pdf", metavar="html,pdf",
                   help="comma-separated formats to build (default: html,pdf)")
    p.set_defaults(func=_cmd_report)

    p = sub.add_parser("compare", help="compare the controllers of two runs (paired where possible)",
                       description="Per controller and sea state, differences B - A with 95%% CIs and "
                                   "p-values: paired when both runs used the same suite and seed, "
                                   "unpaired (with a note) otherwise. Different suites are refused "
                                   "unless --unpaired.")
    p.add_argument("run_a", metavar="DIR_A", help="first run directory (the baseline)")
    p.add_argument("run_b", metavar="DIR_B", help="second run directory")
    p.add_argument("--unpaired", action="store_true",
                   help="compare as independent samples (required when the suites differ)")
    p.add_argument("--html", metavar="FILE", help="also write the comparison as a self-contained HTML page")
    p.set_defaults(func=_cmd_compare)
