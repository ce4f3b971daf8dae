"""The claims that compare dampers, judged per condition and budget on paired, held-out
realisations (issue 32 item 2).

For each claim, condition, budget and NN point (its tuned reading, its calibrated point) the
claim's statistic is measured realisation by realisation, the NN's run i against its
reference's run i (rigid-body control, or the PD's reading at the same budget, on the same
held-out realisation: the same sensor noise), with the claim's own criterion, window and
threshold from ``experiments/claims.toml``. The verdict is that of the statistic's median's
interval (:func:`repro.analysis.intervals.judge`): "holds" when the whole interval satisfies
the threshold, "fails" when the whole interval violates it, "tie" otherwise; "tie" too when the
compared vibrations are within the reading noise (:data:`repro.analysis.claims.NOISE_MULTIPLE`).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from repro.analysis.claims import (
    NOISE_MULTIPLE,
    Claim,
    GridClaim,
    evaluate_claim,
    grid_noise_level,
    load_claims,
)
from repro.analysis.intervals import FAILS, HOLDS, TIE, Interval, judge, median_interval
from repro.analysis.metrics import reading_noise_rms
from repro.studies.contest.points import Point

if TYPE_CHECKING:
    from repro.studies.contest.result import ContestResult

#: The claims file's just-visible scale (experiments/claims.toml's header): a change of an RMS
#: amplitude by less than 20 % is hard to see on a plotted time series. A reduction is counted
#: in words only where the whole interval of the ratio is below it.
VISIBLE_REDUCTION = 0.8
#: The verdicts a contest claim can have.
VERDICTS = (HOLDS, FAILS, TIE, "n/a")


def _worst(op: str) -> float:
    return math.inf if op in ("<=", "<") else -math.inf


def metric_claim_values(claim: Claim, nn: Point, ref: Point) -> tuple[np.ndarray, int]:
    """The claim's statistic on each paired realisation (the worst signal where every signal
    must satisfy it, the best where one must), and how many realisations the noise decided."""
    worst = _worst(claim.op)
    out, noisy = [], 0
    for run, ref_run in zip(nn.runs, ref.runs, strict=True):
        labels = {claim.run: run}
        for lb in (claim.reference, claim.band_reference):
            if lb:
                labels[lb] = ref_run
        res = evaluate_claim(claim, {claim.experiment: labels})
        noisy += res.verdict == "inconclusive"
        if res.values:
            vals = list(res.values.values())
            pick = max if (worst > 0) == (claim.combine == "all") else min
            out.append(float(pick(vals)))
        elif res.verdict in ("pass", "fail"):   # unstable: the claim's own rule decides
            out.append(worst if res.verdict == "fail" else -worst)
        else:
            out.append(math.nan)
    return np.array(out, dtype=float), noisy


def grid_claim_values(nn: Point, ref: Point) -> np.ndarray:
    """NN vibration / reference's, realisation by realisation (inf where the NN's run did not
    end "ok": no damping)."""
    v = np.where([s == "ok" for s in nn.statuses], nn.vibrations, np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(ref.vibrations > 0, v / ref.vibrations, np.inf)


def judge_pair(claim: Claim | GridClaim, nn: Point, ref: Point, against: str
               ) -> tuple[str, Interval, str, str, float]:
    """(verdict, interval of the statistic's median, op, note, threshold) of one claim on an
    NN point and its reference, paired over their realisations."""
    if not ref.stable:
        return "n/a", median_interval([]), "", f"{against} reference not stable", math.nan
    if isinstance(claim, GridClaim):
        op, thr = ("<" if against == "pd" else "<="), claim.thresholds["max_ratio"]
        iv = median_interval(grid_claim_values(nn, ref))
        floor = reading_noise_rms(nn.runs[0].config)
        level = grid_noise_level((np.nanmedian(nn.vibrations), ref.vibration), floor)
        if level < NOISE_MULTIPLE:
            return TIE, iv, op, f"within the noise ({level:.2f} x floor)", thr
        return judge(iv, op, thr), iv, op, "", thr
    values, noisy = metric_claim_values(claim, nn, ref)
    iv = median_interval(values)
    if noisy * 2 > len(values):
        return TIE, iv, claim.op, (f"within the noise in {noisy} of {len(values)} "
                                   f"realisations"), claim.threshold
    if iv.n == 0:
        return "n/a", iv, claim.op, "metric not defined on this data", claim.threshold
    return judge(iv, claim.op, claim.threshold), iv, claim.op, "", claim.threshold


def judge_claims(result: ContestResult) -> pd.DataFrame:
    """Every claim of ``spec.claims`` judged in every condition at every budget, on the NN's
    tuned point (its held-out reading at the budget) and on its calibrated point, against
    rigid-body control or the PD's held-out reading at the same budget."""
    spec = result.spec
    if "nn" not in spec.dampers or not spec.claims:
        return pd.DataFrame()
    claims = {c.id: c for c in load_claims()}
    rows = []
    for cond in spec.conditions:
        rigid = result.rigid_holdout[cond.name]
        for b in spec.budgets:
            pd_point = result.read(cond.name, "pd", b) if "pd" in spec.dampers else None
            for which, nn in (("tuned", result.read(cond.name, "nn", b)),
                              ("calibrated", result.calibrated.get(cond.name))):
                for cid, against in spec.claims.items():
                    ref = rigid if against == "rigid" else pd_point
                    rows.append(_claim_row(claims.get(cid), cid, cond.name, b, which, nn, ref,
                                           against))
    return pd.DataFrame(rows)


def _claim_row(claim: Claim | GridClaim | None, cid: str, cond: str, b: float, which: str,
               nn: Point | None, ref: Point | None, against: str) -> dict[str, Any]:
    base = {"condition": cond, "budget": b, "nn": which, "claim": cid, "against": against,
            "nn_point": nn.label if nn else "", "reference": ref.label if ref else ""}
    empty = {"value": math.nan, "value_lo": math.nan, "value_hi": math.nan, "op": "",
             "threshold": math.nan, "realisations": 0, "coverage": math.nan}
    if claim is None:
        return {**base, **empty, "verdict": "n/a",
                "note": "no such claim in experiments/claims.toml"}
    if nn is None or ref is None:
        return {**base, **empty, "verdict": "n/a", "note": "no point within the budget"}
    verdict, iv, op, note, thr = judge_pair(claim, nn, ref, against)
    if which == "calibrated" and not (nn.stable and nn.error_ratio <= b):
        note = (note + "; " if note else "") + "outside the budget"
    return {**base, "verdict": verdict, "value": iv.median, "value_lo": iv.lo,
            "value_hi": iv.hi, "op": op, "threshold": thr, "realisations": iv.n,
            "coverage": iv.coverage, "note": note}


def claim_counts(claims: pd.DataFrame) -> pd.DataFrame:
    """Per claim, budget and NN point: in how many conditions it holds (k of n), fails, ties
    or cannot be judged."""
    if claims.empty:
        return claims
    g = claims.groupby(["claim", "budget", "nn"], sort=False)
    return g.verdict.agg(
        holds=lambda v: int((v == HOLDS).sum()), fails=lambda v: int((v == FAILS).sum()),
        ties=lambda v: int((v == TIE).sum()), undecided=lambda v: int((v == "n/a").sum()),
        conditions="size").reset_index()
