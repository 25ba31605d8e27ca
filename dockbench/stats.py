"""Statistics for landing benchmarks: small pure functions, tested on hand-made cases.

Owns: success-rate intervals (Wilson), location/tail statistics with their CIs (order
statistics for quantiles, ``scipy.stats.quantile_test``; seeded ``scipy.stats.bootstrap`` for
the mean and the IQM, its ``rng`` actually used), the interquartile mean, paired
comparisons on common scenarios (Wilcoxon signed-rank, Holm correction), the probability of
improvement (rliable, Agarwal et al. 2021), and performance profiles. Does not own: reading
the store or writing summaries (``dockbench.summary``).

Conventions: lower impact velocity and lower time to land are better. An episode that did
not land has no impact velocity; paired tests and profiles treat it as worse than any
landing (+inf), never as missing, so a controller cannot look better by failing.
"""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Sequence

import numpy as np
from scipy import stats as sps

__all__ = ["wilson_interval", "iqm", "describe", "quantile_interval", "QUANTILES", "STATISTICS", "paired_wilcoxon", "paired_direction", "holm",
           "holm_apart",
           "probability_of_improvement", "performance_profile", "pareto_front", "penalized"]

Z95 = 1.959963984540054
BCA_MIN_N = 20
BCA_MAX_N = 2000


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion (Wilson 1927). (0, 1) when n = 0.

    It always contains k/n: at k = 0 (k = n) its lower (upper) end is exactly 0 (1), where the
    formula's rounding gives ~1e-17 (0.9999999999999999), which drew negative error bars.

    Args:
        successes: Number of successes k, an integer in ``[0, n]``.
        n: Number of trials; ``n <= 0`` gives the vacuous interval (0, 1).
        confidence: Two-sided confidence level in (0, 1).

    Returns:
        The interval ``(lo, hi)``, with ``0 <= lo <= k/n <= hi <= 1``.

    Raises:
        ValueError: If ``successes`` is outside ``[0, n]`` (for ``n > 0``).
    """
    if n <= 0:
        return (0.0, 1.0)
    if not 0 <= successes <= n:
        raise ValueError(f"successes must be in [0, n={n}], got {successes}")
    z = sps.norm.ppf(0.5 + confidence / 2)
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    lo = 0.0 if successes == 0 else max(0.0, min(p, centre - half))
    hi = 1.0 if successes == n else min(1.0, max(p, centre + half))
    return (lo, hi)


def iqm(x, axis: int = -1) -> np.ndarray | float:
    """Interquartile mean: the mean of the middle 50 % (scipy's trim_mean with 25 % cut).

    Args:
        x: Array-like of values, any shape.
        axis: Axis along which the IQM is taken.

    Returns:
        The IQM in the units of ``x``: a float for 1-D input, otherwise an array with
            ``axis`` removed.
    """
    return sps.trim_mean(x, 0.25, axis=axis)


def _p95(a, axis=-1):
    return np.percentile(a, 95, axis=axis)


STATISTICS = {
    "median": lambda a, axis=-1: np.median(a, axis=axis),
    "mean": lambda a, axis=-1: np.mean(a, axis=axis),
    "iqm": iqm,
    "p95": _p95,
}
"""The location/tail statistics :func:`describe` reports, name to ``f(a, axis=-1)``."""


BOOTSTRAPPED = ("mean", "iqm")
"""The statistics whose interval is a bootstrap one (the quantiles' are order statistics)."""


def _bootstrapped_statistics(sample: np.ndarray, axis: int = -1) -> np.ndarray:
    """mean and IQM along ``axis`` from one sort (the bootstrap's hot path); equal to
    ``np.mean`` and ``scipy.stats.trim_mean(., 0.25)``, which a test pins them to."""
    s = np.sort(np.moveaxis(np.asarray(sample, dtype=float), axis, -1), axis=-1)
    n = s.shape[-1]
    cut = int(0.25 * n)
    return np.stack([s.mean(axis=-1), s[..., cut:n - cut].mean(axis=-1)])


QUANTILES = {"median": 0.5, "p95": 0.95}
"""The statistics whose interval is the distribution-free one of order statistics."""


@functools.lru_cache(maxsize=4096)
def _order_statistic_ranks(n: int, p: float, confidence: float) -> tuple[float, float]:
    """The 0-based ranks (NaN: none) of the ends of ``scipy.stats.quantile_test``'s two-sided
    interval of the p-quantile from n values. They depend on (n, p, confidence) alone, so the
    interval of ``arange(n)`` is the ranks themselves, computed once (a call costs ~0.8 ms)."""
    ci = sps.quantile_test(np.arange(n, dtype=float), q=0.0, p=p).confidence_interval(confidence)
    return float(ci.low), float(ci.high)


def quantile_interval(a: Sequence[float], p: float, confidence: float = 0.95) -> list[float | None] | None:
    """Distribution-free ``confidence`` interval of the p-quantile: two order statistics of
    ``a`` (``scipy.stats.quantile_test``), covering the quantile with probability >=
    ``confidence`` whatever the distribution: no resampling, so no shortfall on small samples.

    An end the sample is too small to give is None: the median needs 6 values, a p95's upper
    end 72 (below, even the sample maximum exceeds the p95 with probability < 97.5 %). Returns
    None when neither end exists.

    Args:
        a: Sample values, shape ``(n,)``, assumed finite.
        p: Quantile level in (0, 1), e.g. 0.5 for the median.
        confidence: Two-sided confidence level in (0, 1).

    Returns:
        ``[lo, hi]`` in the units of ``a``, either end None where the sample is too small
            to give it; None when ``a`` is empty or neither end exists.
    """
    s = np.sort(np.asarray(a, dtype=float))
    if s.size == 0:
        return None
    lo, hi = (None if math.isnan(r) else float(s[int(r)]) for r in _order_statistic_ranks(s.size, p, confidence))
    return None if lo is None and hi is None else [lo, hi]


def describe(x: Sequence[float], *, seed: int = 0, n_resamples: int = 2000,
             confidence: float = 0.95) -> dict[str, object]:
    """median, mean, IQM and p95 of ``x``, each with a 95 % CI where the sample can give one.

    The median's and the p95's are distribution-free (:func:`quantile_interval`, order
    statistics), so they hold their coverage at any n; an end the sample cannot give is None.
    The mean's and the IQM's are seeded bootstrap intervals (BCa, the percentile interval above
    ``BCA_MAX_N``) from ``BCA_MIN_N`` values on; below, bootstrap intervals cover well under
    95 % (a percentile interval of the mean of 8 skewed values, ~85 %) and none is given.

    Returns ``{"n", "median", "median_ci95": [lo, hi] | None, "mean", ..., "ci95"}`` where
    ``ci95`` repeats the median's interval (the headline statistic); with no data all are None.

    Args:
        x: Sample values, shape ``(n,)``; None and non-finite entries (no landing) are
            dropped before anything is computed.
        seed: Seed of the bootstrap's random generator, so intervals are reproducible.
        n_resamples: Number of bootstrap resamples for the mean's and the IQM's interval.
        confidence: Two-sided confidence level in (0, 1) of every interval.

    Returns:
        A dict with ``"n"`` (the number of finite values), for each name in
            :data:`STATISTICS` its point value and its ``"<name>_ci95"`` interval
            (``[lo, hi]``, an end None where the sample cannot give it, or None), and
            ``"ci95"``; values are in the units of ``x``.
    """
    a = np.asarray([v for v in x if v is not None and math.isfinite(v)], dtype=float)
    out: dict[str, object] = {"n": int(a.size)}
    names = list(STATISTICS)
    if a.size == 0:
        for k in names:
            out[k], out[f"{k}_ci95"] = None, None
        out["ci95"] = None
        return out
    points = {k: float(STATISTICS[k](a)) for k in names}
    lows: list[float | None]
    highs: list[float | None]
    if a.size < BCA_MIN_N:
        lows, highs = [None] * len(BOOTSTRAPPED), [None] * len(BOOTSTRAPPED)
    elif np.ptp(a) == 0:
        lows, highs = [points[k] for k in BOOTSTRAPPED], [points[k] for k in BOOTSTRAPPED]
    else:
        stat = _bootstrapped_statistics

        # The jackknife of BCa holds an n x (n - 1) array (800 MB at n = 10 000); above
        # BCA_MAX_N its corrections are negligible and the percentile interval is used.
        # Resamples are drawn in batches so memory stays ~n x 200 floats.
        method = "BCa" if a.size <= BCA_MAX_N else "percentile"
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # BCa on heavily tied samples warns; we fall back
            res = sps.bootstrap((a,), stat, n_resamples=n_resamples, confidence_level=confidence,
                                method=method, vectorized=True, batch=200,
                                rng=np.random.default_rng(seed))
        lows = [float(v) for v in res.confidence_interval.low]
        highs = [float(v) for v in res.confidence_interval.high]
        if not all(math.isfinite(v) for v in lows + highs):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                res = sps.bootstrap((a,), stat, n_resamples=n_resamples, confidence_level=confidence,
                                    method="percentile", vectorized=True, batch=200,
                                    rng=np.random.default_rng(seed))
            lows = [float(v) for v in res.confidence_interval.low]
            highs = [float(v) for v in res.confidence_interval.high]
    boot = dict(zip(BOOTSTRAPPED, zip(lows, highs)))
    for k in names:
        p = out[k] = points[k]
        if k in QUANTILES:
            out[f"{k}_ci95"] = quantile_interval(a, QUANTILES[k], confidence)
        else:
            lo, hi = boot[k]
            out[f"{k}_ci95"] = None if lo is None or hi is None else [min(lo, p), max(hi, p)]
    out["ci95"] = out["median_ci95"]
    return out


def penalized(*samples: np.ndarray) -> list[np.ndarray]:
    """Non-finite values (no landing) become one common value larger than any observation
    in any of ``samples``, so failures rank worst and two failures tie.

    Args:
        *samples: Array-likes of values (any shapes); NaN or inf marks a failure.

    Returns:
        One float array per sample, same shape, with every non-finite entry replaced by
            the common penalty value.
    """
    arrays = [np.asarray(x, dtype=float) for x in samples]
    finite = [a[np.isfinite(a)] for a in arrays]
    top = max((f.max() for f in finite if f.size), default=0.0)
    worst = abs(top) * 10 + 1e6
    return [np.where(np.isfinite(a), a, worst) for a in arrays]


def paired_wilcoxon(a: Sequence[float], b: Sequence[float]) -> tuple[float, float, int]:
    """Wilcoxon signed-rank test of paired samples (same scenarios); two-sided.

    Non-finite entries (no landing) rank worst. Pairs where both failed carry no information
    and are dropped (zero differences, Wilcoxon's zero_method). Returns (statistic, p, n_used);
    p = 1 when no pair differs.

    Args:
        a: Values of the first controller, shape ``(n,)``, one per scenario.
        b: Values of the second controller on the same scenarios, shape ``(n,)``.

    Returns:
        ``(statistic, p, n_used)``: the Wilcoxon statistic, the two-sided p-value and the
            number of pairs that differ.

    Raises:
        ValueError: If ``a`` and ``b`` differ in shape.
    """
    x, y = penalized(np.asarray(a, float), np.asarray(b, float))
    if x.shape != y.shape:
        raise ValueError(f"paired samples need one length, got {x.shape} and {y.shape}")
    keep = (x - y) != 0
    n = int(np.count_nonzero(keep))
    if n == 0:
        return (0.0, 1.0, 0)
    # drop the zero differences first (Wilcoxon's own rule) so scipy can use the exact
    # distribution for small n; left in, they force the normal approximation
    res = sps.wilcoxon(x[keep], y[keep], alternative="two-sided")
    return (float(res.statistic), float(res.pvalue), n)


def paired_direction(a: Sequence[float], b: Sequence[float]) -> int:
    """Which way :func:`paired_wilcoxon` leans: +1 if ``a`` is the lower (better) sample, -1
    if ``b`` is, 0 on a tie -- from the signed-rank sums of the same penalized differences the
    test uses (failures worst), so a significant test and its direction always agree.

    Args:
        a: Values of the first controller, shape ``(n,)``, one per scenario.
        b: Values of the second controller on the same scenarios, shape ``(n,)``.

    Returns:
        +1, -1 or 0 as above.
    """
    x, y = penalized(np.asarray(a, float), np.asarray(b, float))
    d = x - y
    d = d[d != 0]
    if d.size == 0:
        return 0
    ranks = sps.rankdata(np.abs(d))
    lower, higher = ranks[d < 0].sum(), ranks[d > 0].sum()
    return int(lower > higher) - int(lower < higher)


def holm(pvalues: Sequence[float]) -> list[float]:
    """Holm-Bonferroni adjusted p-values (step-down, monotone, capped at 1). A NaN (no test
    possible) stays NaN and is not counted in the family.

    Args:
        pvalues: Raw p-values of the family, shape ``(m,)``; NaN for no test.

    Returns:
        The adjusted p-values, in the order of ``pvalues``.
    """
    p = np.asarray(pvalues, dtype=float)
    valid = np.flatnonzero(~np.isnan(p))
    m = valid.size
    adjusted = np.full(p.size, np.nan)
    running = 0.0
    for rank, idx in enumerate(valid[np.argsort(p[valid], kind="stable")]):
        running = max(running, (m - rank) * p[idx])
        adjusted[idx] = min(1.0, running)
    return adjusted.tolist()


def holm_apart(pvalues: dict[str, float], apart: set[str]) -> dict[str, float]:
    """:func:`holm` over the ids not in ``apart``, and separately over those in it.

    The privileged bound (the oracle) is shown, never ranked, so it is no member of the family
    that corrects the real controllers' tests. (Holm being step-down, an oracle with the
    smallest p, the usual case, would not change their adjusted values; one with a larger p
    would raise them.)

    Args:
        pvalues: Raw p-value per controller id; NaN for no test.
        apart: Ids corrected as a family of their own (e.g. the oracle).

    Returns:
        The adjusted p-value per id, keys in the order of ``pvalues``.
    """
    out: dict[str, float] = {}
    for family in ([c for c in pvalues if c not in apart], [c for c in pvalues if c in apart]):
        out.update(zip(family, holm([pvalues[c] for c in family]) if family else []))
    return {c: out[c] for c in pvalues}


def _poi(x: np.ndarray, y: np.ndarray) -> float:
    """P(X < Y) + P(X = Y)/2 for lower-is-better samples: Mann-Whitney U / (n m), from ranks
    (O(N log N); the pairwise comparison matrix would be n x m)."""
    n, m = x.size, y.size
    ranks = sps.rankdata(np.concatenate([x, y]))  # ties get average ranks: they count 1/2
    u_y = ranks[n:].sum() - m * (m + 1) / 2.0     # pairs with y > x, ties halved
    return float(u_y / (n * m))


def probability_of_improvement(a_by_task: Sequence[Sequence[float]], b_by_task: Sequence[Sequence[float]],
                               *, seed: int = 0, n_resamples: int = 1000,
                               confidence: float = 0.95) -> dict[str, object]:
    """rliable's probability of improvement of A over B (lower is better), averaged over tasks.

    P(A > B) = (1/K) sum_k P(X_k < Y_k), X_k and Y_k the per-episode values of A and B on task
    (sea state) k; failures rank worst. CI: stratified bootstrap, resampling episodes within
    each task, seeded.

    Args:
        a_by_task: Per-task samples of A, one sequence of per-episode values per task.
        b_by_task: Per-task samples of B, the same tasks in the same order.
        seed: Seed of the bootstrap's random generator.
        n_resamples: Number of stratified bootstrap resamples.
        confidence: Two-sided confidence level in (0, 1) of the interval.

    Returns:
        ``{"poi": P(A > B), "ci95": [lo, hi]}``, probabilities in [0, 1]; the interval
            always contains the point value.

    Raises:
        ValueError: If there are no tasks, the two lists differ in length, or a task has
            an empty sample.
    """
    if not a_by_task or len(a_by_task) != len(b_by_task) or any(
            len(a) == 0 or len(b) == 0 for a, b in zip(a_by_task, b_by_task)):
        raise ValueError("probability_of_improvement needs non-empty samples for every task")
    flat = penalized(*[np.asarray(v, float) for v in (*a_by_task, *b_by_task)])
    xs, ys = flat[:len(a_by_task)], flat[len(a_by_task):]
    point = float(np.mean([_poi(x, y) for x, y in zip(xs, ys)]))
    rng = np.random.default_rng(seed)
    boots = np.empty(n_resamples)
    for i in range(n_resamples):
        boots[i] = np.mean([_poi(x[rng.integers(0, x.size, x.size)], y[rng.integers(0, y.size, y.size)])
                            for x, y in zip(xs, ys)])
    alpha = (1 - confidence) / 2
    lo, hi = np.quantile(boots, [alpha, 1 - alpha])
    return {"poi": point, "ci95": [float(min(lo, point)), float(max(hi, point))]}


def performance_profile(x: Sequence[float], taus: Sequence[float]) -> list[float]:
    """Share of episodes with value <= tau, for each tau (failures never count).

    Args:
        x: Per-episode values, shape ``(n,)``; None (or NaN) marks a failure.
        taus: Thresholds, in the units of ``x``.

    Returns:
        The share in [0, 1] for each tau, in the order of ``taus``; all 0 when ``x`` is
            empty.
    """
    a = np.asarray([v if v is not None else math.inf for v in x], dtype=float)
    if a.size == 0:
        return [0.0 for _ in taus]
    return [float(np.mean(a <= t)) for t in taus]


def pareto_front(points: dict[str, tuple[float, float]]) -> list[str]:
    """Names whose (impact, time) is not dominated (both lower-is-better).

    Args:
        points: ``(impact velocity, time to land)`` per controller name; a pair with a
            non-finite member is never on the front.

    Returns:
        The non-dominated names, in the order of ``points``.
    """
    front = []
    for name, (v, t) in points.items():
        if not (math.isfinite(v) and math.isfinite(t)):
            continue
        dominated = any(v2 <= v and t2 <= t and (v2 < v or t2 < t)
                        for other, (v2, t2) in points.items() if other != name
                        and math.isfinite(v2) and math.isfinite(t2))
        if not dominated:
            front.append(name)
    return front
