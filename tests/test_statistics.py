"""``quadsim.experiment.statistics``: the numbers behind the report's verdicts, on cases with known answers."""

import math

import numpy as np
import pytest
from scipy import stats

from quadsim.experiment.statistics import (CONTRADICTED, HOLDS, NOT_RESOLVED, Ratio, bootstrap_mean, combine, log_ratios,
                                negligible, pooled_log_mean, pooled_ratio, ratio, t_interval, verdict,
                                wilson_interval)


def test_t_interval_of_a_small_sample_matches_the_textbook():
    # 1..5: mean 3, s = sqrt(2.5); t(0.975, 4 dof) = 2.776 in every table.
    mean, lo, hi = t_interval([1.0, 2.0, 3.0, 4.0, 5.0])
    assert mean == 3.0
    half = 2.776 * math.sqrt(2.5) / math.sqrt(5)
    assert lo == pytest.approx(3 - half, abs=1e-3) and hi == pytest.approx(3 + half, abs=1e-3)
    assert (lo, hi) == pytest.approx((1.0368, 4.9632), abs=1e-4)
    # ... and exactly the hand computation with scipy's quantile, at another confidence.
    mean, lo, hi = t_interval([0.2, -0.1, 0.4], confidence=0.9)
    x = np.array([0.2, -0.1, 0.4])
    half = stats.t.ppf(0.95, 2) * x.std(ddof=1) / math.sqrt(3)
    assert (lo, hi) == pytest.approx((x.mean() - half, x.mean() + half), rel=1e-12)


def test_t_interval_needs_two_values():
    mean, lo, hi = t_interval([4.0])
    assert mean == 4.0 and math.isnan(lo) and math.isnan(hi)
    assert all(math.isnan(v) for v in t_interval([]))


@pytest.mark.parametrize("k, n, expected", [
    (8, 10, (0.490, 0.943)),  # the textbook example (Wilson 1927; Agresti & Coull 1998)
    (0, 10, (0.0, 0.278)),
    (10, 10, (0.722, 1.0)),
    (50, 100, (0.404, 0.596)),
])
def test_wilson_interval_matches_textbook_values(k, n, expected):
    lo, hi = wilson_interval(k, n)
    assert (lo, hi) == pytest.approx(expected, abs=5e-4)
    assert 0.0 <= lo <= k / n <= hi <= 1.0


def test_wilson_interval_edge_cases():
    assert all(math.isnan(v) for v in wilson_interval(0, 0))
    with pytest.raises(ValueError, match="0..10"):
        wilson_interval(11, 10)


def test_identical_samples_give_exactly_one_not_resolved_and_negligible():
    b = np.array([0.3, 1.2, 0.7, 2.5, 0.9])
    logs = log_ratios(b.copy(), b)
    r = ratio(logs)
    assert (r.value, r.lo, r.hi, r.n) == (1.0, 1.0, 1.0, 5)
    assert verdict(r) == NOT_RESOLVED and verdict(r, claim_below_one=False) == NOT_RESOLVED
    assert negligible(r)
    pooled = pooled_ratio([logs, logs[:3]])
    assert (pooled.value, pooled.lo, pooled.hi) == (1.0, 1.0, 1.0)
    assert verdict(pooled) == NOT_RESOLVED and negligible(pooled)


def test_a_constant_ratio_gives_a_point_interval_and_a_clear_verdict():
    b = np.array([0.3, 1.2, 0.7, 2.5, 0.9, 4.0])
    r = ratio(log_ratios(2 * b, b))
    assert (r.value, r.lo, r.hi) == pytest.approx((2.0, 2.0, 2.0), rel=1e-12)
    assert verdict(r, claim_below_one=False) == HOLDS  # "A > B" holds
    assert verdict(r) == CONTRADICTED  # "A < B" is contradicted
    assert not negligible(r)
    half = ratio(log_ratios(0.5 * b, b))
    assert half.value == pytest.approx(0.5, rel=1e-12) and verdict(half) == HOLDS


def test_verdict_rules():
    assert verdict(Ratio(0.9, 0.8, 0.99, 10)) == HOLDS
    assert verdict(Ratio(0.9, 0.8, 1.01, 10)) == NOT_RESOLVED  # the interval straddles 1
    assert verdict(Ratio(1.1, 1.01, 1.2, 10)) == CONTRADICTED
    assert verdict(Ratio(0.5, math.nan, math.nan, 1)) == NOT_RESOLVED  # no interval, no verdict
    assert negligible(Ratio(0.996, 0.992, 0.999, 10)) and verdict(Ratio(0.996, 0.992, 0.999, 10)) == HOLDS
    assert not negligible(Ratio(1.0, 0.985, 1.005, 10))
    assert not negligible(Ratio(1.0, math.nan, math.nan, 1))
    assert combine([HOLDS, HOLDS]) == HOLDS
    assert combine([HOLDS, NOT_RESOLVED]) == NOT_RESOLVED
    assert combine([HOLDS, CONTRADICTED, NOT_RESOLVED]) == CONTRADICTED
    assert combine([]) == NOT_RESOLVED


def test_log_ratios_keep_only_finite_positive_pairs():
    a = np.array([2.0, np.nan, 3.0, 0.0, 4.0, np.inf])
    b = np.array([1.0, 1.0, -1.0, 1.0, 2.0, 1.0])
    np.testing.assert_allclose(log_ratios(a, b), np.log([2.0, 2.0]))
    with pytest.raises(ValueError, match="paired"):
        log_ratios(a, b[:3])


def test_pooling_weighs_every_scenario_the_same():
    # Scenario A: 2 seeds at ratio 2; scenario B: 10 seeds at ratio 1. Equal weights give sqrt(2), not the
    # seed-weighted 2^(2/12).
    r = pooled_ratio([np.full(2, math.log(2.0)), np.zeros(10)])
    assert (r.value, r.lo, r.hi, r.n) == pytest.approx((math.sqrt(2.0), math.sqrt(2.0), math.sqrt(2.0), 12))
    # Empty scenarios (no pairs) do not count.
    assert pooled_ratio([np.full(2, math.log(2.0)), np.array([])]).value == pytest.approx(2.0)


def test_pooled_interval_of_one_scenario_is_that_scenarios_interval():
    logs = np.random.default_rng(3).normal(-0.1, 0.2, 8)
    one, pooled = ratio(logs), pooled_ratio([logs])
    assert (pooled.value, pooled.lo, pooled.hi) == pytest.approx((one.value, one.lo, one.hi), rel=1e-12)


def test_pooled_standard_error_and_dof_match_welchs_test():
    # The mean of two group means has half the standard error of their difference and the same
    # Welch-Satterthwaite degrees of freedom, which scipy's Welch t-test reports.
    rng = np.random.default_rng(4)
    a, b = rng.normal(0.1, 0.3, 5), rng.normal(-0.2, 0.05, 12)
    mean, se, df = pooled_log_mean([a, b])
    welch = stats.ttest_ind(a, b, equal_var=False)
    assert mean == pytest.approx((a.mean() + b.mean()) / 2, rel=1e-12)
    assert se == pytest.approx(math.sqrt(a.var(ddof=1) / 5 + b.var(ddof=1) / 12) / 2, rel=1e-12)
    assert df == pytest.approx(welch.df, rel=1e-10)
    assert 2 * se == pytest.approx((a.mean() - b.mean()) / welch.statistic, rel=1e-10)
    r = pooled_ratio([a, b])
    half = stats.t.ppf(0.975, df) * se
    assert (math.log(r.lo), math.log(r.hi)) == pytest.approx((mean - half, mean + half), rel=1e-12)


def test_pooled_ratio_without_a_spread_has_no_interval():
    r = pooled_ratio([np.array([0.1, 0.2, 0.3]), np.array([0.5])])
    assert r.value == pytest.approx(math.exp((0.2 + 0.5) / 2)) and not r.has_interval and r.n == 4
    assert verdict(r) == NOT_RESOLVED
    assert math.isnan(pooled_ratio([]).value)


def test_pooled_interval_covers_the_true_ratio_95_percent_of_the_time():
    # Three scenarios, one with few and scattered seeds: pooling degrees of freedom (sum of n - 1 = 41) would
    # cover about 83% of the time here. 2000 repetitions, fixed seed; the bounds are the 99.9% binomial band
    # around 0.95 (a correct interval fails this test about once in a thousand seeds).
    rng = np.random.default_rng(12345)
    sizes, sigmas, means = (3, 20, 20), (1.0, 0.05, 0.05), (0.3, -0.1, 0.0)
    truth = math.exp(np.mean(means))
    n_reps = 2000
    hits = 0
    for _ in range(n_reps):
        r = pooled_ratio([rng.normal(m, s, n) for m, s, n in zip(means, sigmas, sizes)])
        hits += r.lo < truth < r.hi
    band = 3.29 * math.sqrt(0.95 * 0.05 / n_reps)
    assert 0.95 - band < hits / n_reps < 0.95 + band, hits / n_reps


def test_bootstrap_mean_is_reproducible_and_inside_the_data():
    x = np.random.default_rng(5).lognormal(0.0, 1.0, 30)
    mean, lo, hi = bootstrap_mean(x)
    assert (mean, lo, hi) == bootstrap_mean(x)  # fixed seed
    assert mean == pytest.approx(x.mean())
    assert x.min() <= lo < mean < hi <= x.max()
    assert math.isnan(bootstrap_mean([1.0])[1])
