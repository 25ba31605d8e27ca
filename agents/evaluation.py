"""Evaluate a controller on a suite's scenarios and summarize it with confidence intervals.

Owns: the small, single-process evaluation loop used by ``dockbench train`` (held-out check
at the end of training) and the agents' benchmark scripts -- ``run_episode`` over (condition,
index) of one split -- and its summary: success rate with a Wilson 95 % interval; median and
mean impact velocity and time to land (touched-down episodes) with the report's 95 %
intervals (``dockbench.stats.describe``: order statistics for the median, a seeded bootstrap
for the mean from 20 values on); inference p50 (median over episodes) and p99 (over every
decision). Does not own: the parallel harness, the store or the statistics themselves
(``dockbench.harness`` / ``dockbench.stats``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from dockbench import stats
from dockbench.controller import Controller
from dockbench.episode import EpisodeResult, run_episode
from dockbench.ranking import percent_interval
from dockbench.scenarios import make_scenario
from dockbench.suites import Suite

__all__ = ["evaluate", "summarize", "format_summary"]


def evaluate(controller: Controller, suite: Suite, *, conditions: Sequence[str] | None = None,
             episodes: int | None = None, split: str = "eval", start: int = 0) -> list[EpisodeResult]:
    """Run ``controller`` on scenarios ``start .. start + episodes - 1`` of each condition.

    ``episodes`` defaults to the suite's ``episodes``; ``split="train"`` gives the tuning
    scenarios (never the ones the harness reports).

    Args:
        controller: The controller, run in this process.
        suite: The suite.
        conditions: Condition names; None: all of the suite's.
        episodes: Scenarios per condition; None: the suite's ``episodes``.
        split: ``"eval"`` or ``"train"``.
        start: Index of the first scenario.

    Returns:
        One result per episode, condition by condition.

    Raises:
        ConfigError: a condition or the split is unknown (``make_scenario``).
    """
    names = list(conditions) if conditions else [c.name for c in suite.conditions]
    n = suite.episodes if episodes is None else episodes
    return [run_episode(make_scenario(suite, c, i, split), controller)
            for c in names for i in range(start, start + n)]


def _stats(values: list[float], seed: int) -> dict[str, Any]:
    """median (with its order-statistic interval), mean (with a seeded BCa interval from 20
    values on) and p95 of ``values``: ``dockbench.stats.describe``, the report's statistics,
    so a number here and in a run's report is computed the same way. A missing interval or end
    is None."""
    d = stats.describe(values, seed=seed)
    return {"n": d["n"], "median": d["median"], "median_ci": d["median_ci95"] or [None, None],
            "mean": d["mean"], "mean_ci": d["mean_ci95"] or [None, None], "p95": d["p95"]}


def _group(results: Sequence[EpisodeResult], seed: int) -> dict[str, Any]:
    n = len(results)
    k = sum(r.success for r in results)
    landed = [r for r in results if r.landed]
    reasons: dict[str, int] = {}
    for r in results:
        if r.failure_reason:
            reasons[r.failure_reason] = reasons.get(r.failure_reason, 0) + 1
    # as summary.json: p50 the median over timed episodes, p99 over every timed decision
    timed = [r for r in results if r.decision_us is not None and len(r.decision_us)]
    p50 = [r.inference_us_p50 for r in (timed or results) if r.inference_us_p50 is not None]
    if timed:
        p99 = [float(np.percentile(np.concatenate([r.decision_us for r in timed]).astype(float), 99))]
    else:
        p99 = [r.inference_us_p99 for r in results if r.inference_us_p99 is not None]
    return {
        "episodes": n, "success_rate": k / n if n else None,
        "success_ci": list(stats.wilson_interval(k, n)) if n else [None, None],
        "landed_rate": len(landed) / n if n else None,
        "impact_velocity_mps": _stats([r.impact_velocity_mps for r in landed], seed),
        "uav_velocity_mps": _stats([abs(r.uav_velocity_mps) for r in landed], seed),
        "time_to_land_s": _stats([r.time_to_land_s for r in landed], seed),
        "inference_us_p50": float(np.median(p50)) if p50 else None,
        "inference_us_p99": float(np.median(p99)) if p99 else None,
        "failures": reasons,
    }


def summarize(results: Sequence[EpisodeResult], *, seed: int = 0) -> dict[str, Any]:
    """Per-condition and pooled (``"all"``) statistics of ``results``.

    Args:
        results: Episode results.
        seed: Seed of the bootstrap intervals.

    Returns:
        ``{condition: stats, ..., "all": stats}``; each holds ``episodes``,
        ``success_rate`` and its Wilson ``success_ci``, ``landed_rate``, statistics of
        ``impact_velocity_mps``, ``uav_velocity_mps`` (m/s) and ``time_to_land_s`` (s) over
        the landed episodes, ``inference_us_p50``/``_p99`` (us) and ``failures`` by reason.
    """
    out: dict[str, Any] = {}
    for c in dict.fromkeys(r.condition for r in results):
        out[c] = _group([r for r in results if r.condition == c], seed)
    out["all"] = _group(list(results), seed)
    return out


def _fmt(s: dict[str, Any], key: str) -> str:
    v, ci = s[key]["median"], s[key]["median_ci"]
    if v is None:
        return "-"
    return f"{v:.3f} [{ci[0]:.3f}, {ci[1]:.3f}]" if ci[0] is not None and not math.isnan(ci[0]) else f"{v:.3f}"


def format_summary(summary: dict[str, Any]) -> str:
    """A plain-text table: success, median impact and time to land with 95 % CIs, inference.

    Args:
        summary: What :func:`summarize` returns.

    Returns:
        The table, one line per entry of ``summary`` after a header.
    """
    lines = [f"{'condition':<10} {'n':>4} {'success':>16} {'impact m/s (median, 95% CI)':>30} "
             f"{'time to land s':>24} {'p50 us':>7}"]
    for c, s in summary.items():
        succ = f"{100 * s['success_rate']:.0f}% {percent_interval(s['success_ci'])}"
        inf = f"{s['inference_us_p50']:.1f}" if s["inference_us_p50"] is not None else "-"
        lines.append(f"{c:<10} {s['episodes']:>4} {succ:>16} {_fmt(s, 'impact_velocity_mps'):>30} "
                     f"{_fmt(s, 'time_to_land_s'):>24} {inf:>7}")
    return "\n".join(lines)
