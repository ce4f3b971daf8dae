"""repro.studies.contest.verdicts at its edges (issue 35 item 2: the mutants
test_decisions_contest.py left alive): how a metric claim's per-realisation statistic is
picked, the noise's share at exactly half, a grid claim exactly at the noise multiple, every
row of judge_claims and the calibrated point exactly at its budget. Worked examples with their
numbers derived in each test; ratios are dyadic so comparisons at a threshold are exact.

A metric claim's own measurement (repro.analysis.claims.evaluate_claim) is tested in
tests/test_claims*.py; here it is replaced by a stand-in returning chosen values, so what
verdicts.py does with them is seen alone."""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from repro.analysis import claims as cl
from repro.studies.contest import verdicts as vd
from repro.studies.contest.points import Point

CLAIMS = {c.id: c for c in cl.load_claims()}
GRID_PD, GRID_RIGID = CLAIMS["nn-beats-best-pd"], CLAIMS["nn-damps-vs-rigid"]
V = 2.0 ** -13    # m


def _config(noise: float = 0.0) -> dict:
    return {"params": {"sensors": {"position_noise_std": noise, "adc_bits": 0,
                                   "position_full_scale": 0.05}}}


def _point(vibrations: list[float], statuses: tuple[str, ...] | None = None,
           noise: float = 0.0, label: str = "p", error_ratio: float = 1.0) -> Point:
    """A point whose realisations vibrate ``vibrations`` (m); each realisation's run is a
    stand-in that names its index (``run.i``) and carries a config with sensor noise
    ``noise`` (m)."""
    v = np.asarray(vibrations, dtype=float)
    n = len(v)
    runs = tuple(SimpleNamespace(i=i, label=f"{label}.{i}", config=_config(noise))
                 for i in range(n))
    return Point("c", "nn", label, {}, tuple(range(n)), statuses or ("ok",) * n, v,
                 np.full(n, error_ratio), v, np.full(n, error_ratio), runs)


def _metric_claim(**kw) -> cl.Claim:
    return dataclasses.replace(CLAIMS["fig8-damped-rms"], **kw)


def _stand_in(monkeypatch, results: list[cl.ClaimResult], seen: list | None = None) -> None:
    """evaluate_claim replaced: the i-th paired realisation gets ``results[i]`` (the NN's
    run i names its index); ``seen`` collects the evidence it was asked about."""
    def evaluate(claim, evidence):
        labels = evidence[claim.experiment]
        if seen is not None:
            seen.append(labels)
        return results[labels[claim.run].i]
    monkeypatch.setattr(vd, "evaluate_claim", evaluate)


def _res(claim, values: dict[str, float], verdict: str = "pass") -> cl.ClaimResult:
    return cl.ClaimResult(claim, values, verdict=verdict)


def test_a_grid_claims_values_are_paired_ratios_with_no_damping_as_inf():
    """NN 1, 3, 2, 1 mm over reference 2, 4, 0, 1 mm: 0.5, 0.75, inf (reference 0), and the
    fourth NN run unstable: inf whatever its vibration."""
    nn = _point([1e-3, 3e-3, 2e-3, 1e-3], ("ok", "ok", "ok", "unstable"))
    ref = _point([2e-3, 4e-3, 0.0, 1e-3])
    np.testing.assert_array_equal(vd.grid_claim_values(nn, ref),
                                  [0.5, 0.75, math.inf, math.inf])


@pytest.mark.parametrize("op, combine, picked", [
    ("<=", "all", [0.75, 0.5]),    # every signal must be small: the largest decides
    ("<", "all", [0.75, 0.5]),
    (">=", "all", [0.25, 0.125]),  # every signal must be large: the smallest decides
    (">", "all", [0.25, 0.125]),
    ("<=", "any", [0.25, 0.125]),  # one small signal suffices: the smallest
    (">=", "any", [0.75, 0.5]),    # one large signal suffices: the largest
])
def test_a_realisations_statistic_is_its_deciding_signal(monkeypatch, op, combine, picked):
    """Realisation 0: m2 0.25, m3 0.75; realisation 1: m2 0.5, m3 0.125."""
    claim = _metric_claim(op=op, combine=combine)
    seen: list = []
    _stand_in(monkeypatch, [_res(claim, {"m2": 0.25, "m3": 0.75}),
                            _res(claim, {"m2": 0.5, "m3": 0.125})], seen)
    nn, ref = _point([V, V], label="nn"), _point([V, V], label="kd0")
    values, noisy = vd.metric_claim_values(claim, nn, ref)
    np.testing.assert_array_equal(values, picked)
    assert noisy == 0
    # the NN's run i is paired with the reference's run i, under the claim's own labels
    assert [(lb["nn"].label, lb["kd0"].label) for lb in seen] == [("nn.0", "kd0.0"),
                                                                  ("nn.1", "kd0.1")]


def test_a_settling_claims_band_reference_is_the_paired_run(monkeypatch):
    claim = CLAIMS["fig8-damped-quickly"]      # run nn, band_reference kd0, no reference
    seen: list = []
    _stand_in(monkeypatch, [_res(claim, {"m2": 0.5})], seen)
    vd.metric_claim_values(claim, _point([V], label="nn"), _point([V], label="ref"))
    assert {k: r.label for k, r in seen[0].items()} == {"nn": "nn.0", "kd0": "ref.0"}


@pytest.mark.parametrize("op, worst", [("<=", math.inf), ("<", math.inf), (">=", -math.inf),
                                       (">", -math.inf)])
def test_an_unstable_realisation_counts_on_the_side_its_verdict_puts_it(monkeypatch, op,
                                                                         worst):
    """No values, verdict fail: the worst value for the comparison (+inf for "<=", -inf for
    ">="); verdict pass: the best; n/a: missing (NaN); inconclusive counts as noisy."""
    claim = _metric_claim(op=op)
    _stand_in(monkeypatch, [_res(claim, {}, "fail"), _res(claim, {}, "pass"),
                            _res(claim, {}, "n/a"), _res(claim, {"m2": 0.5}, "inconclusive")])
    values, noisy = vd.metric_claim_values(claim, _point([V] * 4), _point([V] * 4))
    assert values[0] == worst and values[1] == -worst and math.isnan(values[2])
    assert values[3] == 0.5 and noisy == 1


def test_the_noise_decides_only_more_than_half_the_realisations(monkeypatch):
    """Four realisations at ratio 0.25 (<= 0.5 holds): two within the noise is half, not more:
    judged (holds); three of four: a tie, with the count in the note."""
    claim = _metric_claim()
    ok, noisy = _res(claim, {"m2": 0.25}), _res(claim, {"m2": 0.25}, "inconclusive")
    nn, ref = _point([V] * 4), _point([V] * 4)
    _stand_in(monkeypatch, [ok, ok, noisy, noisy])
    verdict, iv, op, note, thr = vd.judge_pair(claim, nn, ref, "rigid")
    assert (verdict, op, note, thr, iv.n, iv.median) == ("holds", "<=", "", 0.5, 4, 0.25)
    _stand_in(monkeypatch, [ok, noisy, noisy, noisy])
    verdict, iv, op, note, thr = vd.judge_pair(claim, nn, ref, "rigid")
    assert (verdict, op, thr) == ("tie", "<=", 0.5)
    assert note == "within the noise in 3 of 4 realisations"


def test_a_metric_claim_with_no_value_is_not_applicable(monkeypatch):
    claim = _metric_claim()
    none = cl.ClaimResult(claim, note="metric not defined on this data")
    _stand_in(monkeypatch, [none, none])
    verdict, iv, op, note, thr = vd.judge_pair(claim, _point([V] * 2), _point([V] * 2), "rigid")
    assert (verdict, iv.n, op, note, thr) == ("n/a", 0, "<=", "metric not defined on this data",
                                              0.5)


def test_an_unstable_reference_cannot_judge():
    ref = _point([V, V], ("ok", "unstable"))
    for claim in (GRID_PD, _metric_claim()):
        verdict, iv, op, note, thr = vd.judge_pair(claim, _point([V, V]), ref, "pd")
        assert (verdict, iv.n, op, note) == ("n/a", 0, "", "pd reference not stable")
        assert math.isnan(thr)


def test_a_grid_claims_comparison_and_threshold_by_its_reference():
    """Against the PD "better than": NN / PD < 1, so exactly 1 fails; against rigid "at most a
    half": NN / rigid <= 0.5, so exactly 0.5 holds. The interval of five equal ratios is the
    ratio itself."""
    verdict, iv, op, note, thr = vd.judge_pair(GRID_PD, _point([V] * 5), _point([V] * 5), "pd")
    assert (verdict, op, note, thr, iv.lo, iv.hi, iv.n) == ("fails", "<", "", 1.0, 1.0, 1.0, 5)
    verdict, iv, op, note, thr = vd.judge_pair(GRID_RIGID, _point([V / 2] * 5), _point([V] * 5),
                                               "rigid")
    assert (verdict, op, note, thr, iv.median) == ("holds", "<=", "", 0.5, 0.5)


def test_a_grid_claim_exactly_at_the_noise_multiple_is_judged():
    """Noise floor f = 2^-14 m (Gaussian noise f, no A/D); the reference at sqrt(8) f (noise
    removed) reads hypot(sqrt(8) f, f) = 3 f raw, exactly NOISE_MULTIPLE x the floor (checked
    in floating point): judged, the NN at a quarter holds; the reference a hair lower: a tie,
    the level in the note (3.00: rounded)."""
    f = 2.0 ** -14
    r = math.sqrt(8.0) * f
    assert cl.grid_noise_level((r / 4, r), f) == cl.NOISE_MULTIPLE
    verdict, *_ = vd.judge_pair(GRID_RIGID, _point([r / 4] * 5, noise=f),
                                _point([r] * 5, noise=f), "rigid")
    assert verdict == "holds"
    low = r * (1 - 2 ** -20)
    verdict, iv, op, note, thr = vd.judge_pair(GRID_RIGID, _point([low / 4] * 5, noise=f),
                                               _point([low] * 5, noise=f), "rigid")
    assert (verdict, op, note, thr, iv.median) == ("tie", "<=", "within the noise (3.00 x floor)",
                                                   0.5, 0.25)
    # the NN's level counts too (the larger of the two): an NN at 3 f raw decides alone
    verdict, *_ = vd.judge_pair(GRID_RIGID, _point([r] * 5, noise=f),
                                _point([low] * 5, noise=f), "rigid")
    assert verdict == "fails"


# ---------------------------------------------------------------------------------------------
# Every row of judge_claims

COLUMNS = {"condition", "budget", "nn", "claim", "against", "nn_point", "reference", "value",
           "value_lo", "value_hi", "op", "threshold", "realisations", "coverage", "verdict",
           "note"}


def _contest(dampers=("pd", "nn"), claims=None) -> SimpleNamespace:
    """Two conditions, budgets 1 and 1.5. c1: rigid V, PD V, the tuned NN V / 4 (error ratio
    1), the calibrated NN V / 2 (error ratio 1.5: outside budget 1, exactly at 1.5). c2: rigid
    unstable in one realisation, no tuned NN within budget 1, the calibrated NN at error
    ratio 2 (outside both)."""
    claims = claims if claims is not None else {"nn-beats-best-pd": "pd",
                                                "nn-damps-vs-rigid": "rigid",
                                                "no-such-claim": "rigid"}
    spec = SimpleNamespace(dampers=dampers, claims=claims, budgets=[1.0, 1.5],
                           conditions=[SimpleNamespace(name="c1"), SimpleNamespace(name="c2")])
    pd_point, tuned = _point([V] * 5, label="pd"), _point([V / 4] * 5, label="nn-t")
    cal = _point([V / 2] * 5, label="nn-cal", error_ratio=1.5)

    readings = {(c, "pd", b): pd_point for c in ("c1", "c2") for b in (1.0, 1.5)}
    readings.update({("c1", "nn", 1.0): tuned, ("c1", "nn", 1.5): tuned,
                     ("c2", "nn", 1.5): tuned})

    def read(cond: str, damper: str, budget: float) -> Point | None:
        return readings.get((cond, damper, budget))

    return SimpleNamespace(
        spec=spec, read=read,
        rigid_holdout={"c1": _point([V] * 5, label="rigid1"),
                       "c2": _point([V] * 5, ("ok",) * 4 + ("unstable",), label="rigid2")},
        calibrated={"c1": cal, "c2": _point([V / 2] * 5, label="nn-cal2", error_ratio=2.0)})


def _rows(table: pd.DataFrame) -> dict[tuple, dict]:
    return {(r["condition"], r["budget"], r["nn"], r["claim"]): r
            for r in table.to_dict("records")}


def test_judge_claims_judges_every_claim_condition_budget_and_point():
    table = vd.judge_claims(_contest())
    assert set(table.columns) == COLUMNS and len(table) == 2 * 2 * 2 * 3
    rows = _rows(table)
    # tuned NN V / 4 against the PD's V: 0.25 < 1 on all five; five values at 90 %: min..max
    # covering 1 - 2/32 = 0.9375
    r = rows[("c1", 1.0, "tuned", "nn-beats-best-pd")]
    assert {k: r[k] for k in ("against", "nn_point", "reference", "verdict", "value",
                              "value_lo", "value_hi", "op", "threshold", "realisations",
                              "coverage", "note")} == {
        "against": "pd", "nn_point": "nn-t", "reference": "pd", "verdict": "holds",
        "value": 0.25, "value_lo": 0.25, "value_hi": 0.25, "op": "<", "threshold": 1.0,
        "realisations": 5, "coverage": 0.9375, "note": ""}
    r = rows[("c1", 1.0, "tuned", "nn-damps-vs-rigid")]
    assert (r["reference"], r["verdict"], r["op"], r["threshold"]) == ("rigid1", "holds", "<=",
                                                                        0.5)
    # the calibrated NN, V / 2 at error ratio 1.5: outside budget 1, within 1.5 (exactly)
    r = rows[("c1", 1.0, "calibrated", "nn-damps-vs-rigid")]
    assert (r["nn_point"], r["verdict"], r["value"], r["note"]) == ("nn-cal", "holds", 0.5,
                                                                    "outside the budget")
    r = rows[("c1", 1.5, "calibrated", "nn-beats-best-pd")]
    assert (r["verdict"], r["value"], r["note"]) == ("holds", 0.5, "")
    # c2: no tuned point within budget 1; rigid not stable; both notes on the calibrated
    for cid, ref in (("nn-beats-best-pd", "pd"), ("nn-damps-vs-rigid", "rigid2")):
        r = rows[("c2", 1.0, "tuned", cid)]
        assert (r["verdict"], r["note"], r["nn_point"], r["reference"], r["op"],
                r["realisations"]) == ("n/a", "no point within the budget", "", ref, "", 0)
        assert all(math.isnan(r[k]) for k in ("value", "value_lo", "value_hi", "threshold",
                                              "coverage"))
    r = rows[("c2", 1.5, "tuned", "nn-damps-vs-rigid")]
    assert (r["verdict"], r["note"]) == ("n/a", "rigid reference not stable")
    r = rows[("c2", 1.5, "calibrated", "nn-damps-vs-rigid")]
    assert (r["verdict"], r["note"]) == ("n/a", "rigid reference not stable; outside the budget")
    assert rows[("c2", 1.5, "calibrated", "nn-beats-best-pd")]["note"] == "outside the budget"
    # a claim the file does not have
    for key, r in rows.items():
        if key[3] == "no-such-claim":
            assert (r["verdict"], r["note"], r["op"], r["realisations"]) == (
                "n/a", "no such claim in experiments/claims.toml", "", 0)
            assert math.isnan(r["value"]) and math.isnan(r["coverage"])


def test_without_the_pd_its_claims_have_no_reference_and_without_the_nn_no_rows():
    rows = _rows(vd.judge_claims(_contest(dampers=("nn",))))
    r = rows[("c1", 1.0, "tuned", "nn-beats-best-pd")]
    assert (r["verdict"], r["note"], r["reference"]) == ("n/a", "no point within the budget", "")
    assert rows[("c1", 1.0, "tuned", "nn-damps-vs-rigid")]["verdict"] == "holds"
    assert vd.judge_claims(_contest(dampers=("pd", "none"))).empty
    assert vd.judge_claims(_contest(claims={})).empty
    assert vd.claim_counts(pd.DataFrame()).empty


def test_a_calibrated_point_unstable_in_one_realisation_is_outside_the_budget():
    """Error ratio 1 (within budget 1.5) but unstable in one of five realisations."""
    contest = _contest()
    contest.calibrated["c1"] = _point([V / 2] * 5, ("ok",) * 4 + ("unstable",), label="u")
    rows = _rows(vd.judge_claims(contest))
    assert rows[("c1", 1.5, "calibrated", "nn-damps-vs-rigid")]["note"] == "outside the budget"


def test_paired_points_must_have_the_same_realisations(monkeypatch):
    claim = _metric_claim()
    _stand_in(monkeypatch, [_res(claim, {"m2": 0.25})] * 3)
    with pytest.raises(ValueError):
        vd.metric_claim_values(claim, _point([V] * 3), _point([V] * 2))


def test_a_grid_claims_values_over_zeros_raise_no_warning_and_zero_cannot_be_beaten():
    """A reference without vibration (0) cannot be beaten: inf, even by an NN at 0 (not 0 / 0
    = NaN, which would drop the realisation); no numpy warning on the way."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = vd.grid_claim_values(_point([0.0, V, V]), _point([0.0, 0.0, 2 * V]))
    np.testing.assert_array_equal(r, [math.inf, math.inf, 0.5])


def test_a_grid_claim_on_one_realisation_reads_its_noise_floor_from_it():
    """One realisation each, the reference exactly at NOISE_MULTIPLE x the floor f = 2^-14 m
    (see test_a_grid_claim_exactly_at_the_noise_multiple_is_judged): judged, holds."""
    f = 2.0 ** -14
    r = math.sqrt(8.0) * f
    verdict, iv, *_ = vd.judge_pair(GRID_RIGID, _point([r / 4], noise=f), _point([r], noise=f),
                                    "rigid")
    assert (verdict, iv.n, iv.median) == ("holds", 1, 0.25)


def test_claim_counts_keep_the_order_the_claims_were_judged_in():
    """Claim "y" judged before "x", budget 1.5 before 1: the counts in that order, not
    sorted."""
    rows = [{"claim": c, "budget": b, "nn": "tuned", "condition": "c1", "verdict": "holds"}
            for c in ("y", "x") for b in (1.5, 1.0)]
    counts = vd.claim_counts(pd.DataFrame(rows))
    assert list(zip(counts.claim, counts.budget, strict=True)) == [
        ("y", 1.5), ("y", 1.0), ("x", 1.5), ("x", 1.0)]
