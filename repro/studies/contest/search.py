"""The tuning rule's search (issue 32 item 1), the same for every damper: a log grid as the
start, extended upwards while stable, then refined where each reading is decided.

- :func:`axis_values`: ``per_decade`` points per decade of each declared range, anchored at the
  powers of ten, plus 0 where the damper declares the term can be off; :func:`extend` adds grid
  steps upwards while a point at a parameter's largest value is stable (instability, not a
  designer's guess, ends a range).
- :func:`neighbours`: a refinement round is a pattern search in log space (a compass search,
  Torczon 1997): around the point each budget reads, each parameter one step down and one step
  up with the others held. Each reading keeps its own step (:func:`next_step`, the compass
  search's rule with sufficient decrease): it starts at half the grid's spacing, stays while
  a round improves the reading beyond its own interval (a successful poll re-centres the next
  round on it at the same step, so a reading several steps from its optimum walks there
  instead of being stranded by a step that shrank on its way) and halves after any other
  round (an unsuccessful poll, or an improvement within the noise). A poll whose points are
  all evaluated already has failed: its step halves at once. A step that crosses into
  instability is tried like any other, so the rounds close in on the edge of the stable
  region where a reading sits on it.
- :func:`moved` and :func:`improvement_bound`: the stopping rule. The search of a damper in a
  condition stops after a round that moves none of its readings beyond that reading's own
  interval (the new median inside the old interval) *and* in which no further round could: with
  the vibration locally convex in the log parameters, the reading x is the best of its pattern
  at step h, and on each side a convex function stays above the line through x and the
  opposite neighbour, so nothing within [x - h, x + h] reads better than f(x) - max over the
  pattern's points within the budget of (f(neighbour) - f(x)). When that bound is within the
  reading's interval (f(x) - its lower end), a further round cannot move it beyond its
  interval. (One quiet round alone is no evidence: a pattern can straddle an optimum it
  misses.) A round that moves the reading within its interval to a point of its pattern
  settles it when, besides, twice the move is within it (:func:`settled`). A step below the
  parameters' 3 significant digits leaves no new point to try, so it settles too.
  ``refine_rounds`` caps the rounds, the same for every damper.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

from repro.analysis.grid import gain_label
from repro.control.registry import DamperKind, Tunable
from repro.studies.contest.points import Point


def axis_values(t: Tunable, per_decade: int, extensions: int = 0) -> tuple[float, ...]:
    """The grid of one tunable: ``per_decade`` points per decade anchored at the powers of ten,
    from its range's low to its high end plus ``extensions`` steps beyond, 3 significant digits
    (exact labels), preceded by 0 if the damper declares the term can be off."""
    lo = math.ceil(math.log10(t.low) * per_decade - 1e-9)
    hi = math.floor(math.log10(t.high) * per_decade + 1e-9) + extensions
    values = sorted({_round(10 ** (k / per_decade)) for k in range(lo, hi + 1)})
    return tuple(([0.0] if t.zero else []) + values)


def _round(x: float) -> float:
    """3 significant digits: the labels' precision (a 1/32-decade step is 7.5 %)."""
    return float(f"{x:.3g}")


def point_label(damper: str, kind: DamperKind, point: Mapping[str, float]) -> str:
    """The run label of a point: the PD sweep's ``kdp<p>-kdv<v>`` for the PD (its runs are the
    sweep's), else ``<damper>-<name><value>...`` (``nn-k11000-k210``)."""
    if damper == "pd":
        return gain_label(point.get("damper.kdp", 0.0), point.get("damper.kdv", 0.0))
    parts = [f"{t.key.rpartition('.')[2]}{point[t.key]:g}" for t in kind.tunables]
    return "-".join([short_name(damper), *parts])


def values_column(values: Mapping[str, float]) -> str:
    """A point's values as the tables write them: ``nn.k1=1000;nn.k2=10``."""
    return ";".join(f"{k}={v:g}" for k, v in values.items())


def parse_values(text: str) -> dict[str, float]:
    """:func:`values_column` read back (a table's ``values`` cell; "" is no values)."""
    out = {}
    for part in filter(None, str(text or "").split(";")):
        key, _, value = part.partition("=")
        out[key] = float(value)
    return out


def _symbol(key: str) -> str:
    """A tunable's symbol (:attr:`repro.control.registry.Tunable.symbol`), a user's damper's
    by its keyword (``damper_args.gain``: ``gain``)."""
    from repro.control.registry import DAMPERS

    for kind in DAMPERS.values():
        for t in kind.tunables:
            if t.key == key:
                return t.symbol
    return key.rpartition(".")[2]


def point_text(values: Mapping[str, float] | str) -> str:
    """A point for people (the console, the tables' ``point`` column of contest_points.csv):
    each tunable by its symbol, ``K_dp=4860, K_dv=0``, ``eta K1=1000, eta K2=10``,
    ``rho=48.6, w_ratio=1.07``; ``values`` a mapping or a ``values`` cell; "" for none. The
    run label (:func:`point_label`) stays what keys the runs."""
    if isinstance(values, str):
        values = parse_values(values)
    return ", ".join(f"{_symbol(k)}={v:g}" for k, v in values.items())


def short_name(damper: str) -> str:
    """A damper's name in labels (a user's class path by its class name)."""
    return damper.rpartition(":")[2] if ":" in damper else damper


def realisation_label(label: str, i: int) -> str:
    """The label of realisation i of a point (0: the parameter set's seeds), as the
    experiments name their seeds (``nn``, ``nn.s1``, ...)."""
    return label if i == 0 else f"{label}.s{i}"


@dataclass
class Axis:
    """The state of one damper's search in one condition: each tunable's grid values and how
    many extension steps it took, whether instability bounded it, the points the refinement
    added, and its rounds."""

    values: dict[str, tuple[float, ...]]
    extensions: dict[str, int]
    bounded: dict[str, bool]
    refined: list[dict[str, float]] = field(default_factory=list)
    steps: dict[float, float] = field(default_factory=dict)   # budget -> its next step (dec.)
    rounds: int = 0            # refinement rounds run
    converged: bool = False    # the last round moved no reading beyond its interval
    last_change: float = math.nan   # largest |move| of a reading's median ratio, last round
    check_change: float = math.nan  # the convergence check's, if it ran
    check_moved: bool = False       # the check moved a reading beyond its interval

    @classmethod
    def initial(cls, kind: DamperKind, per_decade: int) -> Axis:
        return cls({t.key: axis_values(t, per_decade) for t in kind.tunables},
                   {t.key: 0 for t in kind.tunables}, {t.key: False for t in kind.tunables})


def extend(axis: Axis, kind: DamperKind, points: Iterable[Point], per_decade: int,
           max_extensions: int) -> bool:
    """The rule's extension step: every tunable whose largest value has a stable point gets
    one more grid step (at most ``max_extensions`` in all); one whose largest value has none is
    bounded by instability. Returns whether the grid grew."""
    points = list(points)
    grew = False
    for t in kind.tunables:
        top = axis.values[t.key][-1]
        if not any(p.stable for p in points if p.values.get(t.key) == top):
            axis.bounded[t.key] = True
        elif axis.extensions[t.key] < max_extensions:
            axis.extensions[t.key] += 1
            axis.values[t.key] = axis_values(t, per_decade, axis.extensions[t.key])
            axis.bounded[t.key] = False
            grew = True
    return grew


def grid_points(kind: DamperKind, axis: Axis) -> list[dict[str, float]]:
    """Every point of a grid (the all-zero point, rigid-body control, left out)."""
    keys = [t.key for t in kind.tunables]
    out = []
    for combo in itertools.product(*(axis.values[k] for k in keys)):
        if keys and all(x == 0 for x in combo):
            continue
        out.append(dict(zip(keys, combo, strict=True)))
    return out or [{}]


def search_points(kind: DamperKind, axis: Axis) -> list[dict[str, float]]:
    """The grid's points and then the refinement's, each once."""
    out, seen = [], set()
    for p in grid_points(kind, axis) + list(axis.refined):
        key = tuple(sorted(p.items()))
        if key not in seen:
            seen.add(key)
            out.append(p)
    return out


def step_decades(per_decade: int, halvings: int = 1) -> float:
    """A pattern step (decades) ``halvings`` >= 1 times smaller than the grid's spacing: the
    first step of every reading is half the spacing (``halvings`` = 1)."""
    return 1.0 / (per_decade * 2 ** halvings)


def next_step(step: float, improved: bool) -> float:
    """The compass search's step update with sufficient decrease (Kolda, Lewis and Torczon
    2003, SIAM Review 45(3)): the same step after a round that improved the reading beyond
    its own interval (:func:`moved`), half of it after any other round. An improvement
    within the interval is noise-sized: counting it as a success would let a reading walk at
    a full step down a flat valley for as long as the noise favours it."""
    return step if improved else step / 2.0


def neighbours(kind: DamperKind, centre: Mapping[str, float], step: float,
               width: int = 1) -> list[dict[str, float]]:
    """The compass pattern around ``centre`` (the positive spanning set +-e_i of a generalised
    pattern search, Torczon 1997): each positive parameter alone moved by 1 .. ``width`` steps
    of ``step`` decades down and up, the others held (a zero stays zero: below a declared
    range's low end a term does nothing measurable, which is 0), 3 significant digits; 2 n
    width points for n parameters."""
    out = []
    for t in kind.tunables:
        x = float(centre[t.key])
        if x <= 0:
            continue
        for j in (*range(-width, 0), *range(1, width + 1)):
            value = _round(x * 10 ** (j * step))
            p = {**centre, t.key: value}
            if value != x and p not in out:
                out.append(p)
    return out


def moved(before: Point | None, after: Point | None) -> tuple[bool, float]:
    """(whether a reading moved beyond its own interval, the move of its median ratio): a
    reading that appears (nothing was within the budget before) moved by an unknown amount."""
    if after is None:
        return False, 0.0
    if before is None:
        return True, math.inf
    change = abs(after.vibration_ratio - before.vibration_ratio)
    return not before.interval("vibration_ratio").contains(after.vibration_ratio), change


def improvement_bound(centre: Point, pattern: Iterable[Point], budget: float) -> float:
    """The most a further refinement round around ``centre`` could lower its median vibration
    ratio (module docstring): the largest rise from ``centre`` to a point of its ``pattern``
    within ``budget``; inf if none is (nothing bounds the improvement)."""
    feasible = [q for q in pattern if q.stable and q.error_ratio <= budget]
    if not feasible:
        return math.inf
    return max(0.0, max(q.vibration_ratio - centre.vibration_ratio for q in feasible))


def settled(centre: Point, pattern: Iterable[Point], budget: float,
            after: Point | None = None) -> bool:
    """Whether no further round can move the reading that was at ``centre`` (and is at
    ``after``, default ``centre``, a point of its ``pattern``) beyond ``centre``'s interval.
    Kept at the centre: the pattern's convexity bound (module docstring) within the interval.
    Moved within the interval by m to a neighbour: the step halves after such a round
    (:func:`next_step`), and along the move's direction a convex function falls at most at
    the move's slope, so the halving steps (h/2 + h/4 + ... = h) can lower it by at most m
    more; both the bound and 2 m must be within the interval. An empty ``pattern`` (the step
    is below the 3 significant digits every parameter is given in, so each neighbour rounds
    to the centre itself) leaves nothing for a further round to try."""
    pattern = list(pattern)
    if not pattern:
        return True
    room = centre.vibration_ratio - centre.interval("vibration_ratio").lo
    move = 0.0 if after is None else max(0.0, centre.vibration_ratio - after.vibration_ratio)
    return max(improvement_bound(centre, pattern, budget), 2.0 * move) <= room
