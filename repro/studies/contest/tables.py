"""The contest's tables (SI units, one CSV each under the data directory), written atomically
and read back for the report and the figure."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from repro.analysis.intervals import median_interval, paired_ratios
from repro.analysis.metric_registry import measure as measure_metric
from repro.control.registry import damper_kind, display_name
from repro.fileio import atomic_write_text
from repro.studies.contest.points import Point, pareto
from repro.studies.contest.search import point_text, search_points, values_column

if TYPE_CHECKING:
    from repro.runs.executors import ProgressState
    from repro.studies.contest.result import ContestResult

POINTS_TABLE = "contest_points.csv"
READINGS_TABLE = "contest_readings.csv"
TRANSFER_TABLE = "contest_transfer.csv"
CLAIMS_TABLE = "contest_claims.csv"
GRIDS_TABLE = "contest_grids.csv"
MOTIONS_TABLE = "contest_motions.csv"
ROBUSTNESS_TABLE = "contest_robustness.csv"
CONVERGENCE_TABLE = "contest_convergence.csv"
ADDED_TABLE = "contest_added.csv"
#: Every table :func:`write_contest_tables` writes, by the name :func:`read_contest_tables`
#: gives it.
TABLES = {"points": POINTS_TABLE, "grids": GRIDS_TABLE, "readings": READINGS_TABLE,
          "transfer": TRANSFER_TABLE, "claims": CLAIMS_TABLE, "motions": MOTIONS_TABLE,
          "robustness": ROBUSTNESS_TABLE, "convergence": CONVERGENCE_TABLE}

#: What bounds what (issue 32 item 3): a damper beaten, with its paired interval clear of 1,
#: by a contender it bounds is flagged in the readings, with the reason the bound can be
#: beaten there.
BOUNDS = {
    "sof": ("pd", "the best static gain on the same signal, searched over its linear-optimal "
                  "gains and the PD's own points: a PD below it is a held-out reading below a "
                  "search's, the winner's curse of a search on few realisations"),
    "lqg": ("pd", "sof", "nn", "optimal only on its design model: the rest pose linearised, "
                               "Gaussian noise, the motion's excitation as white forces; "
                               "the loop moves away from that pose, and its excitation "
                               "follows the motion (the NN also adapts online)"),
    "lqr": ("pd", "sof", "nn", "lqg", "optimal only on the rest pose's linear model, and "
                                      "its reference is initial-rest, not the high-pass"),
}


def _bounded_by(damper: str) -> list[tuple[str, str]]:
    return [(b, spec[-1]) for b, spec in BOUNDS.items() if damper in spec[:-1]]


def _values_text(p: Point | None) -> str:
    return values_column(p.values) if p else ""


def _interval_columns(p: Point | None, prefix: str = "") -> dict[str, float]:
    out = {}
    for what, col in (("vibration_ratio", "vibration_ratio"), ("error_ratio", "error_ratio"),
                      ("vibration", "vibration_m"), ("error", "dynamic_error_rad")):
        iv = p.interval(what) if p is not None and p.stable else None
        stem, unit = (col.rsplit("_", 1) if col.endswith(("_m", "_rad")) else (col, ""))
        tail = f"_{unit}" if unit else ""
        out[f"{prefix}{col}"] = iv.median if iv else math.nan
        out[f"{prefix}{stem}_lo{tail}"] = iv.lo if iv else math.nan
        out[f"{prefix}{stem}_hi{tail}"] = iv.hi if iv else math.nan
    return out


def points_table(result: ContestResult) -> pd.DataFrame:
    """One row per searched point of every damper in every condition (its own points, on the
    search's realisations: medians and intervals), whether it is on its damper's front, plus
    rigid-body control and the NN's calibrated point (held out)."""
    rows = []

    def row(p: Point, on_front: bool, role: str) -> dict[str, Any]:
        return {"condition": p.condition, "damper": display_name(p.damper), "role": role,
                "label": p.label, "point": point_text(p.values), "values": _values_text(p),
                "realisations": p.seeds,
                "stable_seeds": p.stable_seeds, "stable": p.stable, **_interval_columns(p),
                "on_front": on_front}

    for (_, d), pts in result.points.items():
        front = {p.label for p in pareto(pts)}
        rows += [row(p, p.label in front, "grid") for p in pts if p.damper == d]
    rows += [row(p, False, "rigid") for p in result.rigid.values()]
    rows += [row(p, False, "calibrated") for p in result.calibrated.values()]
    return pd.DataFrame(rows)


def grids_table(result: ContestResult) -> pd.DataFrame:
    """Each damper's search in each condition: per tunable its grid values, the extension
    steps the rule took and whether instability bounded it (False: the cap was reached while
    stable); per damper its evaluations (points, runs), refinement rounds, the last round's
    largest change of a reading, converged or not, and the convergence check's change."""
    rows = []
    for (cname, d), axis in result.axes.items():
        kind = damper_kind(d)
        n = len(search_points(kind, axis))
        for t in kind.tunables or [None]:
            rows.append({
                "condition": cname, "damper": display_name(d), "parameter": t.key if t else "",
                "symbol": t.symbol if t else "", "unit": t.unit if t else "",
                "declared": (f"{t.low:g} .. {t.high:g}" + (" and 0" if t.zero else ""))
                if t else "",
                "values": " ".join(f"{v:g}" for v in axis.values[t.key]) if t else "",
                "extensions": axis.extensions[t.key] if t else 0,
                "bounded_by_instability": axis.bounded[t.key] if t else False,
                "evaluations": n, "runs": n * result.spec.realisations,
                "refined": len(axis.refined), "rounds": axis.rounds,
                "last_change": axis.last_change, "converged": axis.converged,
                "check_change": axis.check_change, "check_moved": axis.check_moved})
    return pd.DataFrame(rows)


def beats_bound(result: ContestResult, cond: str, damper: str, b: float) -> str:
    """The bounds ``damper``'s held-out reading beats at ``b`` (paired over the held-out
    realisations, the whole interval of the ratio below 1), with the reason; empty if none."""
    p = result.read(cond, damper, b)
    if p is None or not p.stable:
        return ""
    out = []
    for bound, why in _bounded_by(damper):
        q = result.read(cond, bound, b)
        if q is None or not q.stable:
            continue
        iv = median_interval(paired_ratios(p.vibrations, q.vibrations))
        if iv.hi < 1.0:
            out.append(f"beats {bound} ({iv.text()}): {why}")
    return "; ".join(out)


#: The windows read beside the whole-run dynamic error (issue 32 item 4), so that "tracks
#: worse" and "moves the arm to damp the base" can be told apart: metrics of the registry,
#: each a median over the held-out realisations of the ratio to rigid-body control's.
WINDOWS = ("motion_vibration", "post_motion_error", "endpoint_error")


def window_ratios(p: Point | None, rigid: Point,
                  memo: dict[tuple[str, str], float] | None = None) -> dict[str, float]:
    """``<metric>_ratio`` of each of :data:`WINDOWS`: the median over ``p``'s realisations of
    its metric over rigid-body control's on the same realisation (NaN if ``p`` is unstable).
    ``memo``: the metrics already measured, by (metric, run file), kept across calls (rigid's
    runs are read against every damper at every budget)."""
    memo = {} if memo is None else memo

    def measured(key: str, run: Any) -> float:
        k = (key, str(run.path))
        if k not in memo:
            memo[k] = measure_metric(key, run)
        return memo[k]

    out = {}
    for key in WINDOWS:
        if p is None or not p.stable or p.realisations != rigid.realisations:
            out[f"{key}_ratio"] = math.nan
            continue
        mine = [measured(key, r) for r in p.runs]
        theirs = [measured(key, r) for r in rigid.runs]
        out[f"{key}_ratio"] = float(np.median(paired_ratios(mine, theirs)))
    return out


def _reading_row(result: ContestResult, cond: str, b: float, name: str, p: Point | None,
                 search: Point | None, axis: Any,
                 memo: dict[tuple[str, str], float]) -> dict[str, Any]:
    r0 = result.rigid_holdout[cond]
    ok = p is not None and p.stable
    ie = p.interval("error_ratio") if ok else None
    return {
        "condition": cond, "budget": b, "damper": display_name(name),
        "point": p.label if p else "",
        "member": p.damper if p is not None and p.damper != name.split(" ")[0] else "",
        "values": _values_text(p), "realisations": p.seeds if p else 0,
        **_interval_columns(p if ok else None),
        "search_vibration_ratio": search.vibration_ratio if search else math.nan,
        "within_budget": bool(ok and p.error_ratio <= b),
        "at_edge": bool(ok and ie.lo <= b <= ie.hi),
        "evaluations": len(search_points(damper_kind(name), axis)) if axis else 0,
        "rounds": axis.rounds if axis else 0, "converged": bool(axis.converged) if axis else True,
        "beats_bound": beats_bound(result, cond, name, b) if axis else "",
        **window_ratios(p, r0, memo),
        "residual_window_s": float(r0.runs[0].end_time - r0.runs[0].motion_time)
        if r0.runs else math.nan,
        "rigid_vibration_m": r0.vibration, "rigid_error_rad": r0.error}


def readings_table(result: ContestResult,
                   progress: Callable[[ProgressState], None] | None = None) -> pd.DataFrame:
    """Each damper (and the NN's calibrated point) read at each budget in each condition: the
    point its search chose, its held-out median ratios with their intervals, whether it is
    within the budget (median error) and at its edge (the budget inside the error's interval),
    the search's effort and convergence, and the bounds it beats. ``progress``: the study's,
    told of the rows as their windows' metrics are read from the runs."""
    from repro.runs.executors import PhaseTicker

    spec = result.spec
    per = len(spec.dampers) + 1
    tick = PhaseTicker(progress, "reading the held-out runs' windows",
                       len(spec.conditions) * len(spec.budgets) * per)
    memo: dict[tuple[str, str], float] = {}
    rows: list[dict[str, Any]] = []
    for cond in spec.conditions:
        for b in spec.budgets:
            for d in spec.dampers:
                tick(len(rows))
                rows.append(_reading_row(result, cond.name, b, d, result.read(cond.name, d, b),
                                         result.chosen.get((cond.name, d, b)),
                                         result.axes[(cond.name, d)], memo))
            if cond.name in result.calibrated:
                rows.append(_reading_row(result, cond.name, b, "nn (calibrated)",
                                         result.calibrated[cond.name], None, None, memo))
    return pd.DataFrame(rows)


def convergence_table(result: ContestResult) -> pd.DataFrame:
    """The convergence check (issue 32): per condition, damper and budget the search's reading
    and the one after one more round at doubled effort, both held out, whether the check's
    moved beyond the search's interval; and per claim whether its verdict changed."""
    from repro.studies.contest.verdicts import judge_claims

    if not result.check_held:
        return pd.DataFrame()
    rows = []
    for (c, d, b), p in result.held.items():
        q = result.check_held.get((c, d, b), p)
        iv = p.interval("vibration_ratio")
        rows.append({"kind": "reading", "condition": c, "damper": display_name(d), "budget": b,
                     "nn": "", "claim": "", "search_point": p.label, "check_point": q.label,
                     "search_value": iv.median, "search_lo": iv.lo, "search_hi": iv.hi,
                     "check_value": q.vibration_ratio,
                     "moved": bool(not iv.contains(q.vibration_ratio))
                     if p.stable and q.stable else p.stable != q.stable,
                     "search_verdict": "", "check_verdict": ""})
    checked = dataclasses.replace(result, held={**result.held, **result.check_held})
    after = judge_claims(checked)
    if len(after):
        for r0, r1 in zip(result.claims.to_dict("records"), after.to_dict("records"),
                          strict=True):
            rows.append({"kind": "verdict", "condition": r0["condition"], "damper": "nn",
                         "budget": r0["budget"], "nn": r0["nn"], "claim": r0["claim"],
                         "search_point": r0["nn_point"], "check_point": r1["nn_point"],
                         "search_value": r0["value"], "search_lo": r0["value_lo"],
                         "search_hi": r0["value_hi"], "check_value": r1["value"],
                         "moved": r0["verdict"] != r1["verdict"],
                         "search_verdict": r0["verdict"], "check_verdict": r1["verdict"]})
    return pd.DataFrame(rows)


def write_contest_tables(result: ContestResult, data_dir: str | Path) -> list[Path]:
    """Every table of :data:`TABLES` under ``data_dir`` (SI units), written atomically; an
    empty one too (so no earlier contest's table is read as this one's)."""
    d = Path(data_dir)
    frames = {"points": points_table(result), "grids": grids_table(result),
              "readings": result.readings, "transfer": result.transfer,
              "claims": result.claims, "motions": result.motions,
              "robustness": result.robustness, "convergence": result.convergence}
    return [atomic_write_text(d / TABLES[k], frames[k].to_csv(index=False)) for k in TABLES]


def read_contest_tables(data_dir: str | Path) -> dict[str, pd.DataFrame]:
    """The tables :func:`write_contest_tables` wrote, by name (:data:`TABLES`);
    FileNotFoundError if one is missing."""
    d = Path(data_dir)
    out = {}
    for name, file in TABLES.items():
        try:
            # "n/a" is a verdict, not a missing value: only empty cells and "nan" are missing
            frame = pd.read_csv(d / file, keep_default_na=False, na_values=["", "nan", "NaN"])
        except pd.errors.EmptyDataError:
            out[name] = pd.DataFrame()
            continue
        for col in TEXT_COLUMNS & set(frame.columns):
            frame[col] = frame[col].astype(object).where(frame[col].notna(), "")
        out[name] = frame
    return out


#: The tables' text columns, read back as "" where empty.
TEXT_COLUMNS = {"note", "point", "values", "own_point", "member", "beats_bound", "nn_point",
                "reference", "claim", "nn", "search_verdict", "check_verdict", "op",
                "search_point", "check_point"}
