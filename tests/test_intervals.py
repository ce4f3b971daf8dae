"""Medians with order-statistic intervals and the three-way verdict (repro.analysis.intervals):
worked examples with their numbers, the binomial coverage against a simulation, ties and
exact thresholds on purpose."""

from __future__ import annotations

import math

import numpy as np
import pytest

from repro.analysis.intervals import (
    FAILS,
    HOLDS,
    TIE,
    Interval,
    judge,
    median_interval,
    order_statistic_rank,
    paired_ratios,
)


def test_the_rank_is_the_largest_whose_binomial_coverage_reaches_the_level():
    # worked by hand: n = 5: k = 1 covers 1 - 2/32; n = 10: k = 2 covers 1 - 2 * 11/1024,
    # k = 3 would cover 1 - 2 * 56/1024 = 0.89 < 0.9
    assert order_statistic_rank(5) == (1, pytest.approx(1 - 2 / 32))
    assert order_statistic_rank(10) == (2, pytest.approx(1 - 22 / 1024))
    assert order_statistic_rank(13) == (4, pytest.approx(1 - 2 * (1 + 13 + 78 + 286) / 8192))
    # too few values for 90 %: min..max with its own, lower coverage
    assert order_statistic_rank(4) == (1, pytest.approx(0.875))
    # a lower level never gives a wider interval
    for n in range(1, 40):
        assert order_statistic_rank(n, 0.5)[0] >= order_statistic_rank(n, 0.9)[0]
        k, cover = order_statistic_rank(n)
        assert cover >= 0.9 or k == 1


def test_the_interval_covers_the_true_median_as_often_as_it_says():
    rng = np.random.default_rng(3)
    for n in (5, 10, 13):
        hits = 0
        trials = 4000
        for _ in range(trials):
            iv = median_interval(rng.lognormal(0.0, 0.5, n))   # true median 1
            hits += iv.contains(1.0)
        k, cover = order_statistic_rank(n)
        assert hits / trials == pytest.approx(cover, abs=0.02)


def test_a_median_interval_of_known_values():
    iv = median_interval([5.0, 1.0, 4.0, 2.0, 3.0, 9.0, 8.0, 7.0, 6.0, 10.0])
    assert (iv.median, iv.lo, iv.hi, iv.n) == (5.5, 2.0, 9.0, 10)
    # NaN is missing; inf (an unstable realisation) sorts to the end
    iv = median_interval([1.0, math.nan, 2.0, 3.0, 4.0, math.inf])
    assert iv.n == 5 and iv.median == 3.0 and iv.hi == math.inf
    assert median_interval([math.nan]).n == 0


def test_paired_ratios_are_realisation_by_realisation():
    np.testing.assert_array_equal(paired_ratios([1.0, 4.0, 0.0], [2.0, 2.0, 0.0]),
                                  [0.5, 2.0, 1.0])
    assert paired_ratios([1.0], [0.0])[0] == math.inf
    with pytest.raises(ValueError, match="same realisations"):
        paired_ratios([1.0, 2.0], [1.0])


@pytest.mark.parametrize("op, lo, hi, threshold, verdict", [
    ("<=", 0.3, 0.45, 0.5, HOLDS), ("<=", 0.3, 0.5, 0.5, HOLDS),   # on the line: <= holds
    ("<=", 0.4, 0.6, 0.5, TIE), ("<=", 0.51, 0.7, 0.5, FAILS),
    ("<=", 0.5, 0.7, 0.5, TIE),                                    # touches the line
    ("<", 0.3, 0.5, 0.5, TIE), ("<", 0.3, 0.49, 0.5, HOLDS), ("<", 0.5, 0.6, 0.5, FAILS),
    (">=", 0.8, 0.9, 0.8, HOLDS), (">=", 0.7, 0.79, 0.8, FAILS), (">=", 0.7, 0.9, 0.8, TIE),
    (">", 0.8, 0.9, 0.8, TIE), (">", 0.81, 0.9, 0.8, HOLDS), (">", 0.7, 0.8, 0.8, FAILS),
])
def test_judge_holds_fails_or_ties_at_exact_thresholds(op, lo, hi, threshold, verdict):
    assert judge(Interval((lo + hi) / 2, lo, hi, 5, 0.94), op, threshold) == verdict


def test_an_empty_interval_is_a_tie_and_an_unknown_comparison_an_error():
    assert judge(median_interval([]), "<=", 1.0) == TIE
    with pytest.raises(ValueError):
        judge(Interval(1.0, 0.5, 1.5, 5, 0.9), "==", 1.0)
