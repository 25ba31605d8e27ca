"""``dockbench export``: a run's episode table (CSV, Parquet) or its leaderboard (Markdown).

Owns: writing the ``episodes`` table in an interchange format, and the leaderboard of
summary.json as a Markdown table (what the README's results table is made with). Does not
own the store or the statistics.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

from dockbench.errors import ConfigError
from dockbench.escape import csv_cell, markdown_cell
from dockbench.ranking import leaderboard_order, success_ci, value_ci
from dockbench.rundir import atomic_write_text, read_manifest, read_summary
from dockbench.store import EPISODE_COLUMNS, ResultStore

__all__ = ["export_episodes", "episodes_csv", "leaderboard_markdown"]


def _us(v: float) -> str:
    return f"{v:.1f}" if v < 100 else f"{v:.0f}"


def leaderboard_markdown(summary: dict) -> str:
    """The pooled leaderboard as a Markdown table, values with their 95 % CIs.

    Args:
        summary: A run's summary (``dockbench.rundir.read_summary``); its pooled
            ``controllers`` groups are ranked as the terminal and the reports rank them.

    Returns:
        A header, a delimiter row and one row per controller, each of six cells: an id is
        written by :func:`dockbench.escape.markdown_cell`, so a ``|``, a newline or markup in
        it (a run directory is data) neither splits a row nor renders as a link or HTML.
    """
    head = ("| controller | success % | impact median m/s | impact p95 m/s | time to land median s "
            "| inference p50 / p99 us |\n|---|---|---|---|---|---|")
    groups = summary["controllers"]
    order = leaderboard_order(groups, list(groups))  # the ranking of the terminal and the reports
    rows = []
    for cid in order:
        g = groups[cid]
        inf = g["inference_us"]
        name = f"{markdown_cell(cid)} *(privileged bound)*" if g["privileged"] else markdown_cell(cid, code=True)
        timing = "-" if inf["p50"] is None else f"{_us(inf['p50'])} / {_us(inf['p99'])}"
        rows.append(f"| {name} | {success_ci(g)} "
                    f"| {value_ci(g['impact_velocity'], 'median', 3)} | {value_ci(g['impact_velocity'], 'p95', 3)} "
                    f"| {value_ci(g['time_to_land'], 'median', 2)} | {timing} |")
    return "\n".join([head, *rows]) + "\n"


def episodes_csv(rows: list[dict]) -> str:
    """The episode table as CSV: a header of :data:`EPISODE_COLUMNS`, one record per row.

    Records end in CRLF (RFC 4180): the csv module quotes a field holding a character of the
    line terminator, so a CR in an error message is quoted too and cannot end a record. A text
    cell a spreadsheet would run as a formula gets a leading ``'``
    (:func:`dockbench.escape.csv_cell`); numbers are left as they are.

    Args:
        rows: Episode rows as ``ResultStore.episodes`` returns them, keys among
            :data:`EPISODE_COLUMNS`.

    Returns:
        The CSV text, header first.
    """
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(EPISODE_COLUMNS), lineterminator="\r\n")
    w.writeheader()
    w.writerows({k: csv_cell(v) for k, v in row.items()} for row in rows)
    return buf.getvalue()


def export_episodes(run_dir: str | Path, *, fmt: str = "csv", out: str | Path | None = None) -> Path:
    """Write a run's episode table (``csv``, ``parquet``) or leaderboard (``markdown``).

    In CSV a text cell that a spreadsheet would read as a formula (``=HYPERLINK(...)`` in an
    error message) is neutralised by :func:`dockbench.escape.csv_cell`; numbers are written
    as they are. Parquet is typed and written unchanged.

    Args:
        run_dir: The run directory.
        fmt: ``"csv"``, ``"parquet"`` or ``"markdown"``.
        out: The file to write; None writes into ``run_dir``.

    Returns:
        The path written (``DIR/episodes.<fmt>``, ``DIR/leaderboard.md`` or ``out``).

    Raises:
        ConfigError: an unknown format, no pyarrow for parquet.
        RunDirectoryError: ``run_dir`` is not a readable run directory, it has no summary
            (markdown), or the file cannot be written.
    """
    run_dir = Path(run_dir)
    read_manifest(run_dir)
    if fmt == "markdown":
        target = Path(out) if out else run_dir / "leaderboard.md"
        summary = read_summary(run_dir)
        atomic_write_text(target, leaderboard_markdown(summary))
        return target
    target = Path(out) if out else run_dir / f"episodes.{fmt}"
    with ResultStore(run_dir / "results.sqlite", readonly=True) as store:
        rows = store.episodes()
    if fmt == "csv":
        atomic_write_text(target, episodes_csv(rows))
        return target
    if fmt == "parquet":
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            raise ConfigError("--format parquet needs pyarrow: pip install pyarrow") from None
        table = pa.Table.from_pylist(rows)
        tmp = target.with_name(f".{target.name}.tmp")
        pq.write_table(table, tmp)
        tmp.replace(target)
        return target
    raise ConfigError(f"--format must be csv, parquet or markdown, got {fmt!r}")
