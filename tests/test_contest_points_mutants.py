"""The contest's points one decision at a time (issue 35 items 1-2,
:mod:`repro.studies.contest.points`): a run's measure, a point's stability and medians over its
realisations, the paired ratios of :func:`aggregate`, the front and the reading at a budget.
Each is a worked example with its numbers here (an oracle) beside a property (ties, exact
thresholds, NaN and unstable points, order invariance). Ratios are dyadic, so a comparison at
a threshold is exact in floating point.

The registry's metrics themselves (residual vibration, dynamic error) are tested in
tests/test_metric_registry.py, where a simulated run's contest measure is the registry's
number; here :func:`measure` is seen alone, with the registry replaced by a stand-in."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pandas as pd
import pytest

from repro.runs.store import StoredRun
from repro.studies.contest import points as pt
from repro.studies.contest.points import Measure, Point, aggregate, pareto, reading

#: A sensor config: 3e-5 m noise and a 10-bit A/D over +-0.512 m, LSB 1.024 / 1024 = 1e-3 m, so
#: the reading's noise floor is sqrt((3e-5)^2 + (1e-3)^2 / 12) m (metrics.reading_noise_rms).
SENSORS = {"params": {"sensors": {"position_noise_std": 3e-5, "adc_bits": 10,
                                  "position_full_scale": 0.512}}}
FLOOR = math.sqrt(3e-5**2 + 1e-3**2 / 12.0)   # m, 2.905e-4


def _m(v: float, e: float, status: str = "ok") -> Measure:
    """A run's measure: vibration ``v`` (m), error ``e`` (rad), noise floor 1e-6 m."""
    return Measure(status, v, e, 1e-6)


def _point(label: str, vib: float | list[float], err: float | list[float], n: int = 5,
           unstable: int = 0) -> Point:
    """A point whose realisations read ``vib`` and ``err`` (ratios to rigid-body control's,
    one number for all or one per realisation); the last ``unstable`` realisations unstable
    (their values NaN, as :func:`measure` gives them)."""
    v = np.broadcast_to(np.asarray(vib, dtype=float), (n,)).copy()
    e = np.broadcast_to(np.asarray(err, dtype=float), (n,)).copy()
    if unstable:
        v[n - unstable:] = e[n - unstable:] = math.nan
    statuses = ("ok",) * (n - unstable) + ("unstable",) * unstable
    return Point("c", "pd", label, {}, tuple(range(n)), statuses, v, e, v, e)


def _run(status: str) -> StoredRun:
    t = np.linspace(0.0, 1.0, 3)
    return StoredRun.from_frame("r", pd.DataFrame({"t": t}), status=status, config=SENSORS)


# ---------------------------------------------------------------------------------------------
# A run's measure


def test_a_run_that_did_not_end_ok_measures_nan_with_its_status_and_floor():
    """An unstable run: status kept, NaN vibration and error, and its config's noise floor
    sqrt((3e-5)^2 + (1e-3)^2 / 12) = 2.905e-4 m (never NaN: the floor is the config's)."""
    m = pt.measure(_run("unstable"))
    assert m.status == "unstable"
    assert math.isnan(m.vibration) and math.isnan(m.error)
    assert m.noise_floor == pytest.approx(FLOOR, rel=1e-12)
    assert FLOOR == pytest.approx(2.905e-4, rel=1e-3)


def test_an_ok_run_is_measured_by_the_registrys_two_metrics(monkeypatch):
    """An ok run: vibration is the registry's residual_vibration, error its dynamic_error
    (stand-ins 0.25 m and 0.5 rad here, so a swap shows), the floor as for any run."""
    asked = []

    def stand_in(name, run):
        asked.append(name)
        return {"residual_vibration": 0.25, "dynamic_error": 0.5}[name]

    monkeypatch.setattr(pt, "measure_metric", stand_in)
    m = pt.measure(_run("ok"))
    assert m == Measure("ok", 0.25, 0.5, m.noise_floor)
    assert m.noise_floor == pytest.approx(FLOOR, rel=1e-12)
    assert sorted(asked) == ["dynamic_error", "residual_vibration"]
    # a run that did not end ok is not measured at all
    asked.clear()
    assert math.isnan(pt.measure(_run("diverged")).vibration) and asked == []


# ---------------------------------------------------------------------------------------------
# A point's stability and medians


def test_a_point_is_stable_only_if_every_realisation_is_and_it_has_one():
    """Stable seeds count the "ok" statuses only; one realisation is enough to be stable, none
    is not; a point unstable in one realisation of five reads NaN on all four medians."""
    one = _point("one", 0.5, 0.75, n=1)
    assert (one.seeds, one.stable_seeds, one.stable) == (1, 1, True)
    assert (one.vibration_ratio, one.error_ratio) == (0.5, 0.75)
    none = _point("none", 0.5, 0.75, n=0)
    assert (none.seeds, none.stable_seeds, none.stable) == (0, 0, False)
    four = _point("four", 0.5, 0.75, unstable=1)
    assert (four.seeds, four.stable_seeds, four.stable) == (5, 4, False)
    for x in (four.vibration, four.error, four.vibration_ratio, four.error_ratio):
        assert math.isnan(x)
    odd = Point("c", "pd", "odd", {}, (0, 1, 2), ("ok", "unstable", "diverged"),
                *(np.ones(3),) * 4)
    assert (odd.stable_seeds, odd.stable) == (1, False)


def test_each_interval_reads_its_own_values():
    """Five realisations: the interval at 90 % is min..max (k = 1, coverage
    1 - 2 / 2^5 = 93.75 %); each of the four names reads its own array."""
    p = Point("c", "pd", "p", {}, tuple(range(5)), ("ok",) * 5,
              np.array([5.0, 1.0, 3.0, 2.0, 4.0]), np.array([50.0, 10.0, 30.0, 20.0, 40.0]),
              np.array([0.5, 0.1, 0.3, 0.2, 0.4]), np.array([0.05, 0.01, 0.03, 0.02, 0.04]))
    for what, (lo, med, hi) in {"vibration": (1.0, 3.0, 5.0), "error": (10.0, 30.0, 50.0),
                                "vibration_ratio": (0.1, 0.3, 0.5),
                                "error_ratio": (0.01, 0.03, 0.05)}.items():
        iv = p.interval(what)
        assert (iv.lo, iv.median, iv.hi, iv.n) == (lo, med, hi, 5), what
        assert iv.coverage == pytest.approx(0.9375, rel=1e-12)
    assert (p.vibration, p.error, p.vibration_ratio, p.error_ratio) == (3.0, 30.0, 0.3, 0.03)
    with pytest.raises(KeyError):
        p.interval("noise")


# ---------------------------------------------------------------------------------------------
# aggregate: paired ratios


def test_aggregate_pairs_each_realisation_with_rigid_controls():
    """Realisations 0..2 read vibrations 1, 2, 6 and errors 3, 3, 3 against rigid-body
    control's 2, 4, 3 and 6, 1, 3: the ratios are 0.5, 0.5, 2 and 0.5, 3, 1, medians 0.5 and
    1; the medians of the raw values are 2 and 3."""
    runs = ("r0", "r1", "r2")
    values = {"damper.kdp": 1.0}
    p = aggregate("cond", "pd", "x", values, [0, 1, 2], runs,
                  [_m(1.0, 3.0), _m(2.0, 3.0), _m(6.0, 3.0)],
                  [_m(2.0, 6.0), _m(4.0, 1.0), _m(3.0, 3.0)])
    assert (p.condition, p.damper, p.label, p.values) == ("cond", "pd", "x", values)
    assert p.values is not values   # a copy: the caller's dict may change
    assert (p.realisations, p.statuses, p.runs) == ((0, 1, 2), ("ok",) * 3, runs)
    assert list(p.vibrations) == [1.0, 2.0, 6.0] and list(p.errors) == [3.0, 3.0, 3.0]
    assert list(p.vibration_ratios) == [0.5, 0.5, 2.0]
    assert list(p.error_ratios) == [0.5, 3.0, 1.0]
    assert (p.vibration_ratio, p.error_ratio) == (0.5, 1.0)
    assert (p.vibration, p.error) == (2.0, 3.0)


def test_a_points_arrays_are_floats_whatever_its_measures_hold():
    """Measures read as whole numbers (0 m and 1 rad, as a table cell may give them) make
    float arrays (m, rad), the type every NaN-marked realisation needs: 0 / 1 reads 0.0."""
    p = aggregate("c", "pd", "p", {}, [0, 1], [], [Measure("ok", 0, 1, 0), Measure("ok", 1, 2, 0)],
                  [Measure("ok", 1, 1, 0), Measure("ok", 2, 4, 0)])
    assert p.vibrations.dtype == np.float64 and p.errors.dtype == np.float64
    assert list(p.vibration_ratios) == [0.0, 0.5] and list(p.error_ratios) == [1.0, 0.5]


def test_rigid_control_paired_with_itself_reads_one_and_nan_where_unstable():
    """Without ``rigid`` the point is rigid-body control: its ratios are 1 wherever it ran ok
    (and 1 where it vibrated exactly 0: 0 / 0 read as no change), NaN where it did not."""
    p = aggregate("c", "none", "none", {}, [3, 4, 5], [],
                  [_m(2.0, 0.5), _m(0.0, 0.25), _m(math.nan, math.nan, "unstable")])
    assert p.realisations == (3, 4, 5) and p.statuses == ("ok", "ok", "unstable")
    assert list(p.vibration_ratios[:2]) == [1.0, 1.0] and list(p.error_ratios[:2]) == [1.0, 1.0]
    assert math.isnan(p.vibration_ratios[2]) and math.isnan(p.error_ratios[2])
    assert not p.stable and math.isnan(p.vibration_ratio)
    # a damper's run against a rigid run that vibrated exactly 0: inf, not read as better
    q = aggregate("c", "pd", "q", {}, [0], [], [_m(1.0, 1.0)], [_m(0.0, 2.0)])
    assert (q.vibration_ratio, q.error_ratio) == (math.inf, 0.5)


# ---------------------------------------------------------------------------------------------
# The front


def test_a_worked_front_with_ties_on_either_axis():
    """(error ratio, vibration ratio): A (0.5, 0.875), B (1, 0.5), C (1, 0.625) beaten by B
    (equal error, more vibration), D (2, 0.5) beaten by B (equal vibration, more error),
    E (4, 0.25). The front by increasing error: A, B, E, whatever the input order."""
    pts = [_point("A", 0.875, 0.5), _point("B", 0.5, 1.0), _point("C", 0.625, 1.0),
           _point("D", 0.5, 2.0), _point("E", 0.25, 4.0)]
    for perm in itertools.permutations(pts):
        assert [p.label for p in pareto(perm)] == ["A", "B", "E"]


def test_unstable_points_are_never_on_the_front():
    """A point unstable in one realisation of five, its four ok realisations better than
    every stable point on both ratios, is left out; only unstable points: an empty front."""
    bad = _point("bad", 0.125, 0.25, unstable=1)
    good = _point("good", 0.5, 1.0)
    assert [p.label for p in pareto([bad, good])] == ["good"]
    assert pareto([bad]) == []
    # a single stable point is its own front
    assert [p.label for p in pareto([good])] == ["good"]


# ---------------------------------------------------------------------------------------------
# The reading at a budget


def test_a_reading_reads_the_error_intervals_upper_end_at_exactly_the_budget():
    """Errors 0.75, 0.875, 1, 1.125, 1.25 (x rigid's): interval min..max 0.75..1.25 (5
    realisations), median 1. Within a budget of exactly 1.25, not of 1.25 - 2^-20, nor of 1
    (its median), whatever the vibration."""
    p = _point("p", 0.25, [0.75, 0.875, 1.0, 1.125, 1.25])
    assert p.interval("error_ratio").hi == 1.25 and p.error_ratio == 1.0
    assert reading([p], 1.25) is p
    assert reading([p], 1.25 - 2**-20) is None
    assert reading([p], 1.0) is None


def test_an_unstable_point_is_never_read():
    """Unstable in one realisation of five, its four ok errors 0.5 (interval 0.5..0.5, well
    within 1): not read, alone or beside a stable point with more vibration."""
    bad = _point("bad", 0.125, 0.5, unstable=1)
    assert bad.interval("error_ratio").hi == 0.5
    assert reading([bad], 1.0) is None
    ok = _point("ok", 0.75, 1.0)
    assert reading([bad, ok], 1.0) is ok and reading([ok, bad], 1.0) is ok


def test_equal_vibration_reads_the_smaller_error_then_the_label():
    """Three points at vibration ratio 0.5, errors 0.75, 0.75, 0.875, all within 1: the
    smaller error wins, then the first label ("a" before "b"), in any order; a fourth with
    less vibration but over the budget changes nothing."""
    pts = [_point("b", 0.5, 0.75), _point("a", 0.5, 0.75), _point("c", 0.5, 0.875),
           _point("over", 0.25, [0.5, 0.5, 0.5, 0.5, 1.0 + 2**-20])]
    for perm in itertools.permutations(pts):
        assert reading(perm, 1.0).label == "a"
    assert reading(pts[2:], 1.0).label == "c"
    assert reading(pts, 1.0 + 2**-20).label == "over"
