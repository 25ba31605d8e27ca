"""Derived views a report needs beyond summary.json, computed from the store with ``dockbench.stats``.

Owns: performance-profile curves, the Pareto points and front, paired comparisons per sea
state (the summary pools them), the choice of one common scenario whose trajectories every
controller has, and extracting agents' training curves from their manifest configs. Every
number here is a call into ``dockbench.stats`` on store rows: the reports layer invents no
statistic. Does not own: page layout (``content``) or drawing (``plots``).
"""

from __future__ import annotations

import math
import zlib
from typing import Any

import numpy as np

from dockbench.reports.rundata import RunData, episode_key

__all__ = ["impact_values", "profile_curves", "pareto_points", "paired_by_condition", "paired_row", "pooled_differences",
           "common_trajectory", "training_curves", "CURVE_X_KEYS"]

CURVE_X_KEYS = ("timesteps", "episode", "step", "steps", "iteration")
"""Keys of a training-curve dict that are abscissae, in order of preference."""


def impact_values(rows: list[dict[str, Any]]) -> list[float]:
    """|impact velocity| per episode, +inf where the episode did not land (failures rank worst)."""
    out = []
    for r in rows:
        v = r.get("impact_velocity_mps")
        out.append(abs(v) if r.get("landed") and v is not None else math.inf)
    return out


def profile_curves(run: RunData, n_points: int = 200) -> tuple[np.ndarray, dict[str, list[float]]]:
    """tau grid and, per controller, the share of *all* its episodes with |v| <= tau."""
    from dockbench import stats

    finite = [v for rows in run.by_controller.values() for v in impact_values(rows) if math.isfinite(v)]
    top = max([*finite, run.impact_limit_mps or 0.0, 0.1])
    hi = min(top, 4.0 * (run.impact_limit_mps or top)) if finite else 1.0
    taus = np.linspace(0.0, hi * 1.02, n_points)
    return taus, {cid: stats.performance_profile(impact_values(run.by_controller.get(cid, [])), taus)
                  for cid in run.controller_ids}


def pareto_points(run: RunData) -> tuple[dict[str, dict[str, Any]], list[str]]:
    """Median impact and median time to land (with CIs) per controller, and the Pareto front.

    The front is over non-privileged controllers (the oracle is a bound, not a competitor).
    """
    from dockbench import stats

    pts: dict[str, dict[str, Any]] = {}
    for cid in run.controller_ids:
        g = run.summary["controllers"][cid]
        iv, tl = g.get("impact_velocity") or {}, g.get("time_to_land") or {}
        if iv.get("median") is None or tl.get("median") is None:
            continue
        pts[cid] = {"impact": iv["median"], "impact_ci95": iv.get("median_ci95"),
                    "time": tl["median"], "time_ci95": tl.get("median_ci95"),
                    "privileged": run.privileged(cid), "success_rate": g.get("success_rate")}
    front = stats.pareto_front({c: (p["impact"], p["time"]) for c, p in pts.items()
                                if not p["privileged"]})
    return pts, front


def _seed(base: int, *parts: str) -> int:
    return (base + zlib.crc32("/".join(parts).encode())) % (2**32)


def paired_by_condition(run: RunData, *, n_resamples: int = 300) -> dict[str, dict[str, dict[str, Any]]]:
    """Each controller vs the summary's reference on each sea state's common scenarios.

    Impact velocity, failures +inf (as ``dockbench.summary``); Wilcoxon signed-rank, Holm over
    the controllers within a sea state (the privileged bound apart), probability of
    improvement with its bootstrap CI, and the median of the paired differences (both landed)
    with its order-statistic CI.
    """
    from dockbench import stats

    ref = run.summary.get("reference")
    if ref not in run.by_controller:
        return {}
    seed = int(run.summary.get("seed", 0))
    out: dict[str, dict[str, dict[str, Any]]] = {}
    ref_vals = dict(zip(map(episode_key, run.by_controller[ref]), impact_values(run.by_controller[ref])))
    for cond in run.condition_names:
        rows = {}
        for cid in run.controller_ids:
            if cid == ref or cid not in run.by_controller:
                continue
            mine = {k: v for k, v in zip(map(episode_key, run.by_controller[cid]),
                                         impact_values(run.by_controller[cid])) if k[0] == cond}
            common = sorted(set(mine) & {k for k in ref_vals if k[0] == cond})
            if not common:
                continue
            rows[cid] = paired_row([mine[k] for k in common], [ref_vals[k] for k in common],
                                   seed=seed, cond=cond, cid=cid, n_resamples=n_resamples)
        apart = {c for c in rows if (run.summary["controllers"].get(c) or {}).get("privileged")}
        for cid, adj in stats.holm_apart({c: r["wilcoxon_p"] for c, r in rows.items()}, apart).items():
            rows[cid]["holm_p"] = adj
        if rows:
            out[cond] = rows
    return out


def paired_row(a: list[float], b: list[float], *, seed: int, cond: str, cid: str,
               n_resamples: int) -> dict[str, Any]:
    """One sea state's paired comparison of impacts ``a`` (the controller) against ``b`` (the
    reference) on common scenarios, failures as +inf. ``direction`` is the signed-rank test's
    own (+1: the controller lands softer), which the report colours a significant row by; the
    probability of improvement is unpaired and can point the other way."""
    from dockbench import stats

    _, p, used = stats.paired_wilcoxon(a, b)
    poi = stats.probability_of_improvement([a], [b], seed=_seed(seed, "poi", cond, cid), n_resamples=n_resamples)
    diffs = [x - y for x, y in zip(a, b) if math.isfinite(x) and math.isfinite(y)]
    d = stats.describe(diffs, seed=_seed(seed, "diff", cond, cid), n_resamples=1000)
    return {"n": len(a), "n_differing": used, "wilcoxon_p": p, "direction": stats.paired_direction(a, b),
            "poi": poi["poi"], "poi_ci95": poi["ci95"], "n_both_landed": len(diffs),
            "median_difference_mps": d["median"], "median_difference_ci95": d["median_ci95"]}


def pooled_differences(run: RunData) -> dict[str, dict[str, Any]]:
    """CI of the pooled median paired difference (the summary gives its point, not its interval)."""
    from dockbench import stats

    ref = run.summary.get("reference")
    if ref not in run.by_controller:
        return {}
    seed = int(run.summary.get("seed", 0))
    ref_vals = dict(zip(map(episode_key, run.by_controller[ref]), impact_values(run.by_controller[ref])))
    out = {}
    for cid in run.controller_ids:
        if cid == ref or cid not in run.by_controller:
            continue
        mine = dict(zip(map(episode_key, run.by_controller[cid]), impact_values(run.by_controller[cid])))
        diffs = [mine[k] - ref_vals[k] for k in sorted(set(mine) & set(ref_vals))
                 if math.isfinite(mine[k]) and math.isfinite(ref_vals[k])]
        d = stats.describe(diffs, seed=_seed(seed, "diff", "all", cid), n_resamples=1000)
        out[cid] = {"median_difference_mps": d["median"], "median_difference_ci95": d["median_ci95"],
                    "n_both_landed": len(diffs)}
    return out


def common_trajectory(run: RunData) -> tuple[str, int] | None:
    """One (condition, scenario) whose trajectory every controller has: the roughest sea state
    where all have one, lowest scenario index; else the scenario most controllers share."""
    have: dict[tuple[str, int], set[str]] = {}
    for cid, cond, idx in run.trajectories:
        have.setdefault((cond, idx), set()).add(cid)
    if not have:
        return None
    hs = {c["name"]: float(c.get("hs_m") or 0.0) for c in run.conditions}
    wanted = set(run.controller_ids)
    return max(have, key=lambda k: (len(have[k] & wanted), hs.get(k[0], 0.0), -k[1]))


def _numeric_series(values: Any, n: int) -> list[float] | None:
    if not isinstance(values, list) or len(values) != n:
        return None
    out = []
    for v in values:
        if v is None:
            out.append(math.nan)
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            out.append(float(v))
        else:
            return None
    return out if any(math.isfinite(v) for v in out) else None


def training_curves(run: RunData) -> dict[str, dict[str, Any]]:
    """Per controller whose manifest config carries ``training.curves``: x name, x and series.

    The agents' trainer writes ``{"timesteps": [...], "episode": [...], "return_mean": [...],
    "success_rate": [...], ...}`` (equal-length lists); any such dict of numeric lists works.
    Malformed curves are skipped, never fatal.
    """
    out: dict[str, dict[str, Any]] = {}
    for c in run.manifest.get("controllers", []):
        cfg = c.get("config") if isinstance(c, dict) else None
        training = cfg.get("training") if isinstance(cfg, dict) else None
        curves = training.get("curves") if isinstance(training, dict) else None
        if not isinstance(curves, dict) or not curves:
            continue
        xkey = next((k for k in CURVE_X_KEYS if isinstance(curves.get(k), list) and curves[k]), None)
        if xkey is None:
            continue
        n = len(curves[xkey])
        x = _numeric_series(curves[xkey], n)
        if x is None:
            continue
        series = {str(k): s for k, v in curves.items() if k not in CURVE_X_KEYS
                  and (s := _numeric_series(v, n)) is not None}
        if series:
            out[str(c.get("id"))] = {"x_name": xkey, "x": x, "series": series}
    return out
