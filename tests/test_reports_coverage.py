"""Do the intervals the reports print cover the truth about 95 % of the time?

Many synthetic samples with a known answer, each interval computed exactly as the reports
compute it; the share of intervals that contain the truth must be near 0.95 (binomial sd
about sqrt(0.95 * 0.05 / trials)). The fast tests cover the intervals the reports layer
computes itself; the slow one every statistic of ``dockbench.stats.describe``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats as sps

from dockbench import stats
from dockbench.reports.compare import _median_diff_ci


def test_wilson_interval_coverage():
    # exact coverage: sum of binomial probabilities of the counts whose interval holds p
    for p, n in ((0.9, 50), (0.5, 50), (0.75, 200)):
        k = np.arange(n + 1)
        covered = [lo <= p <= hi for lo, hi in (stats.wilson_interval(int(i), n) for i in k)]
        coverage = float(sps.binom.pmf(k, n, p)[covered].sum())
        assert 0.92 <= coverage <= 0.98, (p, n, coverage)


def test_paired_difference_interval_coverage():
    # reports: median of per-scenario differences, CI from describe() (BCa), as in compare/paired
    rng = np.random.default_rng(1)
    trials, hits = 150, 0
    for i in range(trials):
        d = rng.normal(-0.05, 0.1, 50)  # symmetric: true median -0.05
        lo, hi = stats.describe(d, seed=i, n_resamples=1000)["median_ci95"]
        hits += lo <= -0.05 <= hi
    assert 0.88 <= hits / trials <= 0.99


def test_unpaired_median_difference_interval_coverage():
    # compare --unpaired: median(B) - median(A) with a two-sample percentile bootstrap
    rng = np.random.default_rng(2)
    truth = math.exp(0.0) * 0.7 - math.exp(0.0)  # lognormal(0, s) median is 1; B scaled by 0.7
    trials, hits = 150, 0
    for i in range(trials):
        a = list(rng.lognormal(0.0, 0.4, 60))
        b = list(0.7 * rng.lognormal(0.0, 0.4, 60))
        _, (lo, hi) = _median_diff_ci(a, b, seed=i)
        hits += lo <= truth <= hi
    assert 0.88 <= hits / trials <= 0.99


@pytest.mark.slow
def test_describe_interval_coverage_for_every_statistic():
    # 600 lognormal samples of n = 80 (impact velocities are skewed like this); true values
    # from a sample of 4 million. p95 of n = 80 is a hard case for any bootstrap: it must
    # not fall below 85 %.
    rng = np.random.default_rng(3)
    sigma, n, trials = 0.4, 80, 600
    big = rng.lognormal(0.0, sigma, 4_000_000)
    truth = {"median": 1.0, "mean": math.exp(sigma**2 / 2), "iqm": float(stats.iqm(big)),
             "p95": math.exp(sigma * sps.norm.ppf(0.95))}
    hits = dict.fromkeys(truth, 0)
    for i in range(trials):
        d = stats.describe(rng.lognormal(0.0, sigma, n), seed=i, n_resamples=2000)
        for k, v in truth.items():
            lo, hi = d[f"{k}_ci95"]
            hits[k] += lo <= v <= hi
    cover = {k: h / trials for k, h in hits.items()}
    print("empirical coverage of the 95 % intervals:", cover)
    for k in ("median", "mean", "iqm"):
        assert 0.91 <= cover[k] <= 0.98, cover
    assert cover["p95"] >= 0.85, cover
