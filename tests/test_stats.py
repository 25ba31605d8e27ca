"""dockbench.stats on hand-made cases (rliable-style: tiny inputs, known answers)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats as sps

from dockbench import stats


def test_wilson_interval_hand_worked():
    # 8/10 at 95 %: centre (0.8 + z^2/20)/(1 + z^2/10), half z sqrt(0.016 + z^2/400)/(1 + z^2/10)
    z = 1.959963984540054
    centre = (0.8 + z * z / 20) / (1 + z * z / 10)
    half = z * math.sqrt(0.8 * 0.2 / 10 + z * z / 400) / (1 + z * z / 10)
    assert stats.wilson_interval(8, 10) == pytest.approx((centre - half, centre + half))
    assert stats.wilson_interval(8, 10) == pytest.approx((0.4902, 0.9433), abs=1e-4)
    lo, hi = stats.wilson_interval(0, 20)
    assert lo == 0.0 and 0.16 < hi < 0.17
    assert stats.wilson_interval(0, 0) == (0.0, 1.0)


def test_iqm_is_mean_of_middle_half():
    x = np.array([0, 1, 2, 3, 4, 5, 6, 100.0])
    assert stats.iqm(x) == pytest.approx(np.mean([2, 3, 4, 5]))


def test_describe_points_and_seeded_intervals():
    x = list(np.random.default_rng(7).gamma(4.0, 0.06, 30))
    a = stats.describe(x, seed=3)
    b = stats.describe(x, seed=3)
    c = stats.describe(x, seed=4)
    assert a == b  # one seed, one interval
    assert a["mean_ci95"] != c["mean_ci95"]  # the bootstrap's seed is used...
    assert a["median_ci95"] == c["median_ci95"] and a["p95_ci95"] == c["p95_ci95"]  # ...order statistics need none
    assert a["median"] == pytest.approx(np.median(x)) and a["mean"] == pytest.approx(np.mean(x))
    assert a["p95"] == pytest.approx(np.percentile(x, 95))
    for k in ("median", "mean", "iqm"):
        lo, hi = a[f"{k}_ci95"]
        assert lo <= a[k] <= hi
    lo, hi = a["p95_ci95"]  # 30 values cannot bound a p95 from above
    assert lo <= a["p95"] and hi is None
    assert set(a["median_ci95"]) <= set(x)  # two of the observations
    assert a["ci95"] == a["median_ci95"] and a["n"] == 30


def test_describe_degenerate_inputs():
    assert stats.describe([])["median"] is None
    one = stats.describe([0.3])
    assert one["median"] == 0.3 and one["median_ci95"] is None and one["mean_ci95"] is None
    same = stats.describe([0.2] * 5)
    assert same["p95_ci95"] == [0.2, None] and same["median_ci95"] is None
    assert stats.describe([0.2] * 25)["mean_ci95"] == pytest.approx([0.2, 0.2])
    assert stats.describe([0.1, None, float("nan"), 0.3])["n"] == 2


@pytest.mark.parametrize("n,p", [(6, 0.5), (8, 0.5), (20, 0.5), (100, 0.95), (200, 0.95)])
def test_quantile_intervals_hold_their_coverage_on_small_samples(n, p):
    """Review finding: bootstrap intervals of a p95 covered 18 % at n = 4 and 62 % at 20 (the
    median's 88 % at 4). The order-statistic intervals cover >= 95 % at every n where they
    exist (binomial sd of the hit rate over 600 samples ~0.9 %)."""
    rng = np.random.default_rng(n)
    truth = sps.gamma(4.0, scale=0.06).ppf(p)
    trials = 600
    hits = 0
    for _ in range(trials):
        lo, hi = stats.quantile_interval(rng.gamma(4.0, 0.06, n), p)
        hits += lo <= truth <= hi
    assert hits / trials >= 0.93


def test_a_quantile_interval_lacks_the_ends_the_sample_cannot_give():
    assert stats.quantile_interval(np.arange(5.0), 0.5) is None  # 1 - 2 x 0.5^5 < 95 %
    assert stats.quantile_interval(np.arange(6.0), 0.5) == [0.0, 5.0]
    lo, hi = stats.quantile_interval(np.arange(71.0), 0.95)
    assert lo is not None and hi is None
    lo, hi = stats.quantile_interval(np.arange(72.0), 0.95)
    assert hi == 71.0  # the maximum, first usable at n = 72 (0.95^72 < 2.5 %)
    # the ranks are scipy's own, for any sample
    x = np.random.default_rng(1).normal(size=200)
    ci = sps.quantile_test(x, p=0.95).confidence_interval(0.95)
    assert stats.quantile_interval(x, 0.95) == [ci.low, ci.high]


def test_bootstrap_coverage_is_near_nominal():
    # 200 synthetic samples of n = 50 from a lognormal: the median's 95 % CI must cover the
    # true median in about 95 % of them (BCa; binomial sd ~1.5 %).
    rng = np.random.default_rng(0)
    true_median = math.exp(0.0)
    hits = 0
    trials = 200
    for i in range(trials):
        x = rng.lognormal(0.0, 0.5, 50)
        lo, hi = stats.describe(x, seed=i, n_resamples=1000)["median_ci95"]
        hits += lo <= true_median <= hi
    assert 0.89 <= hits / trials <= 0.99


def test_holm_hand_worked():
    # p = (0.01, 0.04, 0.03) -> sorted 0.01*3 = 0.03, 0.03*2 = 0.06, max(0.06, 0.04*1) = 0.06
    assert stats.holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert stats.holm([0.5, 0.9]) == pytest.approx([1.0, 1.0])


def test_holm_leaves_nan_out_of_the_family():
    adj = stats.holm([0.01, math.nan, 0.03])
    assert adj[0] == pytest.approx(0.02) and math.isnan(adj[1]) and adj[2] == pytest.approx(0.03)
    assert stats.holm([0.01, 0.03]) == pytest.approx([0.02, 0.03])


def test_paired_wilcoxon_matches_scipy_and_ranks_failures_worst():
    a = [0.2, 0.25, 0.3, 0.22, 0.5, 0.21]
    b = [0.3, 0.35, 0.31, 0.4, 0.6, 0.2]
    stat, p, n = stats.paired_wilcoxon(a, b)
    ref = sps.wilcoxon(a, b)
    assert (stat, p, n) == pytest.approx((ref.statistic, ref.pvalue, 6))
    # a failure (inf) is worse than any landing; both failing carries no information
    _, p_fail, n_fail = stats.paired_wilcoxon([math.inf, 0.2, math.inf], [0.3, 0.3, math.inf])
    assert n_fail == 2
    assert stats.paired_wilcoxon([1, 2], [1, 2]) == (0.0, 1.0, 0)


def test_probability_of_improvement_hand_worked():
    # task 1: A = [1, 2], B = [3]: both better -> 1. Task 2: A = [2], B = [1, 2]: 0 + 0.5 -> 0.25
    out = stats.probability_of_improvement([[1, 2], [2]], [[3], [1, 2]], seed=0, n_resamples=200)
    assert out["poi"] == pytest.approx((1.0 + 0.25) / 2)
    lo, hi = out["ci95"]
    assert 0 <= lo <= out["poi"] <= hi <= 1
    same = stats.probability_of_improvement([[1, 2, 3]], [[1, 2, 3]], seed=1, n_resamples=100)
    assert same["poi"] == pytest.approx(0.5)


def test_performance_profile_and_pareto():
    assert stats.performance_profile([0.1, 0.2, None, 0.4], [0.0, 0.15, 0.4, 1.0]) == [0, 0.25, 0.75, 0.75]
    front = stats.pareto_front({"soft-slow": (0.1, 9.0), "hard-fast": (0.5, 4.0),
                                "dominated": (0.6, 9.5), "failed": (math.nan, math.nan)})
    assert sorted(front) == ["hard-fast", "soft-slow"]


def test_poi_two_failures_tie():
    out = stats.probability_of_improvement([[math.inf]], [[math.inf]], seed=0, n_resamples=10)
    assert out["poi"] == 0.5
    assert stats.probability_of_improvement([[0.3]], [[math.inf]], seed=0, n_resamples=10)["poi"] == 1.0


def test_small_samples_get_no_bootstrap_interval():
    """Below BCA_MIN_N a bootstrap interval of the mean or IQM covers well under 95 %."""
    d = stats.describe([0.36, 0.41, 0.355, 0.424, 0.5, 0.31, 0.39], seed=0)
    assert d["mean_ci95"] is None and d["iqm_ci95"] is None
    lo, hi = d["median_ci95"]
    assert 0.31 <= lo <= d["median"] <= hi <= 0.5


@pytest.mark.parametrize("n", [2, 3, 4, 7, 20, 101])
def test_one_sort_statistics_equal_numpy_and_scipy(n):
    rng = np.random.default_rng(n)
    x = rng.gamma(2.0, 0.1, (5, n))
    got = stats._bootstrapped_statistics(x, axis=-1)
    want = np.stack([x.mean(axis=-1), sps.trim_mean(x, 0.25, axis=-1)])
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=0)


def test_poi_from_ranks_equals_the_pairwise_definition():
    rng = np.random.default_rng(3)
    x = np.round(rng.gamma(2, 0.1, 40), 2)  # rounded: ties on purpose
    y = np.round(rng.gamma(2, 0.12, 30), 2)
    pairwise = np.mean((x[:, None] < y[None, :]) + 0.5 * (x[:, None] == y[None, :]))
    assert stats._poi(x, y) == pytest.approx(pairwise, abs=1e-12)


def test_the_privileged_bound_is_corrected_apart_from_the_real_controllers():
    """The oracle is not one of the compared controllers, so it is not in their family. (With
    the smallest p it would not change their adjusted values, Holm being step-down; with a
    larger one it would: here 0.03 and 0.06 in one family, 0.02 and 0.04 apart.)"""
    p = {"pid": 0.01, "oracle-mpc": 0.03, "lqr": 0.04}
    adj = stats.holm_apart(p, {"oracle-mpc"})
    assert list(adj) == list(p)
    assert [adj["pid"], adj["lqr"]] == pytest.approx([0.02, 0.04])
    assert stats.holm(list(p.values())) == pytest.approx([0.03, 0.06, 0.06])
    assert adj["oracle-mpc"] == pytest.approx(0.03)
    assert stats.holm_apart(p, set()) == dict(zip(p, stats.holm(list(p.values()))))


@pytest.mark.parametrize("n", range(1, 60))
def test_wilson_contains_the_rate_exactly_at_the_edges(n):
    """The formula gave 0.9999999999999999 for 10/10 and 5.6e-17 for 0/3, and the report's
    success-vs-sea-state figure refused the negative error bar (the report build failed)."""
    assert stats.wilson_interval(n, n)[1] == 1.0 and stats.wilson_interval(0, n)[0] == 0.0
    for k in range(n + 1):
        lo, hi = stats.wilson_interval(k, n)
        assert lo <= k / n <= hi


def test_ties_at_the_top_do_not_switch_the_mean_to_a_percentile_interval():
    """Review finding: the bootstrap also computed the quantiles (whose intervals are order
    statistics); a BCa end of those that was NaN on ties sent the mean to the percentile
    fallback. Only the mean and the IQM are resampled now."""
    a = np.round(np.random.default_rng(0).gamma(2.0, 0.1, 40), 2)
    a[:15] = a.max()
    got = stats.describe(a, seed=1)["mean_ci95"]
    alone = sps.bootstrap((a,), lambda x, axis=-1: stats._bootstrapped_statistics(x, axis)[0],
                          n_resamples=2000, method="BCa", vectorized=True, batch=200,
                          rng=np.random.default_rng(1))
    assert got == pytest.approx([alone.confidence_interval.low, alone.confidence_interval.high])
