"""Medians with distribution-free intervals, and the three-way verdict they give (issue 32).

A reading over R realisations (R runs that differ only in their sensor-noise and network seeds)
is the median of the R values. Its interval is the order-statistic confidence interval of the
median (e.g. Hollander & Wolfe, *Nonparametric Statistical Methods*, sec. 3.6): with the values
sorted, x(k) <= median <= x(R + 1 - k) holds with probability

    1 - 2 P(B <= k - 1),   B ~ Binomial(R, 1/2),

whatever the distribution of the values. :func:`median_interval` takes the largest k whose
coverage is at least the level asked for (so the stated level is a lower bound: an interval of
R = 10 values at 90 % is x(2)..x(9), 97.9 %). Why not a bootstrap: at R = 5-20 a percentile
bootstrap's coverage falls below its nominal level, and a verdict here must not claim more than
the data hold. Paired comparisons (:func:`paired_ratios`) take the interval of the median of the
per-realisation ratios, which is the sign test's interval.

:func:`judge` turns an interval and a claim's threshold into "holds" (the whole interval
satisfies it), "fails" (the whole interval violates it) or "tie" (the interval allows either).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

#: The confidence of every interval the contest states (issue 32: "with a 90 % interval").
LEVEL = 0.9
#: The verdicts of :func:`judge`.
HOLDS, FAILS, TIE = "holds", "fails", "tie"


def order_statistic_rank(n: int, level: float = LEVEL) -> tuple[int, float]:
    """(k, coverage): the largest k with P(x(k) <= median <= x(n + 1 - k)) >= ``level`` for n
    values, and that coverage; k = 1 (min..max) with its lower coverage when n is too small
    for ``level`` (n < 5 at 90 %)."""
    if n < 1:
        raise ValueError("an interval needs at least one value")
    best = (1, 1.0 - 2.0 * 0.5 ** n)
    cdf = 0.0   # P(B <= k - 1)
    for k in range(1, (n + 1) // 2 + 1):
        cdf += math.comb(n, k - 1) * 0.5 ** n
        cover = 1.0 - 2.0 * cdf
        if cover < level:
            break
        best = (k, cover)
    return best


@dataclass(frozen=True)
class Interval:
    """A median over ``n`` values and its order-statistic interval ``lo`` .. ``hi`` of
    ``coverage`` (the probability that it contains the true median)."""

    median: float
    lo: float
    hi: float
    n: int
    coverage: float

    def contains(self, x: float) -> bool:
        return self.lo <= x <= self.hi

    def text(self, digits: int = 2) -> str:
        """``0.42 [0.38, 0.47]``."""
        return f"{self.median:.{digits}f} [{self.lo:.{digits}f}, {self.hi:.{digits}f}]"


NO_INTERVAL = Interval(math.nan, math.nan, math.nan, 0, 0.0)


def median_interval(values: Sequence[float] | np.ndarray, level: float = LEVEL) -> Interval:
    """The median of ``values`` and its order-statistic interval at ``level`` (module
    docstring); NaN values count as missing (an empty set gives :data:`NO_INTERVAL`). An
    infinite value (e.g. an unstable run where a smaller statistic is better) is kept: it
    sorts to its end."""
    x = np.sort(np.asarray(values, dtype=float))
    x = x[~np.isnan(x)]
    if not len(x):
        return NO_INTERVAL
    k, cover = order_statistic_rank(len(x), level)
    return Interval(float(np.median(x)), float(x[k - 1]), float(x[len(x) - k]), len(x), cover)


def paired_ratios(a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray
                  ) -> np.ndarray:
    """a_i / b_i realisation by realisation (the two must be read on the same realisations, in
    the same order); NaN where either is NaN, inf where b_i = 0 < a_i."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape:
        raise ValueError(f"paired values need the same realisations: {a.shape} != {b.shape}")
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where((b == 0) & ~np.isnan(a), np.where(a == 0, 1.0, np.inf), a / b)


def judge(interval: Interval, op: str, threshold: float) -> str:
    """:data:`HOLDS` if every value of ``interval`` satisfies ``<value> <op> <threshold>``,
    :data:`FAILS` if none does, :data:`TIE` otherwise (and for an empty interval)."""
    lo, hi = interval.lo, interval.hi
    if interval.n == 0 or math.isnan(lo) or math.isnan(hi):
        return TIE
    if op == "<=":
        return HOLDS if hi <= threshold else FAILS if lo > threshold else TIE
    if op == "<":
        return HOLDS if hi < threshold else FAILS if lo >= threshold else TIE
    if op == ">=":
        return HOLDS if lo >= threshold else FAILS if hi < threshold else TIE
    if op == ">":
        return HOLDS if lo > threshold else FAILS if hi <= threshold else TIE
    raise ValueError(f"unknown comparison {op!r}")
