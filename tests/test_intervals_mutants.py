"""repro.analysis.intervals at its edges (issue 35 item 2: the mutants test_intervals.py left
alive): the rank at a level exactly equal to a coverage, one value, a level of 0 (the median
alone), the interval's bounds as members, its text, the empty interval, a NaN paired with a
zero, and judge's guards. Every number is worked by hand from the binomial formula in the
module docstring, 1 - 2 P(B <= k - 1) with B ~ Binomial(n, 1/2); dyadic fractions, so exact
in floating point."""

from __future__ import annotations

import math

import numpy as np
import pytest

from repro.analysis.intervals import (
    NO_INTERVAL,
    TIE,
    Interval,
    judge,
    median_interval,
    order_statistic_rank,
    paired_ratios,
)


def test_one_value_is_its_own_interval_of_coverage_zero():
    """n = 1: x(1)..x(1) contains a continuous median with probability 1 - 2 P(B <= 0) =
    1 - 2/2 = 0; zero values are an error."""
    assert order_statistic_rank(1) == (1, 0.0)
    iv = median_interval([7.0])
    assert (iv.median, iv.lo, iv.hi, iv.n, iv.coverage) == (7.0, 7.0, 7.0, 1, 0.0)
    with pytest.raises(ValueError, match="at least one value"):
        order_statistic_rank(0)


def test_a_level_exactly_at_a_coverage_is_reached():
    """n = 10, k = 2 covers 1 - 2 (1 + 10)/1024 = 1002/1024 exactly; asked for exactly that
    level the rank is 2 ("at least the level"), asked for a hair more it is 1 (min..max, which
    covers 1 - 2/1024)."""
    level = 1.0 - 22.0 / 1024.0
    assert order_statistic_rank(10, level) == (2, level)
    assert order_statistic_rank(10, level + 2 ** -40) == (1, 1.0 - 2.0 / 1024.0)


def test_at_level_zero_the_interval_closes_on_the_median():
    """A level of 0 takes the largest k there is: (n + 1) // 2. n = 5: k = 3, the middle
    value alone, 1 - 2 (1 + 5 + 10)/32 = 0; n = 4: k = 2, x(2)..x(3), 1 - 2 (1 + 4)/16 =
    6/16; n = 7: k = 4, 1 - 2 (1 + 7 + 21 + 35)/128 = 0."""
    assert order_statistic_rank(5, 0.0) == (3, 0.0)
    assert order_statistic_rank(4, 0.0) == (2, 6 / 16)
    assert order_statistic_rank(7, 0.0) == (4, 0.0)
    iv = median_interval([4.0, 1.0, 3.0, 2.0], 0.0)
    assert (iv.lo, iv.median, iv.hi, iv.coverage) == (2.0, 2.5, 3.0, 6 / 16)


def test_the_level_asked_for_reaches_median_interval():
    """n = 10 values 1..10: at 90 % k = 2 (x(2) = 2 .. x(9) = 9, 1002/1024); at 50 % k = 4
    (1 - 2 (1 + 10 + 45 + 120)/1024 = 672/1024 >= 0.5, while k = 5 gives 1 - 2 * 386/1024 =
    252/1024 < 0.5): x(4) = 4 .. x(7) = 7."""
    values = [10.0, 1.0, 9.0, 2.0, 8.0, 3.0, 7.0, 4.0, 6.0, 5.0]
    iv = median_interval(values)
    assert (iv.lo, iv.hi, iv.coverage) == (2.0, 9.0, 1002 / 1024)
    iv = median_interval(values, 0.5)
    assert (iv.lo, iv.median, iv.hi, iv.n, iv.coverage) == (4.0, 5.5, 7.0, 10, 672 / 1024)


def test_an_intervals_bounds_belong_to_it_and_its_text_has_two_decimals():
    iv = Interval(0.42, 0.38, 0.47, 5, 0.94)
    assert iv.contains(0.38) and iv.contains(0.47) and iv.contains(0.42)
    assert not iv.contains(0.38 - 1e-12) and not iv.contains(0.47 + 1e-12)
    assert iv.text() == "0.42 [0.38, 0.47]"
    assert iv.text(3) == "0.420 [0.380, 0.470]"


def test_the_empty_interval_is_nan_with_no_values_and_no_coverage():
    iv = median_interval([math.nan, math.nan])
    assert iv == NO_INTERVAL or (iv.n, iv.coverage) == (0, 0.0)
    assert (iv.n, iv.coverage) == (0, 0.0)
    assert math.isnan(iv.median) and math.isnan(iv.lo) and math.isnan(iv.hi)
    assert (NO_INTERVAL.n, NO_INTERVAL.coverage) == (0, 0.0)
    assert all(math.isnan(x) for x in (NO_INTERVAL.median, NO_INTERVAL.lo, NO_INTERVAL.hi))


def test_a_missing_value_paired_with_a_zero_is_missing():
    """The docstring's rule: NaN where either is NaN, also where the other is 0 (a NaN
    vibration over a reference clipped to 0 is unknown, not infinitely worse); 0 / 0 = 1,
    a / 0 = inf for a > 0."""
    r = paired_ratios([math.nan, 1.0, 0.0, 3.0, math.nan], [0.0, 0.0, 0.0, math.nan, 2.0])
    assert math.isnan(r[0]) and r[1] == math.inf and r[2] == 1.0
    assert math.isnan(r[3]) and math.isnan(r[4])
    np.testing.assert_array_equal(paired_ratios([3.0, 1.0], [4.0, 8.0]), [0.75, 0.125])


@pytest.mark.parametrize("op", ["<=", "<", ">=", ">"])
def test_judge_is_a_tie_on_no_values_or_a_nan_bound_whatever_the_others(op):
    """Finite bounds with n = 0, or one NaN bound with n = 5: a tie, whichever side of the
    threshold the other bound lies."""
    for lo, hi in ((0.1, 0.2), (5.0, 6.0)):
        assert judge(Interval(0.15, lo, hi, 0, 0.9), op, 1.0) == TIE
    for lo, hi in ((math.nan, 0.2), (0.1, math.nan), (math.nan, 6.0), (5.0, math.nan)):
        assert judge(Interval(0.15, lo, hi, 5, 0.9), op, 1.0) == TIE


def test_an_interval_reaching_up_to_a_greater_or_equal_threshold_is_a_tie():
    """">= 0.8" over [0.7, 0.8]: 0.8 itself satisfies it, 0.7 does not: a tie, not a fail."""
    assert judge(Interval(0.75, 0.7, 0.8, 5, 0.94), ">=", 0.8) == TIE


def test_the_errors_say_what_is_wrong():
    with pytest.raises(ValueError) as e:
        order_statistic_rank(0)
    assert str(e.value) == "an interval needs at least one value"
    with pytest.raises(ValueError) as e:
        judge(Interval(1.0, 0.5, 1.5, 5, 0.9), "==", 1.0)
    assert str(e.value) == "unknown comparison '=='"


def test_none_counts_as_missing_as_nan_does():
    """Values are read as floats, so None (a missing reading in a list) is NaN: left out of
    the median, and NaN in a paired ratio on either side."""
    iv = median_interval([3.0, None, 1.0, 2.0])
    assert (iv.n, iv.median, iv.lo, iv.hi) == (3, 2.0, 1.0, 3.0)
    r = paired_ratios([1.0, None, 3.0], [2.0, 4.0, None])
    assert r[0] == 0.5 and math.isnan(r[1]) and math.isnan(r[2])


def test_paired_ratios_over_zeros_raise_no_warning():
    """1 / 0 and 0 / 0 are given their meanings (inf and 1) on purpose: no numpy warning."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = paired_ratios([1.0, 0.0, 2.0], [0.0, 0.0, 4.0])
    np.testing.assert_array_equal(r, [math.inf, 1.0, 0.5])
