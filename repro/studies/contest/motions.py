"""Shape the motion, not only damp it (issue 26): in the conditions of ``motions_in``, every
motion variant run with rigid-body control and with each damper at the point its search reads
at the first budget (tuned once, then the motion shaped: what a user of a tuned damper does),
on the search's realisations; and the same on the Monte Carlo's perturbed plants."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from repro.analysis.intervals import median_interval, paired_ratios
from repro.analysis.metric_registry import name as metric_name
from repro.analysis.metric_registry import seeds_text, value_text
from repro.control.registry import damper_kind, display_name
from repro.studies.contest.points import Point
from repro.studies.contest.spec import Condition, Motion

if TYPE_CHECKING:
    from repro.studies.contest.result import ContestResult
    from repro.studies.contest.runner import Points

#: The condition's own motion, for reference, in the motions' tables.
DESIGNED = Motion("as designed", {}, "the condition's own motion, for reference")


def motion_condition(cond: Condition, motion: Motion) -> Condition:
    """``cond`` with its motion varied (its name ``<condition> / <motion>``)."""
    params = cond.params.replace(**motion.overrides) if motion.overrides else cond.params
    return Condition(name=f"{cond.name} / {motion.name}", trajectory=cond.trajectory,
                     duration=cond.duration, overrides={**cond.overrides, **motion.overrides},
                     params=params, why=motion.why,
                     deflection_reference=cond.deflection_reference)


Plan = list[tuple[Condition, Condition, str, Point | None]]


def _motion_plan(result: ContestResult, pts: Points
                 ) -> tuple[Plan, dict[str, dict[str, Any]]]:
    """The motion variants' runs: (base condition, varied condition, damper, its chosen point
    or None for rigid-body control) and their configs."""
    spec = result.spec
    b0, real = spec.budgets[0], spec.search_realisations
    plan: Plan = []
    configs: dict[str, dict[str, Any]] = {}
    if not spec.motions or not spec.motions_in:
        return plan, configs
    for name in spec.motions_in:
        base = spec.condition(name)
        for motion in (DESIGNED, *spec.motions):
            cond = motion_condition(base, motion)
            configs.update(pts.rigid_configs(cond, real))
            plan.append((base, cond, "none", None))
            for d in spec.dampers:
                p = result.chosen.get((base.name, d, b0))
                if p is not None:
                    plan.append((base, cond, d, p))
                    configs.update(pts.configs(cond, p.damper, p.values, real))
    return plan, configs


def motion_configs(result: ContestResult, pts: Points) -> dict[str, dict[str, Any]]:
    """The configs :func:`run_motions` runs (to hand to the workers ahead of it)."""
    return _motion_plan(result, pts)[1]


def run_motions(result: ContestResult, pts: Points) -> pd.DataFrame:
    """The motions table: per condition, motion and damper the move time, the vibration over
    the unshaped motion's rigid-body control (paired by realisation, median and interval) and
    the error over the same motion's rigid-body control (these are readings, not verdicts)."""
    spec = result.spec
    if not spec.motions or not spec.motions_in:
        return pd.DataFrame()
    b0, real = spec.budgets[0], spec.search_realisations
    plan, configs = _motion_plan(result, pts)
    pts.runner.ensure(configs)
    rows = []
    for base, cond, d, p in plan:
        q = pts.rigid(cond, real) if p is None else pts.point(cond, p.damper, p.values, real)
        r_base, r_here = result.rigid[base.name], pts.rigid(cond, real)
        iv = median_interval(paired_ratios(q.vibrations, r_base.vibrations))
        ok = q.stable and r_here.stable
        rows.append({
            "condition": base.name, "motion": cond.name[len(base.name) + 3:],
            "move_time_s": float(q.runs[0].motion_time), "damper": display_name(d),
            "point": "" if p is None else p.label, "realisations": q.seeds,
            "stable_seeds": q.stable_seeds,
            "vibration_m": q.vibration if q.stable else math.nan,
            "vibration_ratio": iv.median if q.stable else math.nan,
            "vibration_ratio_lo": iv.lo if q.stable else math.nan,
            "vibration_ratio_hi": iv.hi if q.stable else math.nan,
            "error_ratio": q.error_ratio if p is not None and ok else 1.0 if ok else math.nan,
            "within_budget": bool(ok and (p is None or q.error_ratio <= b0)),
            "budget": b0})
    return pd.DataFrame(rows)


def run_robustness(result: ContestResult, pts: Points) -> pd.DataFrame:
    """Issue 26 item 5: the motion variants and the dampers under the Monte Carlo's perturbed
    plants (``experiments/montecarlo.toml``'s draws, sample i the same as the Monte Carlo's):
    the shapers stay designed on the nominal modes (``trajectories.shaper_frequencies``) while
    the plant's modes shift, and each damper keeps its point tuned on the nominal plant. Only
    the dampers without a design-time plant model (the PD, the NN, a user's) run here: the
    bounds would be designed anew on each perturbed plant, which no shaper or tuned gain is.
    One realisation per plant (the plants are the variation); vibration over the same plant's
    rigid-body control on the unshaped motion."""
    spec = result.spec
    if spec.robustness_plants < 1 or not spec.motions or not spec.motions_in:
        return pd.DataFrame()
    plan, configs = _robustness_plan(result, pts)
    pts.runner.ensure(configs)
    rigid: dict[tuple[str, int], Point] = {}
    for cname, i, mname, cond, d, _ in plan:
        if d == "none" and mname == DESIGNED.name:
            rigid[(cname, i)] = pts.rigid(cond, (0,))
    rows = []
    for cname, i, mname, cond, d, values in plan:
        q = pts.point(cond, d, values, (0,))
        r0 = rigid[(cname, i)]
        ok = q.stable and r0.stable
        rows.append({"condition": cname, "plant": i, "motion": mname,
                     "damper": display_name(d),
                     "point": q.label if d != "none" else "",
                     "move_time_s": float(q.runs[0].motion_time),
                     "vibration_m": q.vibration if q.stable else math.nan,
                     "vibration_ratio": q.vibration / r0.vibration if ok else math.nan,
                     "stable": q.stable})
    return pd.DataFrame(rows)


def robustness_configs(result: ContestResult, pts: Points) -> dict[str, dict[str, Any]]:
    """The configs :func:`run_robustness` runs (to hand to the workers ahead of it)."""
    spec = result.spec
    if spec.robustness_plants < 1 or not spec.motions or not spec.motions_in:
        return {}
    return _robustness_plan(result, pts)[1]


def _robustness_plan(result: ContestResult, pts: Points
                     ) -> tuple[list[tuple[Any, ...]], dict[str, dict[str, Any]]]:
    """The perturbed plants' runs (condition, plant, motion, varied condition, damper,
    values) and their configs."""
    from repro.studies.montecarlo import draw_sample, load_montecarlo_spec, perturbed_params

    spec = result.spec
    mc = load_montecarlo_spec()
    b0 = spec.budgets[0]
    dampers = [d for d in spec.dampers if not damper_kind(d).design]
    plan = []
    configs: dict[str, dict[str, Any]] = {}
    for name in spec.motions_in:
        base = spec.condition(name)
        for i in range(spec.robustness_plants):
            plant = perturbed_params(base.params, draw_sample(mc, i), mc.vary_nn_seed)
            pcond = Condition(name=f"{base.name} / plant {i}", trajectory=base.trajectory,
                              duration=base.duration, overrides=dict(base.overrides),
                              params=plant, why="Monte Carlo plant",
                              deflection_reference=base.deflection_reference)
            for motion in (DESIGNED, *spec.motions):
                cond = motion_condition(pcond, motion)
                entries = [("none", {})] + [
                    (p.damper, p.values) for d in dampers
                    if (p := result.chosen.get((base.name, d, b0))) is not None]
                for d, values in entries:
                    configs.update(pts.configs(cond, d, values, (0,)))
                    plan.append((base.name, i, motion.name, cond, d, values))
    return plan, configs


#: Fewest values whose 10th and 90th percentiles are order statistics of their own (the
#: 1st and 9th of 10); below it the spread printed is the range, min-max.
MIN_FOR_DECILES = 10


def spread_text(x: pd.Series) -> str:
    """The spread of ``x`` in words: ``p10-p90 a-b`` of at least :data:`MIN_FOR_DECILES`
    values, else ``min-max a-b`` (p10 and p90 of fewer are interpolations between the few)."""
    if len(x) >= MIN_FOR_DECILES:
        return f"p10-p90 {x.quantile(0.1):.2f}-{x.quantile(0.9):.2f}"
    return f"min-max {x.min():.2f}-{x.max():.2f}"


def robustness_lines(robustness: pd.DataFrame) -> list[str]:
    """Per condition, motion and damper: the median and spread (:func:`spread_text`) over the
    perturbed plants of the vibration over each plant's own unshaped rigid-body control, and
    how many stayed stable."""
    if robustness is None or robustness.empty:
        return []
    out = []
    for (cond, motion, d), grp in robustness.groupby(["condition", "motion", "damper"],
                                                     sort=False):
        x = grp.vibration_ratio.dropna()
        n = len(grp)
        if len(x):
            out.append(f"[{cond}] {motion}, {'rigid' if d == 'none' else d}: "
                       f"{metric_name('vibration_ratio')} median over plants "
                       f"{x.median():.2f} ({spread_text(x)}) over {n} perturbed "
                       f"plant{'s' * (n != 1)}, {int(grp.stable.sum())} stable")
        else:
            out.append(f"[{cond}] {motion}, {d}: unstable on every perturbed plant")
    return out


def motion_lines(motions: pd.DataFrame) -> list[str]:
    """Per condition: the least vibration at each motion, and what the NN adds on top of each
    motion (its vibration over rigid-body control's on the same motion)."""
    if motions is None or motions.empty:
        return []
    out = []
    for cond, grp in motions.groupby("condition", sort=False):
        ok = grp[grp.within_budget | (grp.damper == "none")].dropna(subset=["vibration_ratio"])
        if len(ok):
            best = ok.loc[ok.vibration_ratio.idxmin()]
            out.append(f"[{cond}] least {metric_name('vibration_ratio')} within the "
                       f"budget: {best.damper} on {best.motion} "
                       f"({value_text('vibration_ratio', best.vibration_ratio, 2)}, "
                       f"move {best.move_time_s:.2f} s)")
        for motion, m in grp.groupby("motion", sort=False):
            rigid = m[m.damper == "none"]
            nn = m[m.damper == "nn"]
            if len(rigid) and len(nn) and np.isfinite(rigid.iloc[0].vibration_ratio):
                r0, r1 = rigid.iloc[0], nn.iloc[0]
                adds = r1.vibration_ratio / r0.vibration_ratio
                n = int(r1.get("realisations", 1))
                out.append(f"[{cond}] {motion} (move {r0.move_time_s:.2f} s) "
                           f"{metric_name('vibration_ratio')}: rigid "
                           f"{r0.vibration_ratio:.2f}, NN {seeds_text(n)} "
                           f"{r1.vibration_ratio:.2f} (NN / rigid on this motion {adds:.2f})")
    return out
