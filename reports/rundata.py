"""A run directory, read for reporting: manifest, store, summary and optional check results.

Owns: validating a run directory for the report builders (one ``RunDirectoryError`` per
problem, naming the file and the fix), reading everything a report shows into one
:class:`RunData`, and deciding whether ``summary.json`` still describes the store (if it is
missing, unreadable or stale the summary is rebuilt in memory from the store with
``dockbench.summary.build_summary`` -- reports never need a re-run). Does not own any
statistic (``dockbench.stats`` / ``dockbench.summary``) or presentation.
"""

from __future__ import annotations

import json
import math
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dockbench.errors import RunDirectoryError
from dockbench.rundir import DAMAGED, read_json_document, read_manifest, read_summary
from dockbench.store import ResultStore

__all__ = ["RunData", "load_run", "episode_key"]


def episode_key(row: dict[str, Any]) -> tuple[str, int]:
    """(condition, scenario index): what makes two controllers' episodes a pair."""
    return (row["condition"], int(row["scenario"]))


@dataclass
class RunData:
    """Everything a report of one run shows, read once."""

    run_dir: Path
    manifest: dict[str, Any]
    summary: dict[str, Any]
    summary_source: str
    """"summary.json" or "rebuilt from results.sqlite (...)"."""
    episodes: list[dict[str, Any]]
    scenarios: list[dict[str, Any]]
    trajectories: dict[tuple[str, str, int], dict[str, list[float]]]
    check: dict[str, Any] | None = None
    check_error: str | None = None
    by_controller: dict[str, list[dict[str, Any]]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        groups: dict[str, list[dict[str, Any]]] = defaultdict(list)
        for r in self.episodes:
            groups[r["controller"]].append(r)
        self.by_controller = dict(groups)

    # -- convenience views ------------------------------------------------------------------
    @property
    def suite(self) -> dict[str, Any]:
        return self.manifest["suite"]

    @property
    def suite_name(self) -> str:
        return str(self.suite.get("suite", {}).get("name", "?"))

    @property
    def conditions(self) -> list[dict[str, Any]]:
        return list(self.suite.get("conditions", []))

    @property
    def condition_names(self) -> list[str]:
        return [str(c["name"]) for c in self.conditions]

    @property
    def controller_ids(self) -> list[str]:
        """Controllers with results, in manifest order (then any the manifest does not name)."""
        order = [c["id"] for c in self.manifest.get("controllers", [])]
        have = self.summary.get("controllers") or self.by_controller
        return [c for c in order if c in have] + sorted(c for c in have if c not in order)

    def controller_meta(self, cid: str) -> dict[str, Any]:
        for c in self.manifest.get("controllers", []):
            if c.get("id") == cid:
                return c
        return {"id": cid}

    def privileged(self, cid: str) -> bool:
        g = self.summary.get("controllers", {}).get(cid, {})
        return bool(g.get("privileged", self.controller_meta(cid).get("privileged", False)))

    @property
    def impact_limit_mps(self) -> float | None:
        v = self.suite.get("success", {}).get("impact_velocity_max_mps")
        return float(v) if isinstance(v, (int, float)) and math.isfinite(v) else None

    @property
    def time_limit_s(self) -> float | None:
        v = self.suite.get("success", {}).get("time_limit_s")
        return float(v) if isinstance(v, (int, float)) and math.isfinite(v) else None


def _read_summary(run_dir: Path, store: ResultStore, manifest: dict[str, Any],
                  episodes: list[dict[str, Any]]) -> tuple[dict[str, Any], str]:
    """summary.json when it describes this store; otherwise (missing, damaged -- any
    ``read_summary`` error --, stale) a summary rebuilt from the store."""
    from dockbench.summary import STATISTICS_VERSION, build_summary

    if not (run_dir / "summary.json").exists():
        reason = "summary.json missing"
    else:
        try:
            data = read_summary(run_dir)
        except RunDirectoryError as exc:
            data, reason = None, f"summary.json unusable: {exc}"
        if data is not None:
            counts: dict[str, int] = defaultdict(int)
            for r in episodes:
                counts[r["controller"]] += 1
            stored = {cid: g["episodes"] for cid, g in data["controllers"].items()}
            if data.get("statistics") != STATISTICS_VERSION:
                reason = "summary.json was made by an earlier version of the statistics"
            elif stored == dict(counts) and data.get("suite") == manifest["suite"]["suite"]["name"]:
                return data, "summary.json"
            else:
                reason = "summary.json does not match the store"
    return build_summary(store, manifest), f"rebuilt from results.sqlite ({reason})"


def _read_check(run_dir: Path) -> tuple[dict[str, Any] | None, str | None]:
    p = run_dir / "check.json"
    if not p.exists():
        return None, None
    try:
        data = read_json_document(p, "check results file")
    except (FileNotFoundError, RunDirectoryError) as exc:
        return None, str(exc).replace(DAMAGED, "")
    if not isinstance(data, dict) or not isinstance(data.get("checks"), list):
        return None, "check.json has no 'checks' list"
    return data, None


def load_run(run_dir: str | Path, *, summary: bool = True, trajectories: bool = True) -> RunData:
    """Read a run directory for reporting; ``RunDirectoryError`` if it is not one.

    ``summary=False`` skips summary.json (``RunData.summary`` is then empty) and
    ``trajectories=False`` the stored trajectories, for readers that need only episodes.
    """
    run_dir = Path(run_dir)
    manifest = read_manifest(run_dir)
    store_path = run_dir / "results.sqlite"
    if not store_path.is_file():
        raise RunDirectoryError(f"{run_dir} has no results.sqlite: nothing to report "
                                "(was the run interrupted before its first episode?)")
    import sqlite3

    try:
        with ResultStore(store_path, readonly=True) as store:
            episodes = store.episodes()
            if not episodes:
                raise RunDirectoryError(f"{store_path} holds no evaluation episodes: nothing to report")
            scenarios = store.scenarios()
            trajs = ({(c, cond, int(i)): data for c, cond, i, data in store.iter_trajectories()}
                     if trajectories else {})
            summ, source = (_read_summary(run_dir, store, manifest, episodes) if summary
                            else ({}, "not read"))
    except sqlite3.DatabaseError as exc:
        raise RunDirectoryError(f"{store_path} is not a readable dockbench results store ({exc}); "
                                "the run directory is damaged") from None
    except (json.JSONDecodeError, KeyError, TypeError) as exc:
        raise RunDirectoryError(f"{store_path}: damaged record ({type(exc).__name__}: {exc})") from None
    check, check_error = _read_check(run_dir)
    return RunData(run_dir=run_dir, manifest=manifest, summary=summ, summary_source=source,
                   episodes=episodes, scenarios=scenarios, trajectories=trajs,
                   check=check, check_error=check_error)
