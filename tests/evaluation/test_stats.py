"""semx.evaluation.stats against scipy, textbook values and simulated data with a known effect."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats as sps

from semx.evaluation import stats


def test_t_quantiles_are_the_textbook_values():
    assert stats.t_quantile(1) == pytest.approx(12.706, abs=5e-4)
    assert stats.t_quantile(2) == pytest.approx(4.303, abs=5e-4)
    assert stats.t_quantile(9) == pytest.approx(2.262, abs=5e-4)
    assert stats.t_quantile(31) == pytest.approx(2.040, abs=5e-4)  # not the normal 1.96
    assert math.isnan(stats.t_quantile(0))


def test_estimate_is_scipys_t_interval_and_says_what_it_is_over():
    x = [2.1, 3.4, 1.9, 5.0, 4.2]
    e = stats.estimate(x, "training seeds")
    lo, hi = sps.t.interval(0.95, len(x) - 1, loc=np.mean(x), scale=sps.sem(x))
    assert (e.low, e.high) == (pytest.approx(lo), pytest.approx(hi))
    assert e.n == 5 and e.label == "over 5 training seeds"
    assert stats.estimate([3.0], "training seeds").label == "over 1 training seed"
    assert math.isnan(stats.estimate([3.0]).ci95) and math.isnan(stats.estimate([]).mean)
    assert stats.estimate([10.0, 10.0]).ci95 == 0.0  # no spread: a zero-width interval, not NaN
    assert stats.format_estimate(stats.estimate([1.0, 2.0, 3.0]), 2) == "2.00 ± 2.48"
    assert stats.format_estimate(stats.Estimate(12885.2, 4400.4, 3), 1, compact=True) == "12885 ± 4400"
    assert stats.format_estimate(stats.Estimate(1.5, math.nan, 1), 1, sign=True) == "+1.5"


def test_a_baseline_evaluated_once_pairs_with_every_seeds_episode():
    a = {(s, room, 0): 10.0 * s + i for s in (0, 1, 2) for i, room in enumerate("ab")}
    b = {(None, "a", 0): 1.0, (None, "b", 0): 2.0, (None, "c", 0): 99.0}  # room c: the phase has no episode there
    matched = stats.pair(a, b)
    assert len(matched) == 6 and matched[(2, "b", 0)] == (21.0, 2.0)
    assert stats.pair(b, a)[(1, "a", 0)] == (1.0, 10.0)  # either side may be the one evaluated once
    d = stats.paired_difference(a, b)
    assert d.per_seed == {0: -1.0, 1: 9.0, 2: 19.0}
    assert d.seeds == 3 and d.pairs == 6
    assert d.mean == pytest.approx(9.0)
    assert d.over_seeds == stats.estimate([-1.0, 9.0, 19.0], "training seeds")
    # over episodes: each start pose's difference averaged over the seeds, then a t interval over poses
    assert d.over_episodes == stats.estimate([9.0, 9.0], "episodes")
    assert d.over_episodes.label == "over 2 episodes"
    assert d.bootstrap.low <= d.mean <= d.bootstrap.high


def test_seeds_pair_with_the_same_seed_and_one_seed_is_scipys_paired_t():
    rng = np.random.default_rng(3)
    x, y = rng.normal(1.0, 1.0, 40), rng.normal(0.5, 1.0, 40)
    a = {(7, f"room-{i}", 0): v for i, v in enumerate(x)}
    b = {(7, f"room-{i}", 0): v for i, v in enumerate(y)}
    b[(8, "room-0", 0)] = 100.0  # another seed's record never pairs
    d = stats.paired_difference(a, b)
    assert d.pairs == 40 and d.seeds == 1 and math.isnan(d.over_seeds.ci95)
    ci = sps.ttest_rel(x, y).confidence_interval(0.95)
    assert (d.over_episodes.low, d.over_episodes.high) == (pytest.approx(ci.low), pytest.approx(ci.high))
    assert stats.seed_difference({0: 3.0, 1: 5.0}, {None: 1.0}) == stats.estimate([2.0, 4.0], "training seeds")
    assert stats.seed_difference({0: 3.0, 1: 5.0, 2: 1.0}, {0: 1.0, 1: 1.0}).n == 2


def test_bootstrap_over_one_sample_agrees_with_scipy_and_is_reproducible():
    x = np.random.default_rng(0).normal(5.0, 2.0, 200)
    ours = stats.stratified_bootstrap([x], resamples=4000)
    again = stats.stratified_bootstrap([x], resamples=4000)
    assert ours == again  # a fixed seed
    theirs = sps.bootstrap((x,), np.mean, n_resamples=4000, method="percentile",
                           random_state=np.random.default_rng(1)).confidence_interval
    assert ours.low == pytest.approx(theirs.low, abs=0.05) and ours.high == pytest.approx(theirs.high, abs=0.05)
    assert ours.over == "episodes" and ours.n == 200


def test_the_stratified_bootstrap_resamples_seeds_then_episodes():
    rng = np.random.default_rng(1)
    # the seeds differ a lot, the episodes within a seed little: the seeds make the interval
    groups = {s: rng.normal(10.0 * s, 0.1, 30) for s in range(5)}
    iv = stats.stratified_bootstrap(groups, resamples=3000)
    assert iv.value == pytest.approx(np.mean([g.mean() for g in groups.values()]))
    assert iv.label == "over 5 training seeds" and "seeds and episodes" in iv.method
    # about the spread of the mean of 5 values 0, 10, ..., 40 drawn with replacement (sd 14.1 / sqrt 5)
    assert 18.0 < iv.high - iv.low < 30.0
    # unequal groups take the general path; a function statistic gives the same answer as the named one
    uneven = {0: [1.0, 2.0, 3.0], 1: [4.0, 5.0], 2: [9.0, 8.0, 7.0, 6.0]}
    named = stats.stratified_bootstrap(uneven, "mean", resamples=500)
    fn = stats.stratified_bootstrap(uneven, lambda gs: float(np.mean([g.mean() for g in gs])), resamples=500)
    assert named == fn


def test_interquartile_mean_and_its_interval():
    assert stats.iqm([1, 2, 3, 4, 5, 6, 7, 8]) == pytest.approx(4.5)  # the middle four
    assert stats.iqm([0, 1, 2, 3, 100]) == pytest.approx(sps.trim_mean([0, 1, 2, 3, 100], 0.25))
    x = np.random.default_rng(2).normal(0.0, 1.0, 100)
    iv = stats.iqm_interval(x, resamples=1000)
    assert iv.low < iv.value < iv.high and iv.value == pytest.approx(sps.trim_mean(x, 0.25))
    grouped = stats.iqm_interval({0: x[:50], 1: x[50:]}, resamples=500)
    assert grouped.value == pytest.approx(sps.trim_mean(x, 0.25)) and grouped.n == 2


def test_probability_of_improvement_is_the_mann_whitney_statistic_over_nm():
    assert stats.probability_of_improvement({"t": [1.0, 2.0, 3.0]}, {"t": [2.0]}) == pytest.approx(0.5)  # tie 1/2
    rng = np.random.default_rng(4)
    x = {t: rng.integers(0, 5, 6).astype(float) for t in range(4)}  # ties on purpose
    y = {t: rng.integers(0, 5, 3).astype(float) for t in range(4)}
    expected = np.mean([sps.mannwhitneyu(x[t], y[t]).statistic / (6 * 3) for t in range(4)])
    assert stats.probability_of_improvement(x, y) == pytest.approx(expected)
    assert stats.probability_of_improvement(x, y) + stats.probability_of_improvement(y, x) == pytest.approx(1.0)
    iv = stats.probability_of_improvement_interval(x, y, resamples=1000)
    assert iv.value == pytest.approx(expected) and 0.0 <= iv.low <= iv.value <= iv.high <= 1.0
    assert iv.label == "over 4 tasks"
    assert math.isnan(stats.probability_of_improvement({"a": [1.0]}, {"b": [0.0]}))
    # one run a side (one training seed): the point stands, and there is no interval to resample
    one = stats.probability_of_improvement_interval({t: x[t][:1] for t in x}, {t: y[t][:1] for t in y})
    assert one.value == pytest.approx(stats.probability_of_improvement({t: x[t][:1] for t in x},
                                                                       {t: y[t][:1] for t in y}))
    assert math.isnan(one.low) and math.isnan(one.high)
    assert stats.format_interval(one) == f"{one.value:.2f}"


def test_power_of_the_paired_t_test_matches_textbook_sample_sizes():
    # Cohen's d = effect / sd; two-sided alpha 0.05, 80 % power (G*Power, paired t-test)
    assert stats.seeds_needed(0.5, 1.0) == 34
    assert stats.seeds_needed(0.8, 1.0) == 15
    assert stats.seeds_needed(1.0, 1.0) == 10
    assert stats.seeds_needed(5.0, 10.0) == 34  # only the ratio matters
    assert stats.paired_t_power(1.0, 1.0, 10) == pytest.approx(0.8031, abs=1e-4)
    assert stats.paired_t_power(1.0, 1.0, 9) < 0.8
    assert stats.seeds_needed(1.0, math.nan) is None and stats.seeds_needed(0.0, 1.0) is None


def test_simulated_experiments_at_the_planned_seeds_reject_about_80_percent_of_the_time():
    effect, sd = 5.0, 6.0  # five coverage points, seeds that vary by 6
    n = stats.seeds_needed(effect, sd)
    assert n == 14
    rng = np.random.default_rng(5)
    diffs = rng.normal(effect, sd, size=(4000, n))
    rejected = sps.ttest_1samp(diffs, 0.0, axis=1).pvalue < 0.05
    assert rejected.mean() == pytest.approx(stats.paired_t_power(effect, sd, n), abs=0.025)
    assert rejected.mean() == pytest.approx(0.8, abs=0.03)


def test_power_line_reads_the_spread_of_the_per_seed_differences():
    line = stats.power_line([4.0, 10.0, 7.0], 5.0)
    assert line.sd == pytest.approx(3.0) and line.seeds == 3
    assert line.needed == stats.seeds_needed(5.0, 3.0)
    assert line.power_now == pytest.approx(stats.paired_t_power(5.0, 3.0, 3))
    one = stats.power_line([4.0], 5.0)
    assert one.needed is None and math.isnan(one.sd)


def test_power_stays_a_number_where_scipy_s_far_tail_underflows():
    # noncentrality ≈ 10 with 2 degrees of freedom: scipy's nct.cdf of the far tail is NaN there
    p = stats.paired_t_power(1.38, 0.24, 3)
    assert 0.99 < p <= 1.0
