"""Evaluate a controller on a suite's scenarios and summarize it with confidence intervals.

Owns: the small, single-process evaluation loop used by ``dockbench train`` (held-out check
at the end of training) and the agents' benchmark scripts -- ``run_episode`` over (condition,
index) of one split -- and its summary: success rate with a Wilson 95 % interval; median and
mean impact velocity and time to land (touched-down episodes) with seeded percentile-
bootstrap 95 % intervals; inference p50 (median over episodes) and p99 (over every
decision). Does not own: the parallel harness, the store or the report statistics
(``dockbench.harness`` / ``dockbench.stats``); this is numpy only.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np

from dockbench.controller import Controller
from dockbench.episode import EpisodeResult, run_episode
from dockbench.scenarios import make_scenario
from dockbench.suites import Suite

__all__ = ["evaluate", "summarize", "bootstrap_ci", "wilson_interval", "format_summary"]


def evaluate(controller: Controller, suite: Suite, *, conditions: Sequence[str] | None = None,
             episodes: int | None = None, split: str = "eval", start: int = 0) -> list[EpisodeResult]:
    """Run ``controller`` on scenarios ``start .. start + episodes - 1`` of each condition.

    ``episodes`` defaults to the suite's ``episodes``; ``split="train"`` gives the tuning
    scenarios (never the ones the harness reports).
    """
    names = list(conditions) if conditions else [c.name for c in suite.conditions]
    n = suite.episodes if episodes is None else episodes
    return [run_episode(make_scenario(suite, c, i, split), controller)
            for c in names for i in range(start, start + n)]


def wilson_interval(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval for k successes in n trials (n > 0)."""
    if n <= 0:
        return (math.nan, math.nan)
    p = k / n
    denom = 1 + z * z / n
    center = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, center - half), min(1.0, center + half))


def bootstrap_ci(x: Iterable[float], stat: Callable[..., np.ndarray] = np.median, *,
                 n_boot: int = 2000, seed: int = 0, level: float = 0.95) -> tuple[float, float]:
    """Percentile-bootstrap interval of ``stat`` over ``x`` (seeded; NaN for < 2 values).

    ``stat`` must take ``axis=`` (np.median, np.mean): resamples are evaluated at once.
    """
    a = np.asarray(list(x), dtype=float)
    if a.size < 2:
        return (math.nan, math.nan)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, a.size, size=(n_boot, a.size))
    stats = stat(a[idx], axis=1)
    lo, hi = np.percentile(stats, [50 * (1 - level), 50 * (1 + level)])
    return (float(lo), float(hi))


def _stats(values: list[float], seed: int) -> dict[str, Any]:
    if not values:
        return {"n": 0, "median": None, "median_ci": [None, None], "mean": None, "mean_ci": [None, None],
                "p95": None}
    a = np.asarray(values, dtype=float)
    return {"n": int(a.size), "median": float(np.median(a)), "median_ci": list(bootstrap_ci(a, np.median, seed=seed)),
            "mean": float(a.mean()), "mean_ci": list(bootstrap_ci(a, np.mean, seed=seed)),
            "p95": float(np.percentile(a, 95))}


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
        "episodes": n, "success_rate": k / n if n else None, "success_ci": list(wilson_interval(k, n)),
        "landed_rate": len(landed) / n if n else None,
        "impact_velocity_mps": _stats([r.impact_velocity_mps for r in landed], seed),
        "uav_velocity_mps": _stats([abs(r.uav_velocity_mps) for r in landed], seed),
        "time_to_land_s": _stats([r.time_to_land_s for r in landed], seed),
        "inference_us_p50": float(np.median(p50)) if p50 else None,
        "inference_us_p99": float(np.median(p99)) if p99 else None,
        "failures": reasons,
    }


def summarize(results: Sequence[EpisodeResult], *, seed: int = 0) -> dict[str, Any]:
    """Per-condition and pooled (``"all"``) statistics of ``results``."""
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
    """A plain-text table: success, median impact and time to land with 95 % CIs, inference."""
    lines = [f"{'condition':<10} {'n':>4} {'success':>16} {'impact m/s (median, 95% CI)':>30} "
             f"{'time to land s':>24} {'p50 us':>7}"]
    for c, s in summary.items():
        lo, hi = s["success_ci"]
        succ = f"{100 * s['success_rate']:.0f}% [{100 * lo:.0f}, {100 * hi:.0f}]"
        inf = f"{s['inference_us_p50']:.1f}" if s["inference_us_p50"] is not None else "-"
        lines.append(f"{c:<10} {s['episodes']:>4} {succ:>16} {_fmt(s, 'impact_velocity_mps'):>30} "
                     f"{_fmt(s, 'time_to_land_s'):>24} {inf:>7}")
    return "\n".join(lines)
