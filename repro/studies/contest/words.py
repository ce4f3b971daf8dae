"""The contest in words: the lines ``repro contest`` prints (each number named by its metric,
each reading with its interval), and runs of the experiments placed on its axes."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from repro.analysis.metric_registry import metric, value_text
from repro.analysis.metric_registry import name as metric_name
from repro.model.params import ParamsError
from repro.runs.executors import Executor, run_points
from repro.runs.store import RunStore
from repro.studies.contest.motions import motion_lines, robustness_lines
from repro.studies.contest.points import ERROR_METRIC, VIBRATION_METRIC, measure
from repro.studies.contest.result import CARRY_OVER
from repro.studies.contest.search import point_text
from repro.studies.contest.verdicts import claim_counts

if TYPE_CHECKING:
    from repro.studies.contest.result import ContestResult


def interval_text(row: Mapping[str, Any], col: str) -> str:
    """``0.42 [0.38-0.47]`` of a table's ``<col>``, ``<col>_lo`` and ``<col>_hi``."""
    v, lo, hi = row.get(col, math.nan), row.get(f"{col}_lo", math.nan), row.get(f"{col}_hi",
                                                                               math.nan)
    if not math.isfinite(v):
        return "nan"
    return f"{v:.2f} [{lo:.2f}-{hi:.2f}]"


def shown_point(row: Mapping[str, Any]) -> str:
    """A table row's point for people: its values by their symbols (``K_dp=4860, K_dv=0``,
    :func:`repro.studies.contest.search.point_text`), else its run label (the NN's calibrated
    point, which has no values of its own)."""
    values, label = row.get("values"), row.get("point")
    return (point_text(values) if isinstance(values, str) else "") or (
        label if isinstance(label, str) else "")


def _ratio_text(row: Mapping[str, Any]) -> str:
    if not row.get("point") or not math.isfinite(row.get("vibration_ratio", math.nan)):
        return "no stable point within the budget"
    marks = [m for m, on in (("at the edge", row.get("at_edge")),
                             ("outside the budget", not row.get("within_budget")),
                             ("not converged", not row.get("converged", True))) if on]
    member = f" (a {row['member']} point)" if row.get("member") else ""
    return (f"{metric_name('vibration_ratio')} {interval_text(row, 'vibration_ratio')} at "
            f"{shown_point(row)}{member}, {metric_name('error_ratio')} "
            f"{interval_text(row, 'error_ratio')}"
            + (f" ({', '.join(marks)})" if marks else ""))


def budget_text(b: float, rigid_error: float) -> str:
    """A budget in words with its value: ``budget 1.5x rigid's <dynamic error> = 1.22 mrad``
    (``rigid_error`` in rad: rigid-body control's dynamic error in the condition)."""
    m = metric("dynamic_error")
    v = m.factor * b * rigid_error
    text = f"{v:.2f}" if math.isfinite(v) else "nan"
    return f"budget {b:g}x rigid's {m.name} = {text} {m.shown}"


def carry_over_lines(transfer: pd.DataFrame) -> list[str]:
    """Per damper and budget: in how many of its transfers to another condition its tuned
    point carries over (:data:`repro.studies.contest.run.CARRY_OVER`)."""
    if transfer is None or transfer.empty:
        return []
    moved = transfer[transfer.tuned_in != transfer.run_in]
    out = []
    for (d, b), grp in moved.groupby(["damper", "budget"], sort=False):
        out.append(f"{d} tuned at {b:g}x carries over in {int(grp.carries_over.sum())} of "
                   f"{len(grp)} transfers (stable and within the budget there, vibration at "
                   f"most {1 / CARRY_OVER:.2f}x its own reading there)")
    return out


def summary_lines(readings: pd.DataFrame, transfer: pd.DataFrame,
                  claims: pd.DataFrame, motions: pd.DataFrame | None = None,
                  robustness: pd.DataFrame | None = None) -> list[str]:
    """The contest's findings: per condition and budget each damper's held-out vibration ratio
    to rigid-body control (:data:`VIBRATION_METRIC`) and its error ratio, with their
    intervals; the transfer; the claims' counts."""
    lines = [f"{metric_name('vibration_ratio')} = {VIBRATION_METRIC} / rigid-body control's "
             f"in the same condition, realisation by realisation", f"{metric_name('error_ratio')}"
             f" = {ERROR_METRIC} / rigid-body control's in the same condition",
             "each: the median over the held-out realisations [its 90 % interval]"]
    for (cond, b), grp in readings.groupby(["condition", "budget"], sort=False):
        r0 = grp.iloc[0]
        lines.append(f"[{cond}] {budget_text(b, r0.rigid_error_rad)} (rigid: "
                     f"{value_text('dynamic_error', r0.rigid_error_rad, 2)}; "
                     f"{value_text('residual_vibration', r0.rigid_vibration_m)}):")
        for row in grp.to_dict("records"):
            lines.append(f"  {row['damper']:<16} {_ratio_text(row)}")
            if row.get("beats_bound"):
                lines.append(f"  {'':<16} flagged: {row['beats_bound']}")
    moved = (transfer[transfer.tuned_in != transfer.run_in] if transfer is not None
             and not transfer.empty else pd.DataFrame())
    if not moved.empty:  # one condition: nothing moved, no header
        lines.append(f"transfer ({metric_name('vibration_ratio')} in the condition run, the "
                     f"damper's own reading there in brackets; * = outside the budget there):")
        for row in moved.to_dict("records"):
            mark = "" if row["within_budget"] else " *"
            lines.append(f"  {row['damper']} @ {row['budget']:g}x tuned in {row['tuned_in']} "
                         f"({shown_point(row)}), run in {row['run_in']}: "
                         f"{row['vibration_ratio']:.2f}{mark} [{row['own_vibration_ratio']:.2f}]")
    lines += carry_over_lines(transfer)
    lines += motion_lines(motions if motions is not None else pd.DataFrame())
    lines += robustness_lines(robustness if robustness is not None else pd.DataFrame())
    for row in claim_counts(claims).to_dict("records"):
        lines.append(f"claim {row['claim']} (NN {row['nn']}, budget {row['budget']:g}x): holds "
                     f"in {row['holds']} of {row['conditions']} conditions, fails in "
                     f"{row['fails']}, ties in {row['ties']}"
                     + (f", cannot be judged in {row['undecided']}" if row["undecided"] else ""))
    return lines


def convergence_lines(convergence: pd.DataFrame) -> list[str]:
    """The convergence check in one line or two: readings moved beyond their interval and
    verdicts changed by one more round at doubled effort."""
    if convergence is None or convergence.empty:
        return ["convergence check: not run"]
    r = convergence[convergence.kind == "reading"]
    v = convergence[convergence.kind == "verdict"]
    moved = r[r.moved.astype(bool)]
    changed = v[v.moved.astype(bool)]
    out = [f"convergence check (one more round at doubled effort): {len(moved)} of {len(r)} "
           f"readings moved beyond their interval, {len(changed)} of {len(v)} verdicts changed"]
    for row in moved.itertuples():
        out.append(f"  moved: [{row.condition}] {row.damper} at {row.budget:g}x "
                   f"{row.search_value:.2f} [{row.search_lo:.2f}-{row.search_hi:.2f}] -> "
                   f"{row.check_value:.2f} ({row.check_point})")
    for row in changed.itertuples():
        out.append(f"  changed: [{row.condition}] {row.claim} (NN {row.nn}, {row.budget:g}x) "
                   f"{row.search_verdict} -> {row.check_verdict}")
    return out


@dataclass(frozen=True)
class AddedRun:
    """An experiment's run named by ``--add EXPERIMENT:LABEL``, with the contest's condition
    it is read in."""

    name: str
    experiment: Any  # repro.runs.experiment.Experiment
    run: Any         # its RunSpec
    condition: Any   # the matching Condition


def resolve_added(names: Sequence[str], conditions: Sequence[Any]) -> list[AddedRun]:
    """``--add`` names resolved against the contest's ``conditions`` (cheap: files only), so
    that a bad one is refused before the contest runs: a one-line :class:`ParamsError` for a
    name without ``EXPERIMENT:LABEL``, an empty part, a name given twice, an unknown
    experiment or label, or a run no condition matches (trajectory, duration and
    computed-torque gains)."""
    from repro.runs.experiment import load_experiment

    out: list[AddedRun] = []
    for name in names:
        exp_name, sep, label = name.rpartition(":")
        if not sep or not exp_name or not label:
            raise ParamsError(f"--add {name!r}: expected EXPERIMENT:LABEL (e.g. fig8:nn)")
        if name in [a.name for a in out]:
            raise ParamsError(f"--add {name}: given twice")
        try:
            exp = load_experiment(exp_name)
        except ParamsError as err:
            raise ParamsError(f"--add {name}: {err}") from None
        try:
            spec = exp.run(label)
        except KeyError:
            raise ParamsError(f"--add {name}: experiment {exp.name} has no run labelled "
                              f"{label!r}") from None
        c = exp.params.controller
        match = [cond for cond in conditions
                 if cond.trajectory == spec.trajectory and cond.duration == spec.duration
                 and np.array_equal(cond.params.controller.kp, c.kp)
                 and np.array_equal(cond.params.controller.kv, c.kv)]
        if not match:
            raise ParamsError(f"--add {name}: no condition of the contest has its trajectory "
                              f"({spec.trajectory}), duration ({spec.duration:g} s) and "
                              f"computed-torque gains")
        out.append(AddedRun(name, exp, spec, match[0]))
    return out


def place_runs(result: ContestResult, names: Sequence[str], store: RunStore,
               executor: Executor | None = None) -> pd.DataFrame:
    """Experiments' runs named ``EXPERIMENT:LABEL`` placed on the contest's axes (``repro
    contest --add``): each run (computed if it is not stored) is read in the condition with
    the same trajectory, duration and computed-torque gains, as the contest reads its points:
    vibration and error over that condition's rigid-body control (on the realisation with the
    same sensor-noise seed, else its median over the search's realisations), and whether it is
    within each budget. A one-line :class:`ParamsError` if a name is bad or no condition
    matches (:func:`resolve_added`, which the command calls before the contest runs)."""
    from repro.runs.experiment import run_config, stored_signs

    rows = []
    for added in resolve_added(names, result.spec.conditions):
        name, cond = added.name, added.condition
        report = run_points({name: run_config(added.experiment, added.run,
                                              stored_signs(store))}, store, executor)
        report.raise_if_lost("run")
        run = report.runs[name]
        m = measure(run)
        v0, e0, paired = _rigid_for(result.rigid[cond.name], run)
        row = {"run": name, "condition": cond.name, "status": m.status,
               "vibration_m": m.vibration, "dynamic_error_rad": m.error,
               "vibration_ratio": m.vibration / v0, "error_ratio": m.error / e0,
               "paired": paired}
        for b in result.spec.budgets:
            row[f"within_{b:g}x"] = bool(m.status == "ok" and m.error <= b * e0)
        rows.append(row)
    return pd.DataFrame(rows)


def _sensor_seed(run: Any) -> Any:
    return run.config.get("params", {}).get("sensors", {}).get("seed")


def _rigid_for(rigid: Any, run: Any) -> tuple[float, float, bool]:
    """Rigid-body control's vibration and error to read a placed run against: its realisation
    with the same sensor-noise seed where the search ran one (paired), else the median over
    the search's realisations."""
    for r, v, e in zip(rigid.runs, rigid.vibrations, rigid.errors, strict=True):
        if _sensor_seed(r) == _sensor_seed(run):
            return float(v), float(e), True
    return rigid.vibration, rigid.error, False


def placed_lines(placed: pd.DataFrame) -> list[str]:
    """One line per placed run: its condition, its ratios and the budgets it is within."""
    out = []
    for row in placed.to_dict("records"):
        within = [k[len("within_"):] for k, v in row.items() if k.startswith("within_") and v]
        out.append(f"{row['run']} in [{row['condition']}]: {row['status']}, "
                   f"{value_text('vibration_ratio', row['vibration_ratio'], 2)}, "
                   f"{value_text('error_ratio', row['error_ratio'], 2)} "
                   f"(within {', '.join(within) if within else 'no'} budget)")
    return out
