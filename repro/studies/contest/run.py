"""Running the contest: the search (grid, extension, refinement until the readings stop
moving), the held-out readings, the transfer between conditions, the motion variants and the
claims, every run through the one runner (:func:`repro.runs.executors.run_points`), so that a
contest that is interrupted resumes and one already run is re-read."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import pandas as pd

from repro.control.registry import DamperKind, damper_kind, display_name
from repro.identify.signs import SignMatrices
from repro.runs.executors import Executor, ProgressState
from repro.runs.experiment import stored_signs
from repro.runs.store import RunStore
from repro.studies.contest.configs import CALIBRATED
from repro.studies.contest.motions import (
    motion_configs,
    robustness_configs,
    run_motions,
    run_robustness,
)
from repro.studies.contest.points import Point, reading
from repro.studies.contest.result import CARRY_OVER, ContestResult
from repro.studies.contest.runner import Points, Runner
from repro.studies.contest.search import (
    Axis,
    extend,
    moved,
    neighbours,
    next_step,
    search_points,
    settled,
    step_decades,
    values_column,
)
from repro.studies.contest.spec import Condition, ContestSpec, load_contest_spec
from repro.studies.contest.tables import convergence_table, readings_table
from repro.studies.contest.verdicts import judge_claims


def first_round_configs(spec: ContestSpec, signs: SignMatrices,
                        progress: Callable[[ProgressState], None] | None = None
                        ) -> dict[str, dict[str, Any]]:
    """The configs of the contest's first round (every declared grid and rigid-body control on
    the search's realisations, rigid-body control and the NN's calibrated point on the
    held-out ones): what ``repro reproduce`` hands to its workers ahead of the contest's
    turn. ``progress``: told how many are built (the bounds' designs take seconds)."""
    pts = Points(spec, signs, None, progress)
    configs: dict[str, dict[str, Any]] = {}
    for cond in spec.conditions:
        configs.update(_reference_configs(pts, spec, cond))
        for d in spec.dampers:
            kind = damper_kind(d)
            for values in search_points(kind, Axis.initial(kind, spec.per_decade)):
                configs.update(pts.configs(cond, d, values, spec.search_realisations))
    return configs


def _reference_configs(pts: Points, spec: ContestSpec, cond: Condition
                       ) -> dict[str, dict[str, Any]]:
    out = pts.rigid_configs(cond, spec.search_realisations + spec.holdout_realisations)
    if "nn" in spec.dampers:
        out.update(pts.configs(cond, "nn", {}, spec.holdout_realisations, CALIBRATED))
    return out


class Search:
    """The search of every damper in every condition (:mod:`repro.studies.contest.search`)."""

    def __init__(self, spec: ContestSpec, pts: Points, say: Callable[[str], None]) -> None:
        self.spec, self.pts, self.say = spec, pts, say
        self.kinds: dict[str, DamperKind] = {d: pts.kind(d) for d in spec.dampers}
        self.axes = {(c.name, d): Axis.initial(self.kinds[d], spec.per_decade)
                     for c in spec.conditions for d in spec.dampers}

    def own_points(self, cond: Condition, d: str) -> list[Point]:
        r = self.spec.search_realisations
        return [self.pts.point(cond, d, v, r)
                for v in search_points(self.kinds[d], self.axes[(cond.name, d)])]

    def family(self, cond: Condition, d: str) -> list[Point]:
        """``d``'s points and its family members' (``spec.members``)."""
        out = self.own_points(cond, d)
        for m in self.spec.members(d):
            out += self.own_points(cond, m)
        return out

    def configs(self) -> dict[str, dict[str, Any]]:
        out: dict[str, dict[str, Any]] = {}
        r = self.spec.search_realisations
        for cond in self.spec.conditions:
            out.update(_reference_configs(self.pts, self.spec, cond))
            for d in self.spec.dampers:
                for v in search_points(self.kinds[d], self.axes[(cond.name, d)]):
                    out.update(self.pts.configs(cond, d, v, r))
        return out

    def readings(self, cond: Condition, d: str) -> dict[float, Point | None]:
        fam = self.family(cond, d)
        return {b: reading(fam, b) for b in self.spec.budgets}

    def grid(self) -> None:
        """The grids, extended upwards while stable at their largest values."""
        rounds = 0
        while True:
            rounds += 1
            self.pts.runner.ensure(self.configs())
            grew = False
            for cond in self.spec.conditions:
                for d in self.spec.dampers:
                    grew |= extend(self.axes[(cond.name, d)], self.kinds[d],
                                   self.own_points(cond, d), self.spec.per_decade,
                                   self.spec.max_extensions)
            if not grew:
                return
            self.say(f"contest: round {rounds}: grids extended where their largest values "
                     f"were stable")

    def step(self, c: str, d: str, b: float) -> float:
        """The next pattern step (decades) of ``d``'s reading at budget ``b`` in condition
        ``c`` (:func:`repro.studies.contest.search.next_step`)."""
        return self.axes[(c, d)].steps.get(b, step_decades(self.spec.per_decade))

    def propose(self, width: int = 1, only: Iterable[tuple[str, str]] | None = None) -> Round:
        """Add a refinement round's pattern around every budget's reading of each (condition,
        damper) in ``only`` (default: all not converged), each at its reading's own step, to
        the search's points; the round is assessed (:meth:`assess`) once its runs are
        stored."""
        todo = list(only) if only is not None else [
            k for k, a in self.axes.items() if not a.converged]
        before = {(c, d): self.readings(self.spec.condition(c), d) for c, d in todo}
        steps = {(c, d, b): self.step(c, d, b) for c, d in todo for b in self.spec.budgets}
        for c, d in todo:
            known = {tuple(sorted(v.items())) for v in
                     search_points(self.kinds[d], self.axes[(c, d)])}
            for b, p in before[(c, d)].items():
                if p is None or p.damper != d:   # a member's point: its own search refines it
                    continue
                steps[(c, d, b)], pattern = _new_pattern(self.kinds[d], p.values,
                                                         steps[(c, d, b)], width, known)
                for v in pattern:
                    self.axes[(c, d)].refined.append(v)
                    known.add(tuple(sorted(v.items())))
        return Round(todo, before, steps, width)

    def assess(self, rnd: Round, update_steps: bool = True
               ) -> dict[tuple[str, str], tuple[bool, float]]:
        """Per (condition, damper) of a round: whether a further round could still move a
        reading beyond its interval, and the largest change of a reading; each reading's next
        step updated (:func:`repro.studies.contest.search.next_step`) unless not
        ``update_steps``."""
        out = {}
        for c, d in rnd.todo:
            cond = self.spec.condition(c)
            after = self.readings(cond, d)
            moves = [moved(rnd.before[(c, d)][b], after[b]) for b in self.spec.budgets]
            quiet = not any(m for m, _ in moves) and all(
                self._settled(cond, d, rnd.before[(c, d)][b], p, b, rnd.steps[(c, d, b)],
                              rnd.width)
                for b, p in after.items())
            out[(c, d)] = (not quiet, max((x for _, x in moves), default=0.0))
            if update_steps:
                for b, (m, _) in zip(self.spec.budgets, moves, strict=True):
                    self.axes[(c, d)].steps[b] = next_step(rnd.steps[(c, d, b)], m)
        return out

    def refine_round(self, width: int = 1, only: Iterable[tuple[str, str]] | None = None
                     ) -> dict[tuple[str, str], tuple[bool, float]]:
        """One refinement round (:meth:`propose`, its runs, :meth:`assess`)."""
        rnd = self.propose(width, only)
        self.pts.runner.ensure(self.configs())
        return self.assess(rnd)

    def _settled(self, cond: Condition, d: str, centre: Point | None, p: Point | None,
                 b: float, step: float, width: int) -> bool:
        """Whether reading ``p`` of ``d`` at ``b`` cannot move beyond its interval in a further
        round (:func:`repro.studies.contest.search.settled`), judged on the pattern the round
        evaluated around the reading it started from (``centre``): the reading kept there, or
        moved within the interval to a point of that pattern; a member's point is settled by
        its own damper's search."""
        if p is None or p.damper != d:
            return True
        if centre is None or centre.damper != d:
            return False
        around = neighbours(self.kinds[d], centre.values, step, width)
        if centre.values != p.values and p.values not in around:
            return False     # moved to a point another budget's pattern found: not bounded
        pattern = [self.pts.point(cond, d, v, self.spec.search_realisations) for v in around]
        return settled(centre, pattern, b, after=p)

    def refine(self) -> None:
        """Rounds until no reading of a (condition, damper) moves beyond its interval, at most
        ``refine_rounds`` (the same cap for every damper)."""
        for k in range(1, self.spec.refine_rounds + 1):
            if all(a.converged for a in self.axes.values()):
                return
            for key, (mv, change) in self.refine_round().items():
                axis = self.axes[key]
                axis.rounds, axis.last_change, axis.converged = k, change, not mv
            left = sum(not a.converged for a in self.axes.values())
            self.say(f"contest: refinement round {k}: {left} of {len(self.axes)} searches "
                     f"still moving")

    def propose_check(self) -> Round:
        """The convergence check's round: one more at doubled effort (each reading's next
        step, and two steps each way on every parameter instead of one) for every damper in
        every condition, its points kept apart from the search's (:meth:`finish_check`)."""
        self._saved = {k: list(a.refined) for k, a in self.axes.items()}
        return self.propose(width=2, only=list(self.axes))

    def finish_check(self, rnd: Round) -> dict[tuple[str, str, float], Point | None]:
        """The readings the check's round gives, its points then taken out of the search."""
        out = {}
        for (c, d), (_, change) in self.assess(rnd, update_steps=False).items():
            axis = self.axes[(c, d)]
            after = self.readings(self.spec.condition(c), d)
            # moved beyond an interval (not "could still move": the check is the observation)
            axis.check_moved = any(moved(rnd.before[(c, d)][b], p)[0] for b, p in after.items())
            axis.check_change = change
            for b, p in after.items():
                out[(c, d, b)] = p
        for key, refined in self._saved.items():   # the check's points are not the search's
            self.axes[key].refined = refined
        return out

    def check(self) -> dict[tuple[str, str, float], Point | None]:
        """The convergence check whole (:meth:`propose_check`, its runs, :meth:`finish_check`);
        the search's own readings stay as they were."""
        rnd = self.propose_check()
        self.pts.runner.ensure(self.configs())
        return self.finish_check(rnd)


def _new_pattern(kind: DamperKind, centre: Mapping[str, float], step: float, width: int,
                 known: set[tuple[tuple[str, float], ...]]
                 ) -> tuple[float, list[dict[str, float]]]:
    """The step a reading's poll takes and its points not yet evaluated: a pattern whose
    points are all evaluated already is a poll that failed (the reading is the best of them),
    so the step halves, as after a round (:func:`repro.studies.contest.search.next_step`),
    until the pattern holds a new point (at most 20 halvings, 1e-6 of the step)."""
    for _ in range(20):
        around = neighbours(kind, centre, step, width)
        pattern = [v for v in around if tuple(sorted(v.items())) not in known]
        if pattern or not around:
            return step, pattern
        step = next_step(step, improved=False)
    return step, []


@dataclass
class Round:
    """A refinement round: the (condition, damper) pairs it refines, their readings before
    it, each reading's step (decades, by (condition, damper, budget)) and the pattern's
    width."""

    todo: list[tuple[str, str]]
    before: dict[tuple[str, str], dict[float, Point | None]]
    steps: dict[tuple[str, str, float], float]
    width: int


def run_contest(spec: ContestSpec | None = None, store: RunStore | None = None,
                executor: Executor | None = None, *, force: bool = False,
                retry_failed: bool = False,
                progress: Callable[[ProgressState], None] | None = None,
                echo: Callable[[str], None] | None = None) -> ContestResult:
    """Run (what is not stored of) the contest and read it (see the package docstring)."""
    from repro.runs.experiment import designs_kept_in

    spec = spec if spec is not None else load_contest_spec()
    store = store if store is not None else RunStore()
    with designs_kept_in(store.root / DESIGNS_DIR):
        return _run_contest(spec, store, executor, force, retry_failed, progress, echo)


#: The folder of a store the contest keeps its bounds' designs in (a resumed contest designs
#: nothing twice: :func:`repro.runs.experiment.designs_kept_in`).
DESIGNS_DIR = ".designs"


def _run_contest(spec: ContestSpec, store: RunStore, executor: Executor | None, force: bool,
                 retry_failed: bool, progress: Callable[[ProgressState], None] | None,
                 echo: Callable[[str], None] | None) -> ContestResult:
    say = echo or (lambda line: None)
    runner = Runner(store, executor, force, retry_failed, progress)
    pts = Points(spec, stored_signs(store), runner)
    search = Search(spec, pts, say)
    search.grid()
    search.refine()
    points = {(c.name, d): search.family(c, d) for c in spec.conditions for d in spec.dampers}
    chosen = {(c.name, d, b): p for c in spec.conditions for d in spec.dampers
              for b, p in search.readings(c, d).items() if p is not None}
    result = ContestResult(spec, points, {}, {}, {}, search.axes, chosen=chosen)
    # one batch for the workers: the check's round and every run that depends only on the
    # search's chosen points (held out, transfer, motions, plants); then the check's own
    # chosen points held out
    rnd = search.propose_check() if spec.check else None
    pending = search.configs() if rnd is not None else {}
    pending.update(_holdout_configs(pts, spec, result.chosen))
    pending.update(_transfer_configs(result, pts))
    pending.update(motion_configs(result, pts))
    pending.update(robustness_configs(result, pts))
    runner.ensure(pending)
    check = search.finish_check(rnd) if rnd is not None else {}
    result.check_chosen = {k: p for k, p in check.items() if p is not None}
    _hold_out(result, pts)
    result.readings = readings_table(result, progress)
    result.transfer = _transfer(result, pts)
    result.motions = run_motions(result, pts)
    result.robustness = run_robustness(result, pts)
    result.claims = judge_claims(result)
    result.convergence = convergence_table(result)
    result.computed, result.cached = runner.computed, runner.cached
    result.total = len(runner.runs)
    result.failed = sum(r.status == "failed" for r in runner.runs.values())
    return result


def _hold_out(result: ContestResult, pts: Points) -> None:
    """Every chosen point (and the check's) run on the held-out realisations, with rigid-body
    control and the NN's calibrated point there."""
    spec = result.spec
    held = spec.holdout_realisations
    pts.runner.ensure(_holdout_configs(pts, spec, {**result.chosen, **result.check_chosen}))
    for cond in spec.conditions:
        result.rigid[cond.name] = pts.rigid(cond, spec.search_realisations)
        result.rigid_holdout[cond.name] = pts.rigid(cond, held)
        if "nn" in spec.dampers:
            result.calibrated[cond.name] = pts.point(cond, "nn", {}, held, CALIBRATED)
    for name, src in (("held", result.chosen), ("check_held", result.check_chosen)):
        getattr(result, name).update({
            k: pts.point(spec.condition(k[0]), p.damper, p.values, held)
            for k, p in src.items()})


def _holdout_configs(pts: Points, spec: ContestSpec,
                     chosen: Mapping[tuple[str, str, float], Point]
                     ) -> dict[str, dict[str, Any]]:
    """The held-out runs of the ``chosen`` points, of rigid-body control and of the NN's
    calibrated point."""
    held = spec.holdout_realisations
    configs: dict[str, dict[str, Any]] = {}
    for cond in spec.conditions:
        configs.update(_reference_configs(pts, spec, cond))
    for (c, _, _), p in chosen.items():
        configs.update(pts.configs(spec.condition(c), p.damper, p.values, held))
    return configs


def _transferred(result: ContestResult) -> dict[tuple[str, str, float], Point]:
    """The chosen points the transfer runs elsewhere: those of the first budget, the one the
    report reads (the claims and the motion variants read it first too)."""
    b0 = result.spec.budgets[0]
    return {k: p for k, p in result.chosen.items() if k[2] == b0}


def _transfer_configs(result: ContestResult, pts: Points) -> dict[str, dict[str, Any]]:
    spec = result.spec
    configs: dict[str, dict[str, Any]] = {}
    for (src, _, _), p in _transferred(result).items():
        for dst in spec.conditions:
            if dst.name != src:
                configs.update(pts.configs(dst, p.damper, p.values, spec.search_realisations))
    return configs


def _transfer(result: ContestResult, pts: Points) -> pd.DataFrame:
    """Each damper's chosen point at the first budget in one condition run in the others, on
    the search's realisations (the point was not chosen there, so they carry no winner's
    curse; in its own condition the row is its held-out reading)."""
    spec = result.spec
    real = spec.search_realisations
    pts.runner.ensure(_transfer_configs(result, pts))
    rows = []
    for (src, d, b), p in _transferred(result).items():
        for dst in spec.conditions:
            q = result.held[(src, d, b)] if dst.name == src else pts.point(
                dst, p.damper, p.values, real)
            own = result.read(dst.name, d, b)
            iv, ie = q.interval("vibration_ratio"), q.interval("error_ratio")
            within = bool(q.stable and q.error_ratio <= b)
            rows.append({
                "damper": display_name(d), "budget": b, "tuned_in": src, "run_in": dst.name,
                "point": p.label, "values": values_column(p.values), "realisations": q.seeds,
                "stable_seeds": q.stable_seeds,
                "vibration_ratio": q.vibration_ratio, "vibration_ratio_lo": iv.lo,
                "vibration_ratio_hi": iv.hi, "error_ratio": q.error_ratio,
                "error_ratio_lo": ie.lo, "error_ratio_hi": ie.hi, "within_budget": within,
                "own_point": own.label if own else "",
                "own_vibration_ratio": own.vibration_ratio if own else math.nan,
                "carries_over": bool(within and own is not None and own.stable
                                     and CARRY_OVER * q.vibration_ratio <= own.vibration_ratio)})
    return pd.DataFrame(rows)
