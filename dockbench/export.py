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
from dockbench.ranking import leaderboard_order, success_ci, value_ci
from dockbench.rundir import atomic_write_text, read_manifest
from dockbench.store import EPISODE_COLUMNS, ResultStore

__all__ = ["export_episodes"]


def _us(v: float) -> str:
    return f"{v:.1f}" if v < 100 else f"{v:.0f}"


def leaderboard_markdown(summary: dict) -> str:
    """The pooled leaderboard as a Markdown table, values with their 95 % CIs."""
    head = ("| controller | success % | impact median m/s | impact p95 m/s | time to land median s "
            "| inference p50 / p99 us |\n|---|---|---|---|---|---|")
    groups = summary["controllers"]
    order = leaderboard_order(groups, list(groups))  # the ranking of the terminal and the reports
    rows = []
    for cid in order:
        g = groups[cid]
        inf = g["inference_us"]
        name = f"{cid} *(privileged bound)*" if g["privileged"] else f"`{cid}`"
        timing = "-" if inf["p50"] is None else f"{_us(inf['p50'])} / {_us(inf['p99'])}"
        rows.append(f"| {name} | {success_ci(g)} "
                    f"| {value_ci(g['impact_velocity'], 'median', 3)} | {value_ci(g['impact_velocity'], 'p95', 3)} "
                    f"| {value_ci(g['time_to_land'], 'median', 2)} | {timing} |")
    return "\n".join([head, *rows]) + "\n"


def export_episodes(run_dir: str | Path, *, fmt: str = "csv", out: str | Path | None = None) -> Path:
    run_dir = Path(run_dir)
    read_manifest(run_dir)
    if fmt == "markdown":
        import json

        target = Path(out) if out else run_dir / "leaderboard.md"
        try:
            summary = json.loads((run_dir / "summary.json").read_text(encoding="utf-8"))
        except (FileNotFoundError, ValueError):
            raise ConfigError(f"{run_dir} has no readable summary.json; finish the run first") from None
        from dockbench.summary import check_summary

        check_summary(summary, str(run_dir / "summary.json"))
        atomic_write_text(target, leaderboard_markdown(summary))
        return target
    target = Path(out) if out else run_dir / f"episodes.{fmt}"
    with ResultStore(run_dir / "results.sqlite", readonly=True) as store:
        rows = store.episodes()
    if fmt == "csv":
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=list(EPISODE_COLUMNS), lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
        atomic_write_text(target, buf.getvalue())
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
