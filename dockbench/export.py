"""``dockbench export``: the episode table of a run as CSV (or Parquet with pyarrow).

Owns: writing the ``episodes`` table in an interchange format. Does not own the store.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

from dockbench.errors import ConfigError
from dockbench.rundir import atomic_write_text, read_manifest
from dockbench.store import EPISODE_COLUMNS, ResultStore

__all__ = ["export_episodes"]


def export_episodes(run_dir: str | Path, *, fmt: str = "csv", out: str | Path | None = None) -> Path:
    run_dir = Path(run_dir)
    read_manifest(run_dir)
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
    raise ConfigError(f"--format must be csv or parquet, got {fmt!r}")
