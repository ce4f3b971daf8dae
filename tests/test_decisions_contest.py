"""The contest's decisions one function at a time (issue 35 item 1): the front, the reading at
a budget, the transfer's "within the budget" and "carries over", the claims' counts, a grid
claim exactly at its threshold and the median over realisations. Each is written as a worked
example with its numbers here (an oracle) and as a property (ties, exact thresholds, order
invariance), independent of ``test_a_tiny_contest_end_to_end``.

Ratios are powers of two or small binary fractions where a comparison is exact, so "exactly at
the threshold" is exact in floating point."""

from __future__ import annotations

import dataclasses
import itertools
import math
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from repro.control import registry
from repro.control.registry import Tunable
from repro.studies.contest import Axis, Point, extend, pareto, reading
from repro.studies.contest.result import CARRY_OVER, ContestResult
from repro.studies.contest.run import _transfer
from repro.studies.contest.verdicts import claim_counts, judge_pair


def _point(label: str, vib: float | list[float], err: float | list[float], n: int = 5,
           condition: str = "c", damper: str = "pd", unstable: int = 0,
           runs: tuple = (), **values: float) -> Point:
    """A point whose realisations read ``vib`` and ``err`` (ratios to rigid-body control's, a
    number for all or one per realisation); the last ``unstable`` realisations unstable."""
    v = np.broadcast_to(np.asarray(vib, dtype=float), (n,)).copy()
    e = np.broadcast_to(np.asarray(err, dtype=float), (n,)).copy()
    statuses = ("ok",) * (n - unstable) + ("unstable",) * unstable
    return Point(condition, damper, label, values, tuple(range(n)), statuses, v, e, v, e, runs)


# ---------------------------------------------------------------------------------------------
# The front


def test_ties_on_the_front_keep_one_point():
    """Two points at vibration ratio exactly 0 (the noise-floor removal clips a vibration below
    the floor to 0): the one with less error is on the front, the other is beaten (equal
    vibration, more error). Two points equal on both: the first by label only."""
    pts = [_point("b", 0.0, 2.0), _point("a", 0.0, 1.0), _point("c", 0.5, 0.5)]
    assert [p.label for p in pareto(pts)] == ["c", "a"]
    same = [_point("z", 0.25, 1.0), _point("y", 0.25, 1.0), _point("x", 0.5, 0.75)]
    assert [p.label for p in pareto(same)] == ["x", "y"]
    # equal error, different vibration: only the lower vibration
    assert [p.label for p in pareto([_point("hi", 0.5, 1.0), _point("lo", 0.25, 1.0)])] == [
        "lo"]


def _dominates(p: Point, q: Point) -> bool:
    """p no worse on both median ratios and better on one (the front's definition)."""
    return (p.vibration_ratio <= q.vibration_ratio and p.error_ratio <= q.error_ratio
            and (p.vibration_ratio < q.vibration_ratio or p.error_ratio < q.error_ratio))


def test_the_front_is_the_undominated_points_in_any_order():
    """An independent front (pairwise dominance, the definition) on a grid of 5 x 4 values with
    ties on both axes: the same set, by increasing error with strictly decreasing vibration,
    whatever the order the points come in."""
    rng = np.random.default_rng(7)
    vib = rng.choice([0.0, 0.25, 0.5, 0.75, 1.0], 24)
    err = rng.choice([0.5, 1.0, 1.5, 2.0], 24)
    pts = [_point(f"p{i:02d}", v, e) for i, (v, e) in enumerate(zip(vib, err, strict=True))]
    pts.append(_point("unstable", 0.0, 0.25, unstable=1))   # would beat all: never on it
    front = pareto(pts)
    stable = [p for p in pts if p.stable]
    undominated = [p for p in stable if not any(_dominates(q, p) for q in stable)]
    # of points equal on both, the first by label
    first = {}
    for p in sorted(undominated, key=lambda p: p.label):
        first.setdefault((p.vibration_ratio, p.error_ratio), p.label)
    assert {p.label for p in front} == set(first.values())
    assert [p.error_ratio for p in front] == sorted(p.error_ratio for p in front)
    assert all(a.vibration_ratio > b.vibration_ratio for a, b in itertools.pairwise(front))
    for perm in (pts[::-1], pts[1::2] + pts[::2]):
        assert [p.label for p in pareto(perm)] == [p.label for p in front]


# ---------------------------------------------------------------------------------------------
# The grid's extension


def test_the_grid_grows_one_step_per_call_up_to_its_cap():
    """K_dp declared 10 .. 100 at 2 points per decade: 0, 10, 31.6, 100. Stable at the top:
    each call adds one step (316, then 1000); at the cap (2) it stops, not bounded by
    instability; unstable at the top it is bounded even where a point below it is stable."""
    kdp = Tunable("damper.kdp", "K", 10.0, 100.0, "-", True, "test")
    kind = dataclasses.replace(registry.DAMPERS["pd"], tunables=(kdp,))
    axis = Axis.initial(kind, 2)
    assert axis.values[kdp.key] == (0.0, 10.0, 31.6, 100.0)

    def stable_at(*values: float, unstable: float | None = None) -> list[Point]:
        pts = [_point(f"k{v:g}", 0.5, 1.0, **{kdp.key: v}) for v in values]
        if unstable is not None:
            pts.append(_point(f"k{unstable:g}", 0.5, 1.0, unstable=1, **{kdp.key: unstable}))
        return pts

    assert extend(axis, kind, stable_at(10.0, 31.6, 100.0), 2, max_extensions=2)
    assert axis.values[kdp.key][-2:] == (100.0, 316.0) and axis.extensions[kdp.key] == 1
    assert extend(axis, kind, stable_at(100.0, 316.0), 2, max_extensions=2)
    assert axis.values[kdp.key][-1] == 1000.0 and axis.extensions[kdp.key] == 2
    assert not extend(axis, kind, stable_at(316.0, 1000.0), 2, max_extensions=2)
    assert axis.values[kdp.key][-1] == 1000.0 and not axis.bounded[kdp.key]
    # the cap raised, but the new top unstable: bounded, however stable the points below
    assert not extend(axis, kind, stable_at(10.0, 316.0, unstable=1000.0), 2, max_extensions=5)
    assert axis.bounded[kdp.key] and axis.extensions[kdp.key] == 2


# ---------------------------------------------------------------------------------------------
# The reading at a budget


def test_a_reading_at_exactly_its_budget_and_its_ties():
    """A median error ratio exactly at the budget is within it; ties on the vibration go to
    the smaller error, then the label."""
    pts = [_point("at", 0.25, 1.5), _point("over", 0.125, 1.5 + 2 ** -20),
           _point("tie-b", 0.5, 1.0), _point("tie-a", 0.5, 1.0), _point("more-err", 0.5, 1.25)]
    assert reading(pts, 1.5).label == "at"
    assert reading(pts, 1.5 + 2 ** -20).label == "over"
    assert reading(pts, 1.25).label == "tie-a"
    assert reading(pts, 1.0 - 2 ** -20) is None


def test_a_point_is_read_only_when_its_whole_error_interval_is_within():
    """The budget reads the interval's upper end (5 realisations: min-max, 93.8 %), not the
    median: a median at 1.0 with realisations up to 1.02 is within 1.02x, not 1.0x."""
    edge = _point("edge", 0.25, [0.98, 0.99, 1.0, 1.01, 1.02])
    safe = _point("safe", 0.5, [0.95, 0.96, 0.97, 0.98, 0.99])
    assert edge.error_ratio == 1.0 and edge.interval("error_ratio").hi == 1.02
    assert reading([edge, safe], 1.0).label == "safe"
    assert reading([edge, safe], 1.02).label == "edge"
    assert reading([edge, safe], 1.02 - 2 ** -20).label == "safe"
    assert reading([edge], 1.01) is None


def test_a_larger_budget_never_reads_more_vibration():
    """Monotone in the budget, and independent of the points' order."""
    rng = np.random.default_rng(11)
    pts = [_point(f"q{i}", float(v), float(e)) for i, (v, e) in
           enumerate(zip(rng.uniform(0.1, 1.0, 30), rng.uniform(0.5, 3.0, 30), strict=True))]
    last = math.inf
    for b in np.linspace(0.5, 3.0, 26):
        r = reading(pts, float(b))
        if r is None:
            continue
        assert r.error_ratio <= b and r.vibration_ratio <= last
        assert r.vibration_ratio == min(p.vibration_ratio for p in pts if p.error_ratio <= b)
        assert reading(pts[::-1], float(b)).label == r.label
        last = r.vibration_ratio


# ---------------------------------------------------------------------------------------------
# The median over realisations


def test_a_points_reading_is_the_median_over_its_realisations():
    """Five realisations 1, 2, 3, 10, 100 (x rigid's) read 3 (not their mean, 23.2, nor the
    first); four read the mean of the middle two; any unstable realisation: NaN."""
    p = _point("m", [10.0, 1.0, 100.0, 3.0, 2.0], [0.5, 0.75, 1.0, 1.25, 1.5])
    assert (p.vibration_ratio, p.error_ratio) == (3.0, 1.0)
    q = _point("e", [4.0, 1.0, 2.0, 3.0], 1.0, n=4)
    assert q.vibration_ratio == 2.5
    # order invariance: realisations shuffled read the same
    r = _point("s", [2.0, 100.0, 3.0, 1.0, 10.0], [1.5, 1.0, 1.25, 0.75, 0.5])
    assert (r.vibration_ratio, r.error_ratio) == (p.vibration_ratio, p.error_ratio)
    assert math.isnan(_point("u", [1.0] * 5, 1.0, unstable=1).vibration_ratio)


# ---------------------------------------------------------------------------------------------
# The transfer


def _transfer_of(run_vib: float, run_err: float, own_vib: float, budget: float = 1.0
                 ) -> pd.DataFrame:
    """The transfer table of one PD point tuned in condition A and run in B (``run_vib``,
    ``run_err``: its median ratios there), where the PD's own reading reads ``own_vib``."""
    conds = (SimpleNamespace(name="A"), SimpleNamespace(name="B"))
    spec = SimpleNamespace(conditions=conds, budgets=(budget,), search_realisations=(0, 1, 2))
    tuned = _point("kdp100-kdv0", 0.5, 0.75, n=3, condition="A", **{"damper.kdp": 100.0})
    there = _point("kdp100-kdv0", run_vib, run_err, n=3, condition="B")
    own = _point("kdp10-kdv0", own_vib, 0.5, n=3, condition="B")
    held = {("A", "pd", budget): tuned, ("B", "pd", budget): own}
    result = ContestResult(spec, {}, {}, {}, {}, {}, chosen={("A", "pd", budget): tuned},
                           held=held)  # type: ignore[arg-type]
    pts = SimpleNamespace(runner=SimpleNamespace(ensure=lambda configs: None),
                          configs=lambda *a: {}, point=lambda cond, *a: there)
    return _transfer(result, pts).set_index("run_in")


def test_a_transfer_carries_over_at_exactly_its_factor_and_budget():
    """Worked example: run in B the point reads 0.5 at an error ratio exactly 1.0 (the budget:
    within), B's own reading 0.4 = CARRY_OVER x 0.5 (at most 1 / 0.8 = 1.25 times its
    vibration: carries over); its own condition's row is its held-out reading."""
    assert CARRY_OVER == 0.8 and 0.8 * 0.5 == 0.4   # exact in binary floating point
    t = _transfer_of(0.5, 1.0, 0.4)
    b = t.loc["B"]
    assert (b.vibration_ratio, b.error_ratio, b.own_vibration_ratio) == (0.5, 1.0, 0.4)
    assert bool(b.within_budget) and bool(b.carries_over)
    assert t.loc["A"].vibration_ratio == 0.5 and bool(t.loc["A"].carries_over)


@pytest.mark.parametrize("run_vib, run_err, own_vib, within, carries", [
    (0.5, 1.0 + 2 ** -20, 0.4, False, False),   # a hair over the budget
    (0.5, 1.0, 0.4 - 2 ** -20, True, False),     # more than 1.25 x its own reading
    (0.5, 1.0, 0.5, True, True),                 # as good as its own reading
    (0.25, 0.5, 0.4, True, True),                # better than its own reading
])
def test_a_transfer_either_side_of_its_limits(run_vib, run_err, own_vib, within, carries):
    b = _transfer_of(run_vib, run_err, own_vib).loc["B"]
    assert bool(b.within_budget) is within and bool(b.carries_over) is carries


# ---------------------------------------------------------------------------------------------
# The claims: a grid claim at its threshold, and the counts "holds in k of n"


def _grid_claim(cid: str):
    from repro.analysis.claims import load_claims

    return next(c for c in load_claims() if c.id == cid)


def _run_point(damper: str, vibrations: list[float]) -> Point:
    """A point whose realisations read ``vibrations`` (m), with a noise-free synthetic run for
    its config (noise floor 0: nothing is within the noise)."""
    from tests.synthetic_runs import run

    v = np.asarray(vibrations, dtype=float)
    runs = tuple(run(f"{damper}.{i}", damper=damper) for i in range(len(v)))
    return Point("c", damper, damper, {}, tuple(range(len(v))), ("ok",) * len(v), v,
                 np.ones(len(v)), v, np.ones(len(v)), runs)


def test_a_grid_claim_exactly_at_its_threshold():
    """nn-beats-best-pd ("better than the best PD", NN / PD < 1): the NN equal to the PD on
    every realisation fails; nn-damps-vs-rigid ("at most a half", NN / rigid <= 0.5): the NN
    at exactly half of rigid's on every realisation holds."""
    base = [2.0 ** -12, 2.0 ** -11, 3 * 2.0 ** -12, 2.0 ** -10, 5 * 2.0 ** -12]   # m
    ref = _run_point("pd", base)
    verdict, iv, op, _, thr = judge_pair(_grid_claim("nn-beats-best-pd"),
                                         _run_point("nn", base), ref, "pd")
    assert (verdict, op, thr, iv.lo, iv.hi) == ("fails", "<", 1.0, 1.0, 1.0)
    rigid = _run_point("none", base)
    half = _run_point("nn", [x / 2 for x in base])
    verdict, iv, op, _, thr = judge_pair(_grid_claim("nn-damps-vs-rigid"), half, rigid, "rigid")
    assert (verdict, op, thr, iv.lo, iv.hi) == ("holds", "<=", 0.5, 0.5, 0.5)
    # a hair beyond each: the verdicts turn
    eps = 1 + 2 ** -20
    assert judge_pair(_grid_claim("nn-beats-best-pd"), _run_point("nn", [x / eps for x in base]),
                      ref, "pd")[0] == "holds"
    assert judge_pair(_grid_claim("nn-damps-vs-rigid"),
                      _run_point("nn", [x / 2 * eps for x in base]), rigid, "rigid")[0] == "fails"


def test_claim_counts_are_k_of_n_per_claim_budget_and_point():
    """Five conditions: holds, holds, fails, tie, n/a -> holds in 2 of 5, fails 1, ties 1,
    undecided 1; another budget counted apart; the counts always add up."""
    verdicts = ["holds", "holds", "fails", "tie", "n/a"]
    rows = [{"claim": "x", "budget": 1.0, "nn": "tuned", "condition": f"c{i}", "verdict": v}
            for i, v in enumerate(verdicts)]
    rows += [{"claim": "x", "budget": 1.5, "nn": "tuned", "condition": f"c{i}",
              "verdict": "holds"} for i in range(5)]
    counts = claim_counts(pd.DataFrame(rows)).set_index("budget")
    one = counts.loc[1.0]
    assert (one.holds, one.fails, one.ties, one.undecided, one.conditions) == (2, 1, 1, 1, 5)
    assert (counts.loc[1.5].holds, counts.loc[1.5].conditions) == (5, 5)
    from repro.studies.contest.words import summary_lines

    lines = summary_lines(pd.DataFrame(columns=["condition", "budget"]), pd.DataFrame(),
                          pd.DataFrame(rows))
    assert ("claim x (NN tuned, budget 1x): holds in 2 of 5 conditions, fails in 1, ties in 1, "
            "cannot be judged in 1") in lines
    # a property: permuting the rows changes no count
    shuffled = pd.DataFrame(rows).sample(frac=1.0, random_state=3)
    again = claim_counts(shuffled).set_index("budget").sort_index()
    pd.testing.assert_frame_equal(again, counts.sort_index())


@pytest.mark.parametrize("ratio", [0.25, 0.5 - 2 ** -20, 0.5, 0.5 + 2 ** -20,
                                   1.0 - 2 ** -20, 1.0, 1.0 + 2 ** -20, 2.0])
def test_the_contest_and_the_sweep_judge_a_grid_claim_alike(ratio):
    """Two implementations of the grid claims, the sweep's (repro.analysis.claims, one run
    each) and the contest's (paired realisations, an interval of their median): with the NN
    at ``ratio`` x its reference on every realisation, the sweep's "pass" is the contest's
    "holds" and its "fail" the contest's "fails", for both claims, around both thresholds."""
    from test_sweep_claim_verdicts import CLAIMS as SWEEP
    from test_sweep_claim_verdicts import E, V, pd_grid, point, result

    from repro.analysis.claims import evaluate_claim

    sweep = result(pd_grid(V), point(ratio * V, E), point(V, E))
    base = [V] * 5
    for cid, against in (("nn-beats-best-pd", "pd"), ("nn-damps-vs-rigid", "rigid")):
        mine = evaluate_claim(SWEEP[cid], sweep).verdict
        theirs = judge_pair(_grid_claim(cid), _run_point("nn", [ratio * x for x in base]),
                            _run_point("ref", base), against)[0]
        assert {"pass": "holds", "fail": "fails"}[mine] == theirs, (cid, ratio)


def test_claim_counts_against_a_counter():
    """An independent count (collections.Counter per claim, budget and point) of random
    verdicts over 7 conditions, 2 claims, 2 budgets, 2 points."""
    from collections import Counter

    rng = np.random.default_rng(2)
    rows = [{"claim": c, "budget": b, "nn": n, "condition": f"c{i}",
             "verdict": str(rng.choice(["holds", "fails", "tie", "n/a"]))}
            for c in ("x", "y") for b in (1.0, 1.5) for n in ("tuned", "calibrated")
            for i in range(7)]
    counts = claim_counts(pd.DataFrame(rows))
    assert len(counts) == 8
    for row in counts.to_dict("records"):
        seen = Counter(r["verdict"] for r in rows if (r["claim"], r["budget"], r["nn"])
                       == (row["claim"], row["budget"], row["nn"]))
        assert (row["holds"], row["fails"], row["ties"], row["undecided"]) == (
            seen["holds"], seen["fails"], seen["tie"], seen["n/a"])
        assert row["conditions"] == 7
