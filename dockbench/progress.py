"""Terminal output of a run: a progress bar with a live leaderboard, and the final table.

Owns: presentation on stderr/stdout with rich. Does not own: statistics (the live board
shows running medians only; the final table reads summary.json's intervals).
On a non-terminal (CI logs) the bar becomes one line every 10 % so logs stay readable.
"""

from __future__ import annotations

import sys
import time
from collections import defaultdict
from typing import Any

import numpy as np
from rich.console import Console, Group
from rich.live import Live
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.table import Table
from rich.text import Text

from dockbench.escape import terminal
from dockbench.ranking import leaderboard_order, success_ci, value_ci

__all__ = ["RunProgress", "leaderboard_table", "print_leaderboard"]


def _fmt(v: Any, digits: int = 3) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def leaderboard_table(summary: dict[str, Any], title: str | None = None) -> Table:
    """The final leaderboard: one row per controller, each value with its 95 % CI.

    Ids and the suite's name are :class:`rich.text.Text` (never read as rich markup) through
    :func:`dockbench.escape.terminal` (no control character, one line per cell).

    Args:
        summary: The run's summary.json, as loaded (``suite`` and ``controllers``).
        title: The table's title; default: ``dockbench - SUITE (95 % CIs)``.

    Returns:
        The table, controllers in :func:`dockbench.ranking.leaderboard_order`.
    """
    t = Table(title=title or Text(terminal(f"dockbench - {summary['suite']} (95 % CIs)")), header_style="bold")
    for col in ("controller", "episodes", "success %", "impact median m/s", "impact p95 m/s",
                "time to land median s", "inference p50 us"):
        t.add_column(col, justify="left" if col == "controller" else "right")
    groups = summary["controllers"]
    ordered = leaderboard_order(groups, list(groups))
    for cid in ordered:
        g = groups[cid]
        inf_txt = value_ci(g["inference_us"], "p50", 1)
        name = Text(terminal(f"{cid} (privileged bound)" if g["privileged"] else cid))  # ids are not markup
        t.add_row(name, str(g["episodes"]), success_ci(g),
                  value_ci(g["impact_velocity"], "median", 2), value_ci(g["impact_velocity"], "p95", 2),
                  value_ci(g["time_to_land"], "median", 1), inf_txt)
    return t


def print_leaderboard(summary: dict[str, Any], console: Console | None = None) -> None:
    """Print :func:`leaderboard_table` of ``summary``.

    Args:
        summary: The run's summary.json, as loaded.
        console: Where to print; default: stdout, 140 columns wide when it is not a
            terminal.
    """
    if console is None:
        console = Console()
        if not console.is_terminal:  # logs and pipes: do not squeeze the table into 80 columns
            console = Console(width=140)
    console.print(leaderboard_table(summary))


class RunProgress:
    """Progress of a run: episodes done, ETA, and a running leaderboard (point estimates).

    Use as a context manager; output goes to stderr.

    Args:
        total: Episodes of the whole run.
        done_before: Episodes already stored (a resumed run).
        enabled: False prints nothing.
    """

    def __init__(self, total: int, done_before: int = 0, *, enabled: bool = True):
        self.total, self.done = total, done_before
        self.console = Console(stderr=True)
        self.interactive = enabled and self.console.is_terminal
        self.enabled = enabled
        self._rows: dict[str, list[tuple[bool, float | None, float | None, float | None]]] = defaultdict(list)
        self._next_line = 0.1
        self._last = 0.0
        self._progress = Progress(TextColumn("[bold]episodes"), BarColumn(), MofNCompleteColumn(),
                                  TimeElapsedColumn(), TextColumn("eta"), TimeRemainingColumn(),
                                  console=self.console)
        self._task = self._progress.add_task("run", total=total, completed=done_before)
        self._live: Live | None = None

    def __enter__(self):
        if self.interactive:
            self._live = Live(self._render(), console=self.console, refresh_per_second=4, transient=True)
            self._live.__enter__()
        elif self.enabled:
            print(f"dockbench: {self.total - self.done} episodes to run ({self.done} already stored)",
                  file=sys.stderr)
        return self

    def __exit__(self, *exc):
        if self._live is not None:
            self._live.__exit__(*exc)
        return False

    def update(self, res) -> None:
        """Count one finished episode and add it to the live leaderboard.

        Args:
            res: The episode's :class:`~dockbench.episode.EpisodeResult`.
        """
        self.done += 1
        self._rows[res.controller].append((res.success, res.impact_velocity_mps, res.time_to_land_s,
                                           res.inference_us_p50))
        self._progress.update(self._task, completed=self.done)
        if self._live is not None:
            now = time.monotonic()
            if now - self._last > 0.5 or self.done == self.total:
                self._live.update(self._render())
                self._last = now
        elif self.enabled and self.total and self.done / self.total >= self._next_line:
            print(f"dockbench: {self.done}/{self.total} episodes", file=sys.stderr)
            while self._next_line <= self.done / self.total:
                self._next_line += 0.1

    def _render(self):
        t = Table(header_style="bold", box=None)
        for col in ("controller", "n", "success %", "impact median", "impact p95", "time median", "p50 us"):
            t.add_column(col, justify="left" if col == "controller" else "right")
        for cid, rows in sorted(self._rows.items()):
            succ = 100 * np.mean([r[0] for r in rows])
            v = [r[1] for r in rows if r[1] is not None]
            tt = [r[2] for r in rows if r[2] is not None]
            us = [r[3] for r in rows if r[3] is not None]
            t.add_row(Text(terminal(cid)), str(len(rows)), f"{succ:.0f}",
                      _fmt(float(np.median(v)) if v else None),
                      _fmt(float(np.percentile(v, 95)) if v else None),
                      _fmt(float(np.median(tt)) if tt else None, 1),
                      _fmt(float(np.median(us)) if us else None, 1))
        return Group(self._progress, t)
