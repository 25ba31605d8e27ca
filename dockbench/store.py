"""The results store: one SQLite file per run directory (stdlib ``sqlite3``, WAL mode).

Owns: the schema (versioned), appending episode records one committed transaction at a time,
the scenario facts, selected trajectories and the per-decision latencies of timed episodes
(table ``timings``, added within schema 1: a store without it reads as having no samples),
and reading them back. Does not own: what the
numbers mean (``dockbench.stats``, ``dockbench.summary``) or who computes them (only the
harness's driver process writes; workers return records).

A run killed at any moment (SIGKILL included) loses at most the episodes that were not yet
committed; ``dockbench run --resume`` asks :meth:`ResultStore.done_keys` what is left.

A store is data from wherever the run directory came from: opening one checks its schema
version, that every table and column of the schema is there, and that every stored value
is of its column's type (one SQL scan per table); a damaged one is one
``RunDirectoryError`` naming the file, table, row and column.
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
"""The schema version this dockbench writes and reads (stored in table ``meta``)."""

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
"""The columns of table ``episodes`` and their SQL declarations, in order (the fields of
``EpisodeResult.row``)."""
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


_OPTIONAL_TABLES = ("timings",)
"""Tables a store of schema 1 may lack (written before dockbench kept them)."""
_NON_NEGATIVE = ("scenario", "steps", "solver_fallbacks")


def _columns() -> dict[str, list[tuple[str, str, bool]]]:
    """table -> [(column, declared type, NOT NULL)] of ``_SCHEMA``: the one description of the
    tables, read back from SQLite itself so the check below cannot drift from it."""
    db = sqlite3.connect(":memory:")
    try:
        db.executescript(_SCHEMA)
        tables = [r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")]
        return {t: [(r[1], r[2], bool(r[3] or r[5])) for r in db.execute(f"PRAGMA table_info({t})")]
                for t in tables}
    finally:
        db.close()


_TYPEOF = {"TEXT": ("text",), "INTEGER": ("integer",), "REAL": ("real", "integer"), "BLOB": ("blob",)}


def _bad_value(column: str, decl: str, not_null: bool) -> str:
    """A SQL condition true where ``column`` holds what its declared type does not allow: another
    storage class (text in a REAL column), NULL in a NOT NULL one, an infinite number, a bool
    that is not 0/1, a negative count, latencies that are not whole float32 values."""
    kinds = ", ".join(f"'{k}'" for k in _TYPEOF[decl] + (() if not_null else ("null",)))
    cond = f"typeof({column}) NOT IN ({kinds})"
    if decl == "REAL":
        cond += f" OR (typeof({column}) = 'real' AND abs({column}) > 1.7976931348623157e308)"
    if column in _BOOL_COLUMNS:
        cond += f" OR {column} NOT IN (0, 1)"
    if column in _NON_NEGATIVE:
        cond += f" OR {column} < 0"
    if decl == "BLOB":
        cond += f" OR length({column}) % 4 != 0"
    return f"({cond})"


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


_DAMAGED = "; the run directory is damaged"
_EXPECTED: dict[str, list[tuple[str, str, bool]]] | None = None


@contextlib.contextmanager
def _reading(path: Path):
    """A read that fails inside SQLite (a damaged page, an I/O error) is one clear error."""
    try:
        yield
    except sqlite3.DatabaseError as exc:
        raise RunDirectoryError(f"{path} is not a readable dockbench results store ({exc}){_DAMAGED}") from None


_ADD_SCENARIO = ("INSERT OR IGNORE INTO scenarios VALUES (:condition, :scenario, :split, :hs_m, :tp_s, "
                 ":gamma, :mass_kg, :drag_coeff, :h0_m, :deck_sigma_m, :deck_rate_sigma_mps)")


class ResultStore:
    """``results.sqlite`` of a run directory.

    Opening checks the schema and every stored value (see the module docstring). Use it as a
    context manager, or call :meth:`close`.

    Args:
        path: The SQLite file.
        create: Create the file and its tables if they do not exist.
        readonly: Open read-only; with no ``-wal`` file beside it the store is opened
            immutable, so reading creates no files.

    Raises:
        RunDirectoryError: there is no store at ``path`` (without ``create``), it cannot be
            written (permissions), or it is no readable dockbench store: another schema
            version, a missing table or column, or a value not of its column's type.
    """

    def __init__(self, path: str | Path, *, create: bool = False, readonly: bool = False):
        self.path = Path(path)
        self.readonly = readonly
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
        """The schema version, then every table and column of ``_SCHEMA`` (``timings`` may be
        missing) and every stored value of its column's type (:func:`_bad_value`): one scan
        per table at open, so readers never meet text where a number belongs.

        Raises:
            RunDirectoryError: naming the file, table, column and row.
        """
        from dockbench.config import describe_value

        have = {r[0] for r in self.db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        if "meta" not in have:
            raise RunDirectoryError(f"{self.path} has no table 'meta': not a dockbench results store{_DAMAGED}")
        row = self.db.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()
        if row is None or str(row[0]) != str(SCHEMA_VERSION):
            found = None if row is None else describe_value(row[0])
            raise RunDirectoryError(f"{self.path}: results schema version {found}, this dockbench "
                                    f"reads version {SCHEMA_VERSION}")
        global _EXPECTED
        if _EXPECTED is None:
            _EXPECTED = _columns()
        self.has_timings = "timings" in have
        for table, columns in _EXPECTED.items():
            if table not in have:
                if table in _OPTIONAL_TABLES:
                    continue
                raise RunDirectoryError(f"{self.path} has no table {table!r}{_DAMAGED}")
            present = {r[1] for r in self.db.execute(f"PRAGMA table_info({table})")}
            missing = [c for c, _, _ in columns if c not in present]
            if missing:
                raise RunDirectoryError(f"{self.path}: table {table!r} has no column {missing[0]!r}{_DAMAGED}")
            tests = [_bad_value(c, decl, nn) for c, decl, nn in columns]
            bad = self.db.execute(f"SELECT rowid, {', '.join(tests)} FROM {table} "
                                  f"WHERE {' OR '.join(tests)} LIMIT 1").fetchone()
            if bad is not None:
                col, decl, _ = columns[next(i for i, hit in enumerate(bad[1:]) if hit)]
                kind, value = self.db.execute(f"SELECT typeof({col}), {col} FROM {table} WHERE rowid = ?",
                                              (bad[0],)).fetchone()
                raise RunDirectoryError(f"{self.path}: table {table!r} row {bad[0]} column {col!r} holds "
                                        f"{kind} {describe_value(value)}, not a valid {decl} value{_DAMAGED}")
        if not self.readonly:  # a store to be continued: its summary will read every latency, so
            for _ in self._latencies():  # a damaged one is found now, before anything is written
                pass

    def close(self) -> None:
        """Close the database connection."""
        self.db.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- writing (driver only) ------------------------------------------------------------
    def set_meta(self, key: str, value: str) -> None:
        """Set ``key`` of table ``meta`` to ``value`` (committed at once).

        Args:
            key: The key.
            value: The value.

        Raises:
            RunDirectoryError: the write fails (disk full, read-only, I/O error).
        """
        with _writing(self.path), self.db:
            self.db.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (key, value))

    def get_meta(self, key: str) -> str | None:
        """The value of ``key`` in table ``meta``.

        Args:
            key: The key.

        Returns:
            The value as text, or None if the key is not set.

        Raises:
            RunDirectoryError: the read fails inside SQLite (a damaged store).
        """
        with _reading(self.path):
            row = self.db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return None if row is None else str(row[0])

    def add_episode(self, row: dict[str, Any], trajectory: dict | None = None,
                    decision_us: np.ndarray | None = None, scenario: dict[str, Any] | None = None) -> bool:
        """Insert one episode (committed at once) with its trajectory, the per-decision
        latencies it measured and its scenario's facts, if any. False if it was already stored.

        Non-finite numbers are stored as NULL.

        Args:
            row: The episode's columns (``EpisodeResult.row``), keys of :data:`EPISODE_COLUMNS`.
            trajectory: Series name to values, stored only with a new episode.
            decision_us: Per-decision latencies, us, shape ``(steps,)``; stored as float32,
                only with a new episode.
            scenario: The scenario's facts (``Scenario.facts``); ignored if already stored.

        Returns:
            True if the episode was inserted, False if its key was already in the store.

        Raises:
            RunDirectoryError: the write fails; the transaction is rolled back.
        """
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
        """Store scenario facts (``Scenario.facts``), skipping those already stored.

        Args:
            rows: One dict of facts per scenario.

        Raises:
            RunDirectoryError: the write fails; the transaction is rolled back.
        """
        with _writing(self.path), self.db:
            self.db.executemany(_ADD_SCENARIO, list(rows))

    # -- reading ----------------------------------------------------------------------------
    def done_keys(self) -> set[tuple[str, str, int, str]]:
        """(controller, condition, scenario, split) of every stored episode.

        Returns:
            The set of keys (what ``--resume`` skips).

        Raises:
            RunDirectoryError: the read fails inside SQLite.
        """
        with _reading(self.path):
            return {tuple(r) for r in self.db.execute(
                "SELECT controller, condition, scenario, split FROM episodes")}

    def episodes(self, controller: str | None = None, split: str = "eval") -> list[dict[str, Any]]:
        """The stored episodes of a split, sorted by controller, condition and scenario.

        Args:
            controller: Only this controller's episodes; None for all.
            split: ``"eval"`` or ``"train"``.

        Returns:
            One dict per episode, keyed by :data:`EPISODE_COLUMNS` (``landed`` and
                ``success`` as bools, missing numbers as None).

        Raises:
            RunDirectoryError: the read fails inside SQLite.
        """
        q = "SELECT * FROM episodes WHERE split = ?"
        args: list[Any] = [split]
        if controller is not None:
            q += " AND controller = ?"
            args.append(controller)
        q += " ORDER BY controller, condition, scenario"
        out = []
        with _reading(self.path):
            for r in self.db.execute(q, args):
                d = dict(r)
                for name in _BOOL_COLUMNS:
                    d[name] = bool(d[name])
                out.append(d)
        return out

    def decision_times(self, split: str = "eval") -> dict[tuple[str, str, int], np.ndarray]:
        """(controller, condition, scenario) -> the per-decision latencies (us) that episode
        measured. Empty for a store written before dockbench kept them (no timings table).

        Args:
            split: ``"eval"`` or ``"train"``.

        Returns:
            Per episode key, a read-only float32 array of shape ``(decisions,)``, us.

        Raises:
            RunDirectoryError: a stored latency is not a finite number.
        """
        return {(r[1], r[2], r[3]): us for r, us in self._latencies("WHERE split = ?", (split,))}

    def _latencies(self, where: str = "", args: tuple = ()) -> Iterator[tuple[Any, np.ndarray]]:
        """(row, its latencies) of the timings table; RunDirectoryError at a latency that is
        not a finite number (a damaged blob)."""
        if not self.has_timings:
            return
        with _reading(self.path):
            for r in self.db.execute("SELECT rowid, controller, condition, scenario, decision_us FROM timings "
                                     + where, args):
                us = np.frombuffer(r[4], dtype="<f4")
                if not np.isfinite(us).all():
                    raise RunDirectoryError(f"{self.path}: table 'timings' row {r[0]} column 'decision_us' "
                                            f"holds a latency that is not a finite number{_DAMAGED}")
                yield r, us

    def iter_trajectories(self) -> Iterator[tuple[str, str, int, dict[str, list[float]]]]:
        """(controller, condition, scenario, {series: values}) of each stored trajectory.

        Raises:
            RunDirectoryError: a trajectory is not a JSON object of lists of numbers (or nulls).
        """
        from dockbench.safeio import parse_json

        with _reading(self.path):
            rows = self.db.execute("SELECT rowid, * FROM trajectories ORDER BY condition, scenario, controller")
            for r in rows:
                where = f"{self.path}: table 'trajectories' row {r[0]} column 'data'"
                data = parse_json(r["data"].encode("utf-8"), where, error=RunDirectoryError, hint=_DAMAGED)
                if not (isinstance(data, dict) and all(
                        isinstance(v, list) and all(x is None or isinstance(x, (int, float)) for x in v)
                        for v in data.values())):
                    raise RunDirectoryError(f"{where} is not a table of number series{_DAMAGED}")
                yield r["controller"], r["condition"], r["scenario"], data

    def scenarios(self) -> list[dict[str, Any]]:
        """The stored scenario facts, sorted by condition and scenario.

        Returns:
            One dict per scenario: its key and the facts of ``Scenario.metadata``.

        Raises:
            RunDirectoryError: the read fails inside SQLite.
        """
        with _reading(self.path):
            return [dict(r) for r in self.db.execute("SELECT * FROM scenarios ORDER BY condition, scenario")]

    def count(self) -> int:
        """The number of stored episodes (every split).

        Returns:
            The row count of table ``episodes``.

        Raises:
            RunDirectoryError: the read fails inside SQLite.
        """
        with _reading(self.path):
            return int(self.db.execute("SELECT COUNT(*) FROM episodes").fetchone()[0])
