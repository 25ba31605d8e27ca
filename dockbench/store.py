"""The results store: one SQLite file per run directory (stdlib ``sqlite3``, WAL mode).

Owns: the schema (versioned), appending episode records one committed transaction at a time,
the scenario facts, selected trajectories and the per-decision latencies of timed episodes
(table ``timings``, added within schema 1: a store without it reads as having no samples),
and reading them back. Does not own: what the
numbers mean (``dockbench.stats``, ``dockbench.summary``) or who computes them (only the
harness's driver process writes; workers return records).

A run killed at any moment (SIGKILL included) loses at most the episodes that were not yet
committed; ``dockbench run --resume`` asks :meth:`ResultStore.done_keys` what is left.
"""

from __future__ import annotations

import contextlib
import json
import math
import sqlite3
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from dockbench.errors import RunDirectoryError

__all__ = ["ResultStore", "SCHEMA_VERSION", "EPISODE_COLUMNS"]

SCHEMA_VERSION = 1

EPISODE_COLUMNS: dict[str, str] = {
    "controller": "TEXT NOT NULL",
    "condition": "TEXT NOT NULL",
    "scenario": "INTEGER NOT NULL",
    "split": "TEXT NOT NULL",
    "landed": "INTEGER NOT NULL",
    "success": "INTEGER NOT NULL",
    "failure_reason": "TEXT",
    "time_to_land_s": "REAL",
    "impact_velocity_mps": "REAL",
    "relative_velocity_mps": "REAL",
    "uav_velocity_mps": "REAL",
    "deck_velocity_mps": "REAL",
    "deck_position_m": "REAL",
    "control_effort_mps2": "REAL",
    "saturation_share": "REAL",
    "steps": "INTEGER NOT NULL",
    "solver_fallbacks": "INTEGER NOT NULL",
    "error": "TEXT",
    "inference_us_p50": "REAL",
    "inference_us_p99": "REAL",
    "inference_us_max": "REAL",
    "inference_us_mean": "REAL",
    "wall_time_s": "REAL",
}
_BOOL_COLUMNS = ("landed", "success")

_SCHEMA = f"""
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS episodes (
    {", ".join(f"{k} {v}" for k, v in EPISODE_COLUMNS.items())},
    PRIMARY KEY (controller, condition, scenario, split)
);
CREATE TABLE IF NOT EXISTS scenarios (
    condition TEXT NOT NULL, scenario INTEGER NOT NULL, split TEXT NOT NULL,
    hs_m REAL, tp_s REAL, gamma REAL, mass_kg REAL, drag_coeff REAL, h0_m REAL,
    deck_sigma_m REAL, deck_rate_sigma_mps REAL,
    PRIMARY KEY (condition, scenario, split)
);
CREATE TABLE IF NOT EXISTS timings (
    controller TEXT NOT NULL, condition TEXT NOT NULL, scenario INTEGER NOT NULL, split TEXT NOT NULL,
    decision_us BLOB NOT NULL,
    PRIMARY KEY (controller, condition, scenario, split)
);
CREATE TABLE IF NOT EXISTS trajectories (
    controller TEXT NOT NULL, condition TEXT NOT NULL, scenario INTEGER NOT NULL,
    data TEXT NOT NULL,
    PRIMARY KEY (controller, condition, scenario)
);
"""


@contextlib.contextmanager
def _writing(path: Path):
    """Turn a failed write (disk full, read-only, I/O error) into one clear error. SQLite
    rolls the transaction back, so the store keeps every episode committed before."""
    try:
        yield
    except sqlite3.OperationalError as exc:
        raise RunDirectoryError(f"cannot write to {path}: {exc}; the episodes stored so far are "
                                "intact -- free space (or fix permissions) and continue with --resume") from None


def _clean(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


_ADD_SCENARIO = ("INSERT OR IGNORE INTO scenarios VALUES (:condition, :scenario, :split, :hs_m, :tp_s, "
                 ":gamma, :mass_kg, :drag_coeff, :h0_m, :deck_sigma_m, :deck_rate_sigma_mps)")


class ResultStore:
    """``results.sqlite`` of a run directory."""

    def __init__(self, path: str | Path, *, create: bool = False, readonly: bool = False):
        self.path = Path(path)
        if not create and not self.path.is_file():
            raise RunDirectoryError(f"no results store at {self.path}")
        try:
            if readonly:
                # With no write-ahead log beside it the file is complete: open it immutable so
                # reading (check, report, export, resume validation) creates no -wal/-shm files.
                wal = self.path.with_name(self.path.name + "-wal")
                flags = "mode=ro" if wal.exists() else "mode=ro&immutable=1"
                self.db = sqlite3.connect(f"file:{self.path}?{flags}", uri=True)
            else:
                self.db = sqlite3.connect(self.path)
                self.db.execute("PRAGMA journal_mode=WAL")
                self.db.execute("PRAGMA synchronous=NORMAL")
            self.db.row_factory = sqlite3.Row
            if create:
                with _writing(self.path):
                    self.db.executescript(_SCHEMA)
                self.db.execute("INSERT OR IGNORE INTO meta VALUES ('schema_version', ?)",
                                (str(SCHEMA_VERSION),))
                self.db.commit()
            self._check_schema()
        except sqlite3.DatabaseError as exc:
            if "readonly" in str(exc) or "read-only" in str(exc):
                raise RunDirectoryError(f"cannot write to {self.path} ({exc}); fix its permissions "
                                        "(the episodes stored so far are intact)") from None
            raise RunDirectoryError(f"{self.path} is not a readable dockbench results store "
                                    f"({exc}): the run directory is damaged (a new run needs another --out)") from None

    def _check_schema(self) -> None:
        row = self.db.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()
        if row is None or int(row[0]) != SCHEMA_VERSION:
            found = None if row is None else row[0]
            raise RunDirectoryError(f"{self.path}: results schema version {found}, this dockbench "
                                    f"reads version {SCHEMA_VERSION}")

    def close(self) -> None:
        self.db.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- writing (driver only) ------------------------------------------------------------
    def set_meta(self, key: str, value: str) -> None:
        with _writing(self.path), self.db:
            self.db.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (key, value))

    def get_meta(self, key: str) -> str | None:
        row = self.db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return None if row is None else row[0]

    def add_episode(self, row: dict[str, Any], trajectory: dict | None = None,
                    decision_us: np.ndarray | None = None, scenario: dict[str, Any] | None = None) -> bool:
        """Insert one episode (committed at once) with its trajectory, the per-decision
        latencies it measured and its scenario's facts, if any. False if it was already stored."""
        values = [_clean(row.get(k)) for k in EPISODE_COLUMNS]
        for name in _BOOL_COLUMNS:
            values[list(EPISODE_COLUMNS).index(name)] = int(bool(row.get(name)))
        cols = ", ".join(EPISODE_COLUMNS)
        marks = ", ".join("?" for _ in EPISODE_COLUMNS)
        with _writing(self.path), self.db:
            cur = self.db.execute(f"INSERT OR IGNORE INTO episodes ({cols}) VALUES ({marks})", values)
            if trajectory is not None and cur.rowcount:
                data = json.dumps({k: [_clean(x) for x in v] for k, v in trajectory.items()})
                self.db.execute("INSERT OR REPLACE INTO trajectories VALUES (?, ?, ?, ?)",
                                (row["controller"], row["condition"], row["scenario"], data))
            if decision_us is not None and len(decision_us) and cur.rowcount:
                self.db.execute("INSERT OR REPLACE INTO timings VALUES (?, ?, ?, ?, ?)",
                                (row["controller"], row["condition"], row["scenario"], row.get("split", "eval"),
                                 np.asarray(decision_us, dtype="<f4").tobytes()))
            if scenario is not None:
                self.db.execute(_ADD_SCENARIO, scenario)
        return bool(cur.rowcount)

    def add_scenarios(self, rows: Iterable[dict[str, Any]]) -> None:
        with _writing(self.path), self.db:
            self.db.executemany(_ADD_SCENARIO, list(rows))

    # -- reading ----------------------------------------------------------------------------
    def done_keys(self) -> set[tuple[str, str, int, str]]:
        """(controller, condition, scenario, split) of every stored episode."""
        return {tuple(r) for r in self.db.execute(
            "SELECT controller, condition, scenario, split FROM episodes")}

    def episodes(self, controller: str | None = None, split: str = "eval") -> list[dict[str, Any]]:
        q = "SELECT * FROM episodes WHERE split = ?"
        args: list[Any] = [split]
        if controller is not None:
            q += " AND controller = ?"
            args.append(controller)
        q += " ORDER BY controller, condition, scenario"
        out = []
        for r in self.db.execute(q, args):
            d = dict(r)
            for name in _BOOL_COLUMNS:
                d[name] = bool(d[name])
            out.append(d)
        return out

    def decision_times(self, split: str = "eval") -> dict[tuple[str, str, int], np.ndarray]:
        """(controller, condition, scenario) -> the per-decision latencies (us) that episode
        measured. Empty for a store written before dockbench kept them (no timings table)."""
        try:
            cur = self.db.execute("SELECT controller, condition, scenario, decision_us FROM timings "
                                  "WHERE split = ?", (split,))
        except sqlite3.OperationalError:
            return {}
        return {(r[0], r[1], r[2]): np.frombuffer(r[3], dtype="<f4") for r in cur}

    def iter_trajectories(self) -> Iterator[tuple[str, str, int, dict[str, list[float]]]]:
        for r in self.db.execute("SELECT * FROM trajectories ORDER BY condition, scenario, controller"):
            yield r["controller"], r["condition"], r["scenario"], json.loads(r["data"])

    def scenarios(self) -> list[dict[str, Any]]:
        return [dict(r) for r in self.db.execute("SELECT * FROM scenarios ORDER BY condition, scenario")]

    def count(self) -> int:
        return int(self.db.execute("SELECT COUNT(*) FROM episodes").fetchone()[0])
