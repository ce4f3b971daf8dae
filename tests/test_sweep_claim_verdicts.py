"""Every grid claim of ``experiments/claims.toml`` on synthetic sweep results whose verdict is
known: clearly passing, clearly failing, and exactly at each threshold (values chosen as
powers of two or small fractions, so the compared numbers are exact in floating point).

The expected verdicts come from the sentences (:data:`INTENT`), not from the claims file: a
comparison turned round in the file or in the evaluators fails here.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

# The one place naming the grid claims' implementation (re-point here if the package moves).
from repro.analysis.claims import evaluate_claims, load_claims
from repro.analysis.grid import PointMetrics, SweepResult

CLAIMS = {c.id: c for c in load_claims(evidence="grid")}


def evaluate_sweep_claims(r: SweepResult) -> list:
    return evaluate_claims(CLAIMS.values(), r)

#: From the sentences: (threshold, does the threshold itself pass).
INTENT = {
    # "the system tends to become unstable": at least 90 % of the unstable points lie in
    # the region above them; "joint errors increase significantly": at least 1.5x
    # (revised, issue 13) "as the gains are increased": an unstable point within ten times
    # the paper's largest gains (K_dp = 8 of Fig. 7, K_dv = 0.25 of Fig. 9)
    "pd-gains-unstable": {"monotone_fraction": (0.9, True), "error_growth": (1.5, True),
                          "paper_scale": (10.0, True), "paper_kdp": (8.0, True),
                          "paper_kdv": (0.25, True)},
    # "no PD gains perform satisfactorily": the NN strictly better than the best PD point
    "nn-beats-best-pd": {"max_ratio": (1.0, False)},
    # "damped out": NN / rigid at most a half
    "nn-damps-vs-rigid": {"max_ratio": (0.5, True)},
}

V = 2.0 ** -13        # m, a vibration level (exact in binary)
E = 2.0 ** -6         # rad, the zero-gain joint error


def test_the_thresholds_are_the_sentences():
    assert set(CLAIMS) == set(INTENT)
    for cid, keys in INTENT.items():
        for key, (threshold, _) in keys.items():
            assert float(CLAIMS[cid].thresholds[key]) == threshold, (cid, key)


def point(vib: float, err: float, status: str = "ok", noise: float = 0.0) -> PointMetrics:
    """A reference run's measures; ``noise`` (m) its reading-noise floor (0: no noise, so a
    comparison is never within the noise)."""
    return PointMetrics(status, "" if status == "ok" else "synthetic", math.nan, math.nan,
                        vib, noise, err, 8.0, 0.1, "k")


def result(grid: dict[tuple[float, float], tuple[str, float, float]], nn: PointMetrics,
           rigid: PointMetrics, tol: float = 1.5) -> SweepResult:
    """A sweep result from ``grid[(kdp, kdv)] = (status, vibration m, joint error rad)``."""
    rows = [{"kdp": p, "kdv": v, "status": s, "reason": "", "vibration_m": vib,
             "residual_m2_m": math.nan, "residual_m3_m": math.nan, "joint_error_rad": err,
             "stop_time_s": 8.0, "wall_time_s": 0.1, "key": "k"}
            for (p, v), (s, vib, err) in grid.items()]
    kdp = sorted({p for p, _ in grid})
    kdv = sorted({v for _, v in grid})
    return SweepResult("T1-fast", np.array(kdp), np.array(kdv), pd.DataFrame(rows), nn, rigid,
                       tol)


def verdicts(r: SweepResult) -> dict[str, str]:
    return {v.id: v.verdict for v in evaluate_sweep_claims(r)}


# --- pd-gains-unstable --------------------------------------------------------------------

GAINS = (0.0, 1.0, 2.0, 3.0, 4.0)


def unstable_grid(islands: int = 1, growth: float = 2.0, up_set: int = 9
                  ) -> dict[tuple[float, float], tuple[str, float, float]]:
    """A 5 x 5 grid: unstable where kdp + kdv >= 5 (ten points; ``up_set`` = 9 leaves out the
    smallest, (1, 4), which keeps the region closed upwards), plus ``islands`` unstable
    points below it (at kdv = 0, with stable points above them). The stable points' joint
    error grows to ``growth`` x the zero-gain error."""
    grid = {}
    region = sorted(((p, v) for p in GAINS for v in GAINS if p + v >= 5), key=lambda x: x[0])
    region = region[len(region) - up_set:]
    island = [(g, 0.0) for g in GAINS[1:1 + islands]]
    for p in GAINS:
        for v in GAINS:
            if (p, v) in region or (p, v) in island:
                grid[(p, v)] = ("unstable", math.nan, 1.0)
            else:
                grid[(p, v)] = ("ok", V, E)
    grid[(0.0, 4.0)] = ("ok", V, growth * E)
    return grid


def monotone_fraction(grid) -> float:
    """The fraction of unstable points with only unstable points at larger gains, counted
    here independently of the evaluator."""
    bad = [k for k, x in grid.items() if x[0] == "unstable"]
    good = sum(all(grid[(p, v)][0] == "unstable" for (p, v) in grid if p >= bp and v >= bv)
               for bp, bv in bad)
    return good / len(bad)


RIGID, NN = point(V, E), point(V / 4, E)


@pytest.mark.parametrize("islands, up_set, fraction, expected", [
    (0, 10, 1.0, "pass"),      # a clean boundary
    (1, 9, 0.9, "pass"),       # exactly 9 of 10 monotone: the threshold itself
    (2, 9, 9 / 11, "fail"),    # 9 of 11
    (3, 9, 9 / 12, "fail"),    # 9 of 12
])
def test_instability_sets_in_as_the_gains_grow(islands, up_set, fraction, expected):
    grid = unstable_grid(islands=islands, up_set=up_set)
    assert monotone_fraction(grid) == fraction
    assert verdicts(result(grid, NN, RIGID))["pd-gains-unstable"] == expected


@pytest.mark.parametrize("growth, expected", [(3.0, "pass"), (1.5, "pass"),
                                              (1.5 - 2 ** -20, "fail"), (1.0, "fail")])
def test_joint_errors_grow_significantly(growth, expected):
    r = result(unstable_grid(islands=0, up_set=10, growth=growth), NN, RIGID)
    v = {c.id: c for c in evaluate_sweep_claims(r)}["pd-gains-unstable"]
    assert v.value == growth
    assert v.verdict == expected


def test_no_instability_fails_and_no_stable_point_is_not_applicable():
    calm = {(p, v): ("ok", V, 3 * E) for p in GAINS for v in GAINS}
    calm[(0.0, 0.0)] = ("ok", V, E)
    assert verdicts(result(calm, NN, RIGID))["pd-gains-unstable"] == "fail"
    wild = {(p, v): ("unstable", math.nan, 1.0) for p in GAINS for v in GAINS}
    assert verdicts(result(wild, NN, RIGID))["pd-gains-unstable"] == "n/a"


# --- nn-beats-best-pd, nn-damps-vs-rigid ----------------------------------------------------

def pd_grid(best: float) -> dict[tuple[float, float], tuple[str, float, float]]:
    """Stable PD points; the best one (within tracking) vibrates ``best`` m; a point that
    vibrates less but tracks 3x worse than rigid is not eligible."""
    grid = {(p, v): ("ok", 2 * V, E) for p in (0.0, 1.0, 2.0) for v in (0.0, 1.0)}
    grid[(1.0, 1.0)] = ("ok", best, 1.25 * E)
    grid[(2.0, 1.0)] = ("ok", best / 8, 3 * E)        # beyond 1.5x rigid's error
    grid[(2.0, 0.0)] = ("unstable", math.nan, 1.0)
    return grid


@pytest.mark.parametrize("nn_vib, expected", [
    (V / 4, "pass"),            # ratio 0.25
    (V * (1 - 2 ** -20), "pass"),
    (V, "fail"),                # ratio exactly 1: not better
    (2 * V, "fail"),
])
def test_nn_beats_the_best_pd_point(nn_vib, expected):
    v = {c.id: c for c in evaluate_sweep_claims(result(pd_grid(V), point(nn_vib, E), RIGID))}
    assert v["nn-beats-best-pd"].value == nn_vib / V
    assert v["nn-beats-best-pd"].verdict == expected


def test_nn_must_track_and_be_stable_to_beat_pd():
    grid = pd_grid(V)
    r = result(grid, point(V / 4, 1.5 * E), RIGID)           # at the tolerance: allowed
    assert verdicts(r)["nn-beats-best-pd"] == "pass"
    r = result(grid, point(V / 4, 1.5 * E * (1 + 2 ** -20)), RIGID)
    assert verdicts(r)["nn-beats-best-pd"] == "fail"
    r = result(grid, point(math.nan, 1.0, "unstable"), RIGID)
    assert verdicts(r)["nn-beats-best-pd"] == "fail"
    none = {(0.0, 0.0): ("unstable", math.nan, 1.0)}
    assert verdicts(result(none, point(V / 4, E), RIGID))["nn-beats-best-pd"] == "n/a"


@pytest.mark.parametrize("nn_vib, expected", [
    (V / 8, "pass"), (V / 2, "pass"),  # ratio exactly 0.5: "at most a half"
    (V / 2 * (1 + 2 ** -20), "fail"), (V, "fail")])
def test_nn_damps_against_rigid(nn_vib, expected):
    v = {c.id: c for c in evaluate_sweep_claims(result(pd_grid(V), point(nn_vib, E), RIGID))}
    assert v["nn-damps-vs-rigid"].value == nn_vib / V
    assert v["nn-damps-vs-rigid"].verdict == expected


def test_unstable_nn_fails_and_unstable_rigid_is_not_applicable():
    grid = pd_grid(V)
    assert verdicts(result(grid, point(math.nan, 1.0, "unstable"), RIGID))[
        "nn-damps-vs-rigid"] == "fail"
    assert verdicts(result(grid, NN, point(math.nan, 1.0, "unstable")))[
        "nn-damps-vs-rigid"] == "n/a"


# --- the paper's gain scale (revised, issue 13) ---------------------------------------------

@pytest.mark.parametrize("kdv_unstable, expected", [
    (2.5, "pass"),                  # exactly 10 x 0.25: within the box
    (2.5 * (1 + 2 ** -20), "fail"),  # just beyond it
    (4.0, "fail"),
])
def test_instability_must_be_within_the_papers_gain_scale(kdv_unstable, expected):
    """Unstable only at K_dv >= ``kdv_unstable`` (a clean, monotone boundary, the joint error
    doubled): the claim holds only if that boundary lies within 10 x the paper's K_dv."""
    kdv = (0.0, 1.0, 2.0, kdv_unstable, 8.0)
    grid = {(p, v): ("unstable", math.nan, 1.0) if v >= kdv_unstable else ("ok", V, E)
            for p in GAINS for v in kdv}
    grid[(0.0, 2.0)] = ("ok", V, 2 * E)
    assert verdicts(result(grid, NN, RIGID))["pd-gains-unstable"] == expected


def test_instability_beyond_the_papers_kdp_scale_fails():
    kdp = (0.0, 10.0, 40.0, 80.0 * (1 + 2 ** -20), 160.0)
    grid = {(p, v): ("unstable", math.nan, 1.0) if p > 80.0 else ("ok", V, E)
            for p in kdp for v in GAINS[:2]}
    grid[(40.0, 0.0)] = ("ok", V, 2 * E)
    assert verdicts(result(grid, NN, RIGID))["pd-gains-unstable"] == "fail"
    grid[(80.0, 0.0)] = ("unstable", math.nan, 1.0)
    grid[(80.0, 1.0)] = ("unstable", math.nan, 1.0)
    assert verdicts(result(grid, NN, RIGID))["pd-gains-unstable"] == "pass"


# --- within the noise -----------------------------------------------------------------------

def test_nn_comparisons_within_the_noise_are_inconclusive():
    """Both runs below NOISE_MULTIPLE x the noise floor: neither NN comparison is decided;
    the same ratio above the noise is."""
    from repro.analysis.claims import NOISE_MULTIPLE

    grid = pd_grid(V)
    # vibration V, noise floor V: raw level sqrt(2) V < 3 x floor
    quiet = point(V / 4, E, noise=V)
    v = verdicts(result(grid, quiet, RIGID))
    assert v["nn-beats-best-pd"] == v["nn-damps-vs-rigid"] == "inconclusive"
    # a floor small enough that the larger run rises above NOISE_MULTIPLE x it
    clear = point(V / 4, E, noise=V / (2 * NOISE_MULTIPLE))
    v = verdicts(result(grid, clear, RIGID))
    assert v["nn-beats-best-pd"] == v["nn-damps-vs-rigid"] == "pass"
