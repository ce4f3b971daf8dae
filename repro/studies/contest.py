"""The contest (issue 22): every damper tuned by the same rule, each read on its own front, at
the same tracking-error budgets, in several operating conditions.

The rule and its reason are stated once, in ``experiments/contest.toml``; the tunable
parameters and their ranges are each damper's own declaration
(:attr:`repro.control.registry.DamperKind.tunables`). In outline:

- conditions are data: a trajectory, its duration and parameter overrides (``[[conditions]]``);
  each has its own rigid-body reference run;
- every damper's grid is a log grid of one density per decade over each declared range (plus 0
  where declared), extended upwards while stable (:func:`axis_values`), a seeded damper (the
  NN) over ``grid_seeds`` seeds, topped up to ``front_seeds`` on its front;
- each point is measured the same way (:func:`measure`): the residual vibration after the
  motion and the dynamic joint-2/3 error over the run (the registry's ``residual_vibration``,
  m, and ``dynamic_error``, rad: :mod:`repro.analysis.metric_registry`);
- a damper is read at a budget b (:func:`reading`): the least vibration of its stable points
  whose error is at most b x rigid-body control's in that condition;
- the point each damper is read at in one condition is run in the others (transfer);
- the claims that compare dampers are judged in every condition at every budget, on the NN's
  tuned point and on its calibrated one (:func:`judge_claims`).

Every point is a run through the one runner (:func:`repro.runs.executors.run_points`), so a
contest that is interrupted resumes, and one already run is re-read. The PD's grid in the
first condition shares its runs with the PD sweep (``experiments/sweep.toml``): same configs.
"""

from __future__ import annotations

import itertools
import math
import tomllib
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from repro.analysis.claims import (
    NOISE_MULTIPLE,
    SEED_AGREEMENT,
    Claim,
    GridClaim,
    evaluate_claim,
    grid_noise_level,
    load_claims,
)
from repro.analysis.grid import gain_label
from repro.analysis.metric_registry import REGISTRY, seeds_text, value_text
from repro.analysis.metric_registry import measure as measure_metric
from repro.analysis.metric_registry import name as metric_name
from repro.analysis.metrics import reading_noise_rms
from repro.control.registry import DAMPER_ARGS, DamperKind, Tunable, damper_kind
from repro.fileio import atomic_write_text
from repro.identify.signs import SignMatrices
from repro.model.params import EXPERIMENTS_DIR, MAX_DURATION, Params, ParamsError
from repro.runs.executors import Executor, ProgressState, run_points
from repro.runs.experiment import Experiment, RunSpec, run_config, stored_signs
from repro.runs.store import RunStore, StoredRun
from repro.studies.study_file import number, read_study_file

#: The contest's study file.
CONTEST_FILE = EXPERIMENTS_DIR / "contest.toml"
#: Table file names under the data directory.
POINTS_TABLE = "contest_points.csv"
READINGS_TABLE = "contest_readings.csv"
TRANSFER_TABLE = "contest_transfer.csv"
CLAIMS_TABLE = "contest_claims.csv"
GRIDS_TABLE = "contest_grids.csv"
MOTIONS_TABLE = "contest_motions.csv"
ROBUSTNESS_TABLE = "contest_robustness.csv"
#: The parameter through which each damper gets the contest's one deflection signal (issue 22
#: section 5); the others read ``damper.deflection_reference``.
REFERENCE_KEYS = {"lqr": "lqr.deflection_reference"}
#: The label of the NN's calibrated point (base.toml's nn.k1, nn.k2): the paper-faithful,
#: untuned reference, labelled as in the experiments so that its runs are theirs.
CALIBRATED = "nn"
#: The metrics every point is read by, in words (printed beside every number): the
#: registry's (:mod:`repro.analysis.metric_registry`).
VIBRATION_METRIC = REGISTRY["residual_vibration"].describe()
ERROR_METRIC = REGISTRY["dynamic_error"].describe()


# ---------------------------------------------------------------------------------------------
# The study file


@dataclass(frozen=True)
class Condition:
    """An operating condition: its name, trajectory, simulated duration (s), the parameter
    overrides that make it (dotted names) and their resolved parameter set."""

    name: str
    trajectory: str
    duration: float
    overrides: dict[str, Any]
    params: Params
    why: str = ""
    deflection_reference: str | None = None  # None: the contest's


@dataclass(frozen=True)
class Motion:
    """A variant of a condition's motion (issue 26): a name and the trajectory parameters that
    make it (``trajectories.shaper``, ``trajectories.profile`` ...), and why."""

    name: str
    overrides: dict[str, Any]
    why: str = ""


@dataclass(frozen=True)
class ContestSpec:
    """What the contest runs (see ``experiments/contest.toml`` for each number's reason)."""

    params: Params
    conditions: tuple[Condition, ...]
    dampers: tuple[str, ...]
    per_decade: int
    max_extensions: int
    grid_seeds: int
    front_seeds: int
    budgets: tuple[float, ...]
    deflection_reference: str
    front_rounds: int
    claims: dict[str, str]
    path: Path = CONTEST_FILE
    motions: tuple[Motion, ...] = ()
    motions_in: tuple[str, ...] = ()   # the conditions whose motion is varied
    robustness_plants: int = 0         # Monte Carlo plants the motion variants also run on

    def condition(self, name: str) -> Condition:
        for c in self.conditions:
            if c.name == name:
                return c
        raise KeyError(name)


def _duration(entry: Any, where: str) -> float:
    value = entry.get("value") if isinstance(entry, dict) else entry
    if isinstance(value, bool) or not isinstance(value, int | float) or not (
            0 < value <= MAX_DURATION):
        raise ParamsError(f"{where}: expected a duration in s, 0 < d <= {MAX_DURATION:g}")
    return float(value)


def load_contest_spec(path: str | Path = CONTEST_FILE, *, per_decade: int | None = None,
                      grid_seeds: int | None = None, front_seeds: int | None = None,
                      conditions: Sequence[str] | None = None,
                      dampers: Sequence[str] | None = None,
                      with_motions: bool = True,
                      robustness_plants: int | None = None) -> ContestSpec:
    """The contest of a study file (default ``experiments/contest.toml``), with optional
    overrides (``with_motions=False``: without its motion variants); errors are one-line
    :class:`ParamsError` naming the file and the key."""
    from repro.loop.trajectories import TRAJECTORY_NAMES

    params, v, path = read_study_file(path, "contest")
    where = f"{path}: contest"
    raw = tomllib.loads(Path(path).read_text())
    entries = raw.get("conditions")
    if not isinstance(entries, list) or not entries:
        raise ParamsError(f"{path}: conditions: expected at least one [[conditions]] table")
    conds = []
    for i, e in enumerate(entries):
        at = f"{path}: conditions[{i}]"
        if not isinstance(e, dict):
            raise ParamsError(f"{at}: expected a table")
        unknown = set(e) - {"name", "trajectory", "duration", "overrides", "why",
                            "deflection_reference"}
        if unknown:
            raise ParamsError(f"{at}.{sorted(unknown)[0]}: unknown key (known: "
                              f"deflection_reference, duration, name, overrides, trajectory, "
                              f"why)")
        cref = e.get("deflection_reference")
        if cref is not None and cref not in ("high-pass", "initial-rest"):
            raise ParamsError(f"{at}.deflection_reference: 'high-pass' or 'initial-rest'")
        name = e.get("name")
        if not isinstance(name, str) or not name.strip() or "/" in name:
            raise ParamsError(f"{at}.name: expected a non-empty name without '/'")
        traj = e.get("trajectory")
        if traj not in TRAJECTORY_NAMES or traj == "hold":
            raise ParamsError(f"{at}.trajectory: unknown trajectory {traj!r}")
        overrides = e.get("overrides", {})
        if not isinstance(overrides, dict):
            raise ParamsError(f"{at}.overrides: expected a table of dotted parameter names")
        try:
            cparams = params.replace(**overrides) if overrides else params
        except ParamsError as err:
            raise ParamsError(f"{at}.overrides: {err}") from None
        conds.append(Condition(name=name, trajectory=traj,
                               duration=_duration(e.get("duration"), f"{at}.duration"),
                               overrides=dict(overrides), params=cparams,
                               why=str(e.get("why", "")), deflection_reference=cref))
    names = [c.name for c in conds]
    if len(set(names)) != len(names):
        raise ParamsError(f"{path}: conditions: names must be unique")
    if conditions:
        missing = [c for c in conditions if c not in names]
        if missing:
            raise ParamsError(f"{path}: no condition {missing[0]!r} (known: {', '.join(names)})")
        conds = [c for c in conds if c.name in conditions]
    # a user's file damper is relative to the study file (or, given here, to the working
    # directory), made absolute as the experiments' runs are
    from repro.control.registry import resolve_damper_name

    names_d = tuple(resolve_damper_name(d) for d in dampers) if dampers else tuple(
        resolve_damper_name(d, Path(path).parent) for d in v.get("dampers", ["pd", "nn"]))
    for d in names_d:
        try:
            kind = damper_kind(d)
        except ValueError as err:
            raise ParamsError(f"{where}.dampers: {err}") from None
        if kind.build is None:
            raise ParamsError(f"{where}.dampers: {d!r} is rigid-body control, every "
                              f"condition's reference already")
    budgets = v.get("budgets", [1.0, 1.5])
    if (not isinstance(budgets, list) or not budgets
            or not all(isinstance(b, int | float) and b > 0 for b in budgets)):
        raise ParamsError(f"{where}.budgets: expected a list of positive numbers")
    ref = v.get("deflection_reference", "high-pass")
    if ref not in ("high-pass", "initial-rest"):
        raise ParamsError(f"{where}.deflection_reference: 'high-pass' or 'initial-rest'")
    claims = {str(k): str(x) for k, x in dict(v.get("claims", {})).items()}
    for cid, against in claims.items():
        if against not in ("rigid", "pd"):
            raise ParamsError(f"{where}.claims.{cid}: 'rigid' or 'pd', got {against!r}")
    motions = []
    for i, e in enumerate(raw.get("motions", []) if with_motions else []):
        at = f"{path}: motions[{i}]"
        if not isinstance(e, dict) or not isinstance(e.get("name"), str):
            raise ParamsError(f"{at}: expected a table with a name")
        overrides = e.get("overrides", {})
        bad = [k for k in overrides if not k.startswith("trajectories.")]
        if bad or not overrides:
            raise ParamsError(f"{at}.overrides: a motion changes trajectories.* parameters "
                              f"only{f' (got {bad[0]})' if bad else ''}")
        try:
            params.replace(**overrides)
        except ParamsError as err:
            raise ParamsError(f"{at}.overrides: {err}") from None
        motions.append(Motion(e["name"], dict(overrides), str(e.get("why", ""))))
    motions_in = tuple(v.get("motions_in", [])) if motions else ()
    unknown = [c for c in motions_in if c not in [x.name for x in conds]]
    if unknown:
        motions_in = tuple(c for c in motions_in if c not in unknown)
        if conditions is None:
            raise ParamsError(f"{where}.motions_in: no condition {unknown[0]!r}")
    return ContestSpec(
        params=params, conditions=tuple(conds), dampers=names_d,
        per_decade=per_decade or int(number(v, "per_decade", where, 1, True)),
        max_extensions=int(number(v, "max_extensions", where, 0, True)),
        grid_seeds=grid_seeds or int(number(v, "grid_seeds", where, 1, True)),
        front_seeds=front_seeds or int(number(v, "front_seeds", where, 1, True)),
        budgets=tuple(sorted(float(b) for b in budgets)), deflection_reference=ref,
        front_rounds=int(number(v, "front_rounds", where, 1, True)), claims=claims,
        path=Path(path), motions=tuple(motions), motions_in=motions_in,
        robustness_plants=int(robustness_plants if robustness_plants is not None
                              else number(v, "robustness_plants", where, 0, True)
                              if "robustness_plants" in v else 0))


# ---------------------------------------------------------------------------------------------
# The tuning grid


def axis_values(t: Tunable, per_decade: int, extensions: int = 0) -> tuple[float, ...]:
    """The grid of one tunable: ``per_decade`` points per decade anchored at the powers of ten,
    from its range's low to its high end plus ``extensions`` steps beyond, 3 significant digits
    (exact labels), preceded by 0 if the damper declares the term can be off."""
    lo = math.ceil(math.log10(t.low) * per_decade - 1e-9)
    hi = math.floor(math.log10(t.high) * per_decade + 1e-9) + extensions
    values = sorted({float(f"{10 ** (k / per_decade):.3g}") for k in range(lo, hi + 1)})
    return tuple(([0.0] if t.zero else []) + values)


def point_label(damper: str, kind: DamperKind, point: Mapping[str, float]) -> str:
    """The run label of a grid point: the PD sweep's ``kdp<p>-kdv<v>`` for the PD (its runs
    are the sweep's), else ``<damper>-<name><value>...`` (``nn-k11000-k210``)."""
    if damper == "pd":
        return gain_label(point.get("damper.kdp", 0.0), point.get("damper.kdv", 0.0))
    parts = [f"{t.key.rpartition('.')[2]}{point[t.key]:g}" for t in kind.tunables]
    return "-".join([_short(damper), *parts])


def _short(damper: str) -> str:
    """A damper's name in labels (a user's class path by its class name)."""
    return damper.rpartition(":")[2] if ":" in damper else damper


def seed_label(label: str, i: int) -> str:
    """The label of the i-th network seed of a point (0: the parameter set's nn.seed), as the
    experiments name theirs (``nn``, ``nn.s1``, ...)."""
    return label if i == 0 else f"{label}.s{i}"


@dataclass
class Axis:
    """The state of one damper's grid in one condition: each tunable's values so far and how
    many extension steps it took, and each point's seeds."""

    values: dict[str, tuple[float, ...]]
    extensions: dict[str, int]
    bounded: dict[str, bool]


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


# ---------------------------------------------------------------------------------------------
# Configs


def _with_value(params: Params, key: str, value: float) -> dict[str, Any]:
    """The override setting ``key`` to ``value`` (every entry of a vector parameter)."""
    group, _, name = key.partition(".")
    current = getattr(getattr(params, group), name)
    if isinstance(current, np.ndarray | list | tuple):
        return {key: [float(value)] * len(current)}
    return {key: float(value)}


def point_config(spec: ContestSpec, cond: Condition, damper: str, point: Mapping[str, float],
                 seed: int, signs: SignMatrices, label: str | None = None) -> dict[str, Any]:
    """The run config of one point of one damper in one condition (``seed``: the network seed's
    index, 0 = the parameter set's nn.seed)."""
    kind = damper_kind(damper) if damper != "none" else None
    params = cond.params
    changes: dict[str, Any] = {}
    if kind is not None:
        # one deflection signal for every damper (issue 22 section 5), set only where it
        # differs, so that a config equals the sweep's or an experiment's where they agree
        ref = cond.deflection_reference or spec.deflection_reference
        ref_key = REFERENCE_KEYS.get(damper, "damper.deflection_reference")
        group, _, name = ref_key.partition(".")
        if getattr(getattr(params, group), name) != ref:
            changes[ref_key] = ref
    kdp = kdv = 0.0
    args: list[tuple[str, Any]] = []
    for key, value in point.items():
        if key == "damper.kdp":
            kdp = float(value)
        elif key == "damper.kdv":
            kdv = float(value)
        elif key.startswith(f"{DAMPER_ARGS}."):  # a user's class's keyword argument
            args.append((key[len(DAMPER_ARGS) + 1:], float(value)))
        else:
            changes.update(_with_value(params, key, value))
    if changes:
        params = params.replace(**changes)
    if label is None:
        label = "none" if kind is None else point_label(damper, kind, point)
    nn_seed = params.nn.seed + seed if seed else None
    exp = Experiment(name="contest", path=spec.path, figure=0, title="contest", params=params,
                     runs=())
    run = RunSpec(label=seed_label(label, seed), damper=damper, kdp=kdp, kdv=kdv,
                  trajectory=cond.trajectory, duration=cond.duration,
                  seed=params.sensors.seed, source="repro contest", nn_seed=nn_seed,
                  damper_args=tuple(sorted(args)))
    return run_config(exp, run, signs)


# ---------------------------------------------------------------------------------------------
# Measures


@dataclass(frozen=True)
class Measure:
    """One run's reading: status, residual vibration (m), dynamic joint-2/3 error (rad)."""

    status: str
    vibration: float
    error: float
    noise_floor: float


def measure(run: StoredRun) -> Measure:
    """The contest's two numbers of a run (:data:`VIBRATION_METRIC`, :data:`ERROR_METRIC`);
    NaN for a run that did not end "ok"."""
    floor = reading_noise_rms(run.config)
    if run.status != "ok":
        return Measure(run.status, math.nan, math.nan, floor)
    return Measure("ok", measure_metric("residual_vibration", run),
                   measure_metric("dynamic_error", run), floor)


@dataclass(frozen=True)
class Point:
    """A damper's point in a condition over its seeds: medians and p10/p90 of vibration (m)
    and error (rad) over its stable seeds; ``stable`` only if every seed is."""

    condition: str
    damper: str
    label: str
    values: dict[str, float]
    seeds: int
    stable_seeds: int
    vibration: float
    vibration_p10: float
    vibration_p90: float
    error: float
    error_p10: float
    error_p90: float
    runs: tuple[StoredRun, ...] = field(default=(), repr=False, compare=False)

    @property
    def stable(self) -> bool:
        return self.seeds > 0 and self.stable_seeds == self.seeds


def aggregate(condition: str, damper: str, label: str, values: Mapping[str, float],
              runs: Sequence[StoredRun], measures: Sequence[Measure]) -> Point:
    """A :class:`Point` of its seeds' runs and measures."""
    ok = [m for m in measures if m.status == "ok"]
    v = np.array([m.vibration for m in ok])
    e = np.array([m.error for m in ok])

    def q(x: np.ndarray, p: float) -> float:
        return float(np.percentile(x, p)) if len(x) else math.nan

    return Point(condition, damper, label, dict(values), len(measures), len(ok),
                 q(v, 50), q(v, 10), q(v, 90), q(e, 50), q(e, 10), q(e, 90), tuple(runs))


def pareto(points: Iterable[Point]) -> list[Point]:
    """The stable points no other stable point beats on both vibration and error (ties to the
    smaller error), by increasing error."""
    out: list[Point] = []
    best = math.inf
    for p in sorted((p for p in points if p.stable), key=lambda p: (p.error, p.vibration)):
        if p.vibration < best:
            out.append(p)
            best = p.vibration
    return out


def reading(points: Iterable[Point], error_limit: float) -> Point | None:
    """The point a damper is read at: least vibration among its stable points whose dynamic
    error is at most ``error_limit`` (rad); None if none is."""
    within = [p for p in points if p.stable and p.error <= error_limit]
    return min(within, key=lambda p: (p.vibration, p.error)) if within else None


# ---------------------------------------------------------------------------------------------
# Running it


@dataclass
class ContestResult:
    """Everything the contest measured: points by (condition, damper), the rigid reference
    and the NN's calibrated point per condition, each grid's axes, the readings, the
    transfer and the claims; ``computed``/``cached``: how many runs were computed now / stored
    before."""

    spec: ContestSpec
    points: dict[tuple[str, str], list[Point]]
    rigid: dict[str, Point]
    calibrated: dict[str, Point]
    axes: dict[tuple[str, str], Axis]
    readings: pd.DataFrame = field(default_factory=pd.DataFrame)
    transfer: pd.DataFrame = field(default_factory=pd.DataFrame)
    motions: pd.DataFrame = field(default_factory=pd.DataFrame)
    robustness: pd.DataFrame = field(default_factory=pd.DataFrame)
    claims: pd.DataFrame = field(default_factory=pd.DataFrame)
    computed: int = 0
    cached: int = 0
    failed: int = 0     # runs stored as "failed" (their task raised), of
    total: int = 0      # every run the contest read

    def all_failed(self) -> bool:
        """True if every run failed: the contest has nothing to show."""
        return self.total > 0 and self.failed == self.total

    def front(self, condition: str, damper: str) -> list[Point]:
        return pareto(self.points.get((condition, damper), []))

    def read(self, condition: str, damper: str, budget: float) -> Point | None:
        limit = budget * self.rigid[condition].error
        return reading(self.points.get((condition, damper), []), limit)


class _Runner:
    """Runs configs through the one runner, keeping every stored run and its measure by
    label, so that each round asks only for what is new."""

    def __init__(self, store: RunStore, executor: Executor | None, force: bool,
                 retry_failed: bool, progress: Callable[[ProgressState], None] | None) -> None:
        self.store, self.executor = store, executor
        self.force, self.retry_failed, self.progress = force, retry_failed, progress
        self.runs: dict[str, StoredRun] = {}
        self.measures: dict[str, Measure] = {}
        self.computed = self.cached = 0

    def ensure(self, configs: Mapping[str, dict[str, Any]]) -> None:
        todo = {k: c for k, c in configs.items() if k not in self.runs}
        if not todo:
            return
        report = run_points(todo, self.store, self.executor, force=self.force,
                            retry_failed=self.retry_failed, progress=self.progress)
        report.raise_if_lost("contest")
        self.computed += len(report.computed)
        self.cached += len(report.cached)
        for k, run in report.runs.items():
            self.runs[k] = run
            self.measures[k] = measure(run)


#: A transferred point "carries over" when it is stable and within the budget in the condition
#: it is run in and leaves at most 1 / CARRY_OVER times the vibration of the damper's own
#: reading there: the claims file's scale, where a change of an RMS amplitude by less than 20 %
#: is hard to see on a plotted time series (experiments/claims.toml's header).
CARRY_OVER = 0.8


def _key(cond: Condition, label: str) -> str:
    return f"{cond.name}/{label}"


def first_round_configs(spec: ContestSpec, signs: SignMatrices) -> dict[str, dict[str, Any]]:
    """The configs of the contest's first round (every declared grid at ``grid_seeds`` seeds,
    the rigid reference and the NN's calibrated point in every condition): what
    ``repro reproduce`` hands to its workers ahead of the contest's turn."""
    configs: dict[str, dict[str, Any]] = {}
    axes = {(c.name, d): _initial_axis(damper_kind(d), spec.per_decade)
            for c in spec.conditions for d in spec.dampers}
    for cond in spec.conditions:
        configs.update(_reference_configs(spec, cond, signs))
        for d in spec.dampers:
            configs.update(_grid_configs(spec, cond, d, axes[(cond.name, d)], {}, signs))
    return configs


def _initial_axis(kind: DamperKind, per_decade: int) -> Axis:
    return Axis({t.key: axis_values(t, per_decade) for t in kind.tunables},
                {t.key: 0 for t in kind.tunables}, {t.key: False for t in kind.tunables})


def _seeds(spec: ContestSpec, kind: DamperKind, label: str, topped: set[str]) -> int:
    if not kind.seeded:
        return 1
    return spec.front_seeds if label in topped else spec.grid_seeds


#: Run configs already built, by their key in the contest (``<condition>/<label>``): a config
#: takes milliseconds (parameters, trajectory check, the bounds' designs), and every round of
#: the rule asks for the earlier rounds' configs again.
ConfigCache = dict[str, dict[str, Any]]


def _cached(cache: ConfigCache | None, key: str,
            build: Callable[[], dict[str, Any]]) -> dict[str, Any]:
    if cache is None:
        return build()
    if key not in cache:
        cache[key] = build()
    return cache[key]


def _grid_configs(spec: ContestSpec, cond: Condition, damper: str, axis: Axis,
                  topped: Mapping[str, set[str]], signs: SignMatrices,
                  cache: ConfigCache | None = None) -> dict[str, dict[str, Any]]:
    kind = damper_kind(damper)
    out = {}
    for point in grid_points(kind, axis):
        label = point_label(damper, kind, point)
        for s in range(_seeds(spec, kind, label, topped.get(cond.name, set()))):
            key = _key(cond, seed_label(label, s))
            out[key] = _cached(cache, key, lambda p=point, s=s: point_config(
                spec, cond, damper, p, s, signs))
    return out


def _reference_configs(spec: ContestSpec, cond: Condition, signs: SignMatrices,
                       cache: ConfigCache | None = None) -> dict[str, dict[str, Any]]:
    key = _key(cond, "none")
    out = {key: _cached(cache, key, lambda: point_config(spec, cond, "none", {}, 0, signs))}
    if "nn" in spec.dampers:
        for s in range(spec.front_seeds):
            key = _key(cond, seed_label(CALIBRATED, s))
            out[key] = _cached(cache, key, lambda s=s: point_config(
                spec, cond, "nn", {}, s, signs, label=CALIBRATED))
    return out


def _point(runner: _Runner, spec: ContestSpec, cond: Condition, damper: str,
           values: Mapping[str, float], label: str, seeds: int) -> Point:
    keys = [_key(cond, seed_label(label, s)) for s in range(seeds)]
    return aggregate(cond.name, damper, label, values, [runner.runs[k] for k in keys],
                     [runner.measures[k] for k in keys])


def run_contest(spec: ContestSpec | None = None, store: RunStore | None = None,
                executor: Executor | None = None, *, force: bool = False,
                retry_failed: bool = False,
                progress: Callable[[ProgressState], None] | None = None,
                echo: Callable[[str], None] | None = None) -> ContestResult:
    """Run (what is not stored of) the contest and read it (see the module docstring)."""
    spec = spec if spec is not None else load_contest_spec()
    store = store if store is not None else RunStore()
    say = echo or (lambda line: None)
    signs = stored_signs(store)
    runner = _Runner(store, executor, force, retry_failed, progress)
    kinds = {d: damper_kind(d) for d in spec.dampers}
    axes = {(c.name, d): _initial_axis(kinds[d], spec.per_decade)
            for c in spec.conditions for d in spec.dampers}
    topped: dict[str, set[str]] = {c.name: set() for c in spec.conditions}
    cache: ConfigCache = {}

    def all_configs() -> dict[str, dict[str, Any]]:
        configs: dict[str, dict[str, Any]] = {}
        for cond in spec.conditions:
            configs.update(_reference_configs(spec, cond, signs, cache))
            for d in spec.dampers:
                configs.update(_grid_configs(spec, cond, d, axes[(cond.name, d)], topped,
                                             signs, cache))
        return configs

    def points_of(cond: Condition, d: str) -> list[Point]:
        kind = kinds[d]
        out = []
        for values in grid_points(kind, axes[(cond.name, d)]):
            label = point_label(d, kind, values)
            out.append(_point(runner, spec, cond, d, values, label,
                              _seeds(spec, kind, label, topped[cond.name])))
        return out

    # 1. the grids, extended upwards while stable at their largest values
    rounds = 0
    while True:
        rounds += 1
        runner.ensure(all_configs())
        grew = False
        for cond in spec.conditions:
            for d in spec.dampers:
                grew |= extend(axes[(cond.name, d)], kinds[d], points_of(cond, d),
                               spec.per_decade, spec.max_extensions)
        if not grew:
            break
        say(f"contest: round {rounds}: grids extended where their largest values were stable")
    # 2. seeded dampers: the front's points topped up to front_seeds, the front read again
    for _ in range(spec.front_rounds):
        more = False
        for cond in spec.conditions:
            for d in spec.dampers:
                if not kinds[d].seeded:
                    continue
                for p in pareto(points_of(cond, d)):
                    if p.label not in topped[cond.name]:
                        topped[cond.name].add(p.label)
                        more = True
        if not more:
            break
        runner.ensure(all_configs())
    points = {(c.name, d): points_of(c, d) for c in spec.conditions for d in spec.dampers}
    rigid = {c.name: _point(runner, spec, c, "none", {}, "none", 1) for c in spec.conditions}
    calibrated = ({c.name: _point(runner, spec, c, "nn", {}, CALIBRATED, spec.front_seeds)
                   for c in spec.conditions} if "nn" in spec.dampers else {})
    result = ContestResult(spec, points, rigid, calibrated, axes)
    # 3. transfer: each damper's reading in one condition run in the others
    transfer_configs: dict[str, dict[str, Any]] = {}
    chosen: list[tuple[str, str, float, Point]] = []
    for src in spec.conditions:
        for d in spec.dampers:
            for b in spec.budgets:
                p = result.read(src.name, d, b)
                if p is None:
                    continue
                chosen.append((src.name, d, b, p))
                seeds = spec.front_seeds if kinds[d].seeded else 1
                for dst in spec.conditions:
                    for s in range(seeds):
                        key = _key(dst, seed_label(p.label, s))
                        transfer_configs[key] = _cached(
                            cache, key, lambda dst=dst, d=d, p=p, s=s: point_config(
                                spec, dst, d, p.values, s, signs))
    runner.ensure(transfer_configs)
    result.readings = readings_table(result)
    rows = []
    for src, d, b, p in chosen:
        seeds = spec.front_seeds if kinds[d].seeded else 1
        for dst in spec.conditions:
            q = _point(runner, spec, dst, d, p.values, p.label, seeds)
            own = result.read(dst.name, d, b)
            r0 = rigid[dst.name]
            within = bool(q.stable and q.error <= b * r0.error)
            rows.append({
                "damper": d, "budget": b, "tuned_in": src, "run_in": dst.name,
                "point": p.label, "seeds": q.seeds, "stable_seeds": q.stable_seeds,
                "vibration_ratio": q.vibration / r0.vibration if q.stable else math.nan,
                "error_ratio": q.error / r0.error if q.stable else math.nan,
                "within_budget": within,
                "own_point": own.label if own else "",
                "own_vibration_ratio": own.vibration / r0.vibration if own else math.nan,
                "carries_over": bool(within and own is not None
                                     and CARRY_OVER * q.vibration <= own.vibration)})
    result.transfer = pd.DataFrame(rows)
    result.motions = _run_motions(spec, result, runner, signs, cache)
    result.robustness = _run_robustness(spec, result, runner, signs, cache)
    result.claims = judge_claims(result)
    result.computed, result.cached = runner.computed, runner.cached
    result.total = len(runner.runs)
    result.failed = sum(r.status == "failed" for r in runner.runs.values())
    return result


def motion_condition(cond: Condition, motion: Motion) -> Condition:
    """``cond`` with its motion varied (its name ``<condition> / <motion>``)."""
    params = cond.params.replace(**motion.overrides) if motion.overrides else cond.params
    return Condition(name=f"{cond.name} / {motion.name}", trajectory=cond.trajectory,
                     duration=cond.duration, overrides={**cond.overrides, **motion.overrides},
                     params=params, why=motion.why,
                     deflection_reference=cond.deflection_reference)


def _run_motions(spec: ContestSpec, result: ContestResult, runner: _Runner,
                 signs: SignMatrices, cache: ConfigCache) -> pd.DataFrame:
    """Issue 26's axis: in each condition of ``spec.motions_in``, every motion variant run
    with rigid-body control and with each damper at the point it is read at on the unshaped
    motion at the first budget (tuned once, then the motion shaped: what a user of a tuned
    damper does; a seeded damper over ``grid_seeds`` seeds, as a grid point: these are
    readings, not verdicts); the move time, the vibration over the unshaped motion's
    rigid-body control and the error over the same motion's rigid-body control."""
    if not spec.motions or not spec.motions_in:
        return pd.DataFrame()
    b0 = spec.budgets[0]
    plan: list[tuple[Condition, Condition, str, Point | None]] = []
    configs: dict[str, dict[str, Any]] = {}
    designed = Motion("as designed", {}, "the condition's own motion, for reference")
    for name in spec.motions_in:
        base = spec.condition(name)
        for motion in (designed, *spec.motions):
            cond = motion_condition(base, motion)
            key = _key(cond, "none")
            configs[key] = _cached(cache, key, lambda c=cond: point_config(spec, c, "none", {},
                                                                           0, signs))
            plan.append((base, cond, "none", None))
            for d in spec.dampers:
                p = result.read(base.name, d, b0)
                if p is None:
                    continue
                plan.append((base, cond, d, p))
                for s in range(spec.grid_seeds if damper_kind(d).seeded else 1):
                    key = _key(cond, seed_label(p.label, s))
                    configs[key] = _cached(cache, key, lambda c=cond, d=d, p=p, s=s:
                                           point_config(spec, c, d, p.values, s, signs))
    runner.ensure(configs)
    rows = []
    rigid_of: dict[str, Point] = {}
    for _, cond, d, _ in plan:
        if d == "none":
            rigid_of[cond.name] = _point(runner, spec, cond, "none", {}, "none", 1)
    for base, cond, d, p in plan:
        seeds = spec.grid_seeds if d != "none" and damper_kind(d).seeded else 1
        q = rigid_of[cond.name] if p is None else _point(runner, spec, cond, d, p.values,
                                                        p.label, seeds)
        r_base, r_here = result.rigid[base.name], rigid_of[cond.name]
        run = q.runs[0]
        rows.append({
            "condition": base.name, "motion": cond.name[len(base.name) + 3:],
            "move_time_s": float(run.motion_time), "damper": d,
            "point": "" if p is None else p.label, "seeds": q.seeds,
            "stable_seeds": q.stable_seeds,
            "vibration_m": q.vibration if q.stable else math.nan,
            "vibration_ratio": q.vibration / r_base.vibration if q.stable else math.nan,
            "vibration_p10_ratio": q.vibration_p10 / r_base.vibration if q.stable else math.nan,
            "vibration_p90_ratio": q.vibration_p90 / r_base.vibration if q.stable else math.nan,
            "error_ratio": q.error / r_here.error if q.stable and r_here.stable else math.nan,
            "within_budget": bool(q.stable and r_here.stable and q.error <= b0 * r_here.error),
            "budget": b0})
    return pd.DataFrame(rows)


def _run_robustness(spec: ContestSpec, result: ContestResult, runner: _Runner,
                    signs: SignMatrices, cache: ConfigCache) -> pd.DataFrame:
    """Issue 26 item 5: the motion variants and the dampers under the Monte Carlo's perturbed
    plants (``experiments/montecarlo.toml``'s draws, sample i the same as the Monte Carlo's):
    the shapers stay designed on the nominal modes (``trajectories.shaper_frequencies``) while
    the plant's modes shift, and each damper keeps its point tuned on the nominal plant. Only
    the dampers without a design-time plant model (the PD, the NN, a user's) run here: the
    bounds would be designed anew on each perturbed plant, which no shaper or tuned gain is.
    Vibration over the same plant's rigid-body control on the unshaped motion."""
    if spec.robustness_plants < 1 or not spec.motions or not spec.motions_in:
        return pd.DataFrame()
    from repro.studies.montecarlo import draw_sample, load_montecarlo_spec, perturbed_params

    mc = load_montecarlo_spec()
    b0 = spec.budgets[0]
    dampers = [d for d in spec.dampers if not damper_kind(d).design]
    designed = Motion("as designed", {}, "the condition's own motion")
    rows = []
    plan = []
    configs: dict[str, dict[str, Any]] = {}
    for name in spec.motions_in:
        base = spec.condition(name)
        for i in range(spec.robustness_plants):
            draw = draw_sample(mc, i)
            plant = perturbed_params(base.params, draw, mc.vary_nn_seed)
            pcond = Condition(name=f"{base.name} / plant {i}", trajectory=base.trajectory,
                              duration=base.duration, overrides=dict(base.overrides),
                              params=plant, why="Monte Carlo plant",
                              deflection_reference=base.deflection_reference)
            for motion in (designed, *spec.motions):
                cond = motion_condition(pcond, motion)
                entries = [("none", {}, "none")] + [
                    (d, p.values, p.label) for d in dampers
                    if (p := result.read(base.name, d, b0)) is not None]
                for d, values, label in entries:
                    key = _key(cond, label)
                    configs[key] = _cached(cache, key, lambda c=cond, d=d, v=values:
                                           point_config(spec, c, d, v, 0, signs))
                    plan.append((base.name, i, motion.name, cond, d, values, label))
    runner.ensure(configs)
    rigid: dict[tuple[str, int], Point] = {}
    for cname, i, mname, cond, d, _, _ in plan:
        if d == "none" and mname == designed.name:
            rigid[(cname, i)] = _point(runner, spec, cond, "none", {}, "none", 1)
    for cname, i, mname, cond, d, values, label in plan:
        q = _point(runner, spec, cond, d, values, label, 1)
        r0 = rigid[(cname, i)]
        ok = q.stable and r0.stable
        rows.append({"condition": cname, "plant": i, "motion": mname, "damper": d,
                     "point": label if d != "none" else "",
                     "move_time_s": float(q.runs[0].motion_time),
                     "vibration_m": q.vibration if q.stable else math.nan,
                     "vibration_ratio": q.vibration / r0.vibration if ok else math.nan,
                     "stable": q.stable})
    return pd.DataFrame(rows)


def robustness_lines(robustness: pd.DataFrame) -> list[str]:
    """Per condition, motion and damper: the median and p10-p90 over the perturbed plants of
    the vibration over each plant's own unshaped rigid-body control, and how many stayed
    stable."""
    if robustness is None or robustness.empty:
        return []
    out = []
    for (cond, motion, d), grp in robustness.groupby(["condition", "motion", "damper"],
                                                     sort=False):
        x = grp.vibration_ratio.dropna()
        if len(x):
            out.append(f"[{cond}] {motion}, {'rigid' if d == 'none' else d}: "
                       f"{metric_name('vibration_ratio')} median over plants "
                       f"{x.median():.2f} (p10-p90 {x.quantile(0.1):.2f}-{x.quantile(0.9):.2f})"
                       f" over {len(grp)} perturbed plants, {int(grp.stable.sum())} stable")
        else:
            out.append(f"[{cond}] {motion}, {d}: unstable on every perturbed plant")
    return out


ADDED_TABLE = "contest_added.csv"


def place_runs(result: ContestResult, names: Sequence[str], store: RunStore,
               executor: Executor | None = None) -> pd.DataFrame:
    """Experiments' runs named ``EXPERIMENT:LABEL`` placed on the contest's axes (``repro
    contest --add``): each run (computed if it is not stored) is read in the condition with
    the same trajectory, duration and computed-torque gains, as the contest reads its points:
    vibration and error over that condition's rigid-body control, and whether it is within
    each budget. A one-line :class:`ParamsError` if a name is bad or no condition matches."""
    from repro.runs.experiment import load_experiment

    rows = []
    for name in names:
        if ":" not in name:
            raise ParamsError(f"--add {name}: expected EXPERIMENT:LABEL (e.g. fig8:nn)")
        exp_name, label = name.rsplit(":", 1)
        exp = load_experiment(exp_name)
        try:
            spec = exp.run(label)
        except KeyError:
            raise ParamsError(f"--add {name}: experiment {exp.name} has no run labelled "
                              f"{label!r}") from None
        c = exp.params.controller
        match = [cond for cond in result.spec.conditions
                 if cond.trajectory == spec.trajectory and cond.duration == spec.duration
                 and np.array_equal(cond.params.controller.kp, c.kp)
                 and np.array_equal(cond.params.controller.kv, c.kv)]
        if not match:
            raise ParamsError(f"--add {name}: no condition of the contest has its trajectory "
                              f"({spec.trajectory}), duration ({spec.duration:g} s) and "
                              f"computed-torque gains")
        cond = match[0]
        report = run_points({name: run_config(exp, spec, stored_signs(store))}, store,
                            executor)
        report.raise_if_lost("run")
        m = measure(report.runs[name])
        r0 = result.rigid[cond.name]
        row = {"run": name, "condition": cond.name, "status": m.status,
               "vibration_m": m.vibration, "dynamic_error_rad": m.error,
               "vibration_ratio": m.vibration / r0.vibration,
               "error_ratio": m.error / r0.error}
        for b in result.spec.budgets:
            row[f"within_{b:g}x"] = bool(m.status == "ok" and m.error <= b * r0.error)
        rows.append(row)
    return pd.DataFrame(rows)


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


def motion_lines(motions: pd.DataFrame) -> list[str]:
    """Per condition: the least vibration at each motion, and what the NN adds on top of each
    motion (its vibration over rigid-body control's on the same motion)."""
    if motions.empty:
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
            if len(rigid) and len(nn) and math.isfinite(rigid.iloc[0].vibration_ratio):
                r0, r1 = rigid.iloc[0], nn.iloc[0]
                adds = r1.vibration_ratio / r0.vibration_ratio
                out.append(f"[{cond}] {motion} (move {r0.move_time_s:.2f} s) "
                           f"{metric_name('vibration_ratio')}: rigid "
                           f"{r0.vibration_ratio:.2f}, NN {seeds_text(int(r1.get('seeds', 1)))} "
                           f"{r1.vibration_ratio:.2f} (NN / rigid on this motion {adds:.2f})")
    return out


# ---------------------------------------------------------------------------------------------
# Tables


def points_table(result: ContestResult) -> pd.DataFrame:
    """One row per point of every damper in every condition (SI units), with whether it is on
    its damper's front, plus the rigid and calibrated references."""
    rows = []

    def row(p: Point, on_front: bool, role: str) -> dict[str, Any]:
        return {"condition": p.condition, "damper": p.damper, "role": role, "label": p.label,
                "values": ";".join(f"{k}={v:g}" for k, v in p.values.items()),
                "seeds": p.seeds, "stable_seeds": p.stable_seeds, "stable": p.stable,
                "vibration_m": p.vibration, "vibration_p10_m": p.vibration_p10,
                "vibration_p90_m": p.vibration_p90, "dynamic_error_rad": p.error,
                "dynamic_error_p10_rad": p.error_p10, "dynamic_error_p90_rad": p.error_p90,
                "on_front": on_front}

    for pts in result.points.values():
        front = {p.label for p in pareto(pts)}
        rows += [row(p, p.label in front, "grid") for p in pts]
    rows += [row(p, False, "rigid") for p in result.rigid.values()]
    rows += [row(p, False, "calibrated") for p in result.calibrated.values()]
    return pd.DataFrame(rows)


def grids_table(result: ContestResult) -> pd.DataFrame:
    """Each damper's grid in each condition: per tunable its values, the extension steps the
    rule took and whether instability bounded it (False: the cap was reached while stable)."""
    rows = []
    for (cname, d), axis in result.axes.items():
        for t in damper_kind(d).tunables:
            rows.append({"condition": cname, "damper": d, "parameter": t.key,
                         "symbol": t.symbol, "unit": t.unit,
                         "declared": f"{t.low:g} .. {t.high:g}" + (" and 0" if t.zero else ""),
                         "values": " ".join(f"{v:g}" for v in axis.values[t.key]),
                         "extensions": axis.extensions[t.key],
                         "bounded_by_instability": axis.bounded[t.key]})
    return pd.DataFrame(rows)


def readings_table(result: ContestResult) -> pd.DataFrame:
    """Each damper (and the NN's calibrated point) read at each budget in each condition:
    the point, its vibration and error and their ratios to rigid-body control's."""
    rows = []
    for cond in result.spec.conditions:
        r0 = result.rigid[cond.name]
        for b in result.spec.budgets:
            entries: list[tuple[str, Point | None]] = [
                (d, result.read(cond.name, d, b)) for d in result.spec.dampers]
            if cond.name in result.calibrated:
                entries.append(("nn (calibrated)", result.calibrated[cond.name]))
            for name, p in entries:
                ok = p is not None and p.stable
                within = bool(ok and p.error <= b * r0.error)
                rows.append({
                    "condition": cond.name, "budget": b, "damper": name,
                    "point": p.label if p else "",
                    "values": ";".join(f"{k}={v:g}" for k, v in p.values.items()) if p else "",
                    "seeds": p.seeds if p else 0,
                    "vibration_m": p.vibration if ok else math.nan,
                    "vibration_p10_m": p.vibration_p10 if ok else math.nan,
                    "vibration_p90_m": p.vibration_p90 if ok else math.nan,
                    "dynamic_error_rad": p.error if ok else math.nan,
                    "vibration_ratio": p.vibration / r0.vibration if ok else math.nan,
                    "error_ratio": p.error / r0.error if ok else math.nan,
                    "within_budget": within,
                    "rigid_vibration_m": r0.vibration, "rigid_error_rad": r0.error})
    return pd.DataFrame(rows)


# ---------------------------------------------------------------------------------------------
# The claims, per condition


def _claim_runs(claim: Claim, nn: Point, reference: Point) -> dict[str, dict[str, StoredRun]]:
    """The runs a metric claim reads, under its own labels: the NN's seeds as ``<run>``,
    ``<run>.s1`` ..., the reference (and band reference) as the claim names them."""
    labels = {seed_label(claim.run, i): run for i, run in enumerate(nn.runs)}
    for lb in (claim.reference, claim.band_reference):
        if lb:
            labels[lb] = reference.runs[0]
    return {claim.experiment: labels}


def _grid_verdict(claim: GridClaim, nn: Point, reference: Point, against: str
                  ) -> tuple[str, float, str]:
    """nn-vs-best-pd / nn-vs-rigid on the contest's points: the NN's median vibration over the
    reference's below ``max_ratio`` (strictly for the PD, at most for rigid), "inconclusive"
    when fewer than :data:`SEED_AGREEMENT` of the seeds agree or both are within the noise."""
    limit = claim.thresholds["max_ratio"]
    if not reference.stable:
        return "n/a", math.nan, f"{against} reference not stable"
    if not nn.stable:
        return "fail", math.nan, f"{nn.seeds - nn.stable_seeds} of {nn.seeds} NN seeds unstable"
    ratio = nn.vibration / reference.vibration if reference.vibration > 0 else math.inf
    strict = against == "pd"

    def ok(v: float) -> bool:
        r = v / reference.vibration if reference.vibration > 0 else math.inf
        return r < limit if strict else r <= limit

    verdict_ok = ok(nn.vibration)
    per_seed = [ok(measure(run).vibration) for run in nn.runs]
    agree = sum(x == verdict_ok for x in per_seed) / len(per_seed)
    note = f"median of {nn.seeds} seeds, {sum(per_seed)}/{len(per_seed)} seeds pass"
    floor = reading_noise_rms(nn.runs[0].config)
    level = grid_noise_level((nn.vibration, reference.vibration), floor)
    if level < NOISE_MULTIPLE:
        return "inconclusive", ratio, note + f"; within the noise ({level:.2f} x floor)"
    if agree < SEED_AGREEMENT:
        return "inconclusive", ratio, note + f"; only {agree:.0%} agree"
    return ("pass" if verdict_ok else "fail"), ratio, note


def judge_claims(result: ContestResult) -> pd.DataFrame:
    """Every claim of ``spec.claims`` judged in every condition at every budget, on the NN's
    tuned point (its reading at the budget) and on its calibrated point, against rigid-body
    control or the PD's reading at the same budget (the claim's own criterion, window and
    threshold from ``experiments/claims.toml``)."""
    spec = result.spec
    if "nn" not in spec.dampers or not spec.claims:
        return pd.DataFrame()
    claims = {c.id: c for c in load_claims()}
    rows = []
    for cond in spec.conditions:
        rigid = result.rigid[cond.name]
        for b in spec.budgets:
            pd_point = result.read(cond.name, "pd", b) if "pd" in spec.dampers else None
            tuned = result.read(cond.name, "nn", b)
            for which, nn in (("tuned", tuned), ("calibrated", result.calibrated[cond.name])):
                for cid, against in spec.claims.items():
                    claim = claims.get(cid)
                    ref = rigid if against == "rigid" else pd_point
                    base = {"condition": cond.name, "budget": b, "nn": which, "claim": cid,
                            "against": against,
                            "nn_point": nn.label if nn else "", "reference": ref.label if ref
                            else ""}
                    if claim is None:
                        rows.append({**base, "verdict": "n/a", "value": math.nan,
                                     "note": "no such claim in experiments/claims.toml"})
                        continue
                    if nn is None or ref is None:
                        rows.append({**base, "verdict": "n/a", "value": math.nan,
                                     "note": "no point within the budget"})
                        continue
                    if isinstance(claim, GridClaim):
                        verdict, value, note = _grid_verdict(claim, nn, ref, against)
                    else:
                        res = evaluate_claim(claim, _claim_runs(claim, nn, ref))
                        verdict = res.verdict
                        value = max(res.values.values()) if res.values else math.nan
                        note = res.note
                    if which == "calibrated" and not (nn.stable and nn.error <= b * rigid.error):
                        note = (note + "; " if note else "") + "outside the budget"
                    rows.append({**base, "verdict": verdict, "value": value, "note": note})
    return pd.DataFrame(rows)


def claim_counts(claims: pd.DataFrame) -> pd.DataFrame:
    """Per claim, budget and NN point: in how many conditions it holds (k of n), fails, or is
    inconclusive / n/a."""
    if claims.empty:
        return claims
    g = claims.groupby(["claim", "budget", "nn"], sort=False)
    return g.verdict.agg(
        holds=lambda v: int((v == "pass").sum()), fails=lambda v: int((v == "fail").sum()),
        undecided=lambda v: int((~v.isin(["pass", "fail"])).sum()), conditions="size"
    ).reset_index()


def write_contest_tables(result: ContestResult, data_dir: str | Path) -> list[Path]:
    """``contest_points.csv``, ``contest_grids.csv``, ``contest_readings.csv``,
    ``contest_transfer.csv``, ``contest_claims.csv``, ``contest_motions.csv`` and
    ``contest_robustness.csv`` under ``data_dir`` (SI units), written atomically."""
    d = Path(data_dir)
    return [atomic_write_text(d / POINTS_TABLE, points_table(result).to_csv(index=False)),
            atomic_write_text(d / GRIDS_TABLE, grids_table(result).to_csv(index=False)),
            atomic_write_text(d / READINGS_TABLE, result.readings.to_csv(index=False)),
            atomic_write_text(d / TRANSFER_TABLE, result.transfer.to_csv(index=False)),
            atomic_write_text(d / CLAIMS_TABLE, result.claims.to_csv(index=False)),
            atomic_write_text(d / MOTIONS_TABLE, result.motions.to_csv(index=False)),
            # always written (empty when not run), so no earlier contest's robustness is
            # read as this one's
            atomic_write_text(d / ROBUSTNESS_TABLE, result.robustness.to_csv(index=False))]


def read_contest_tables(data_dir: str | Path) -> dict[str, pd.DataFrame]:
    """The tables :func:`write_contest_tables` wrote, by name (``points``, ``grids``,
    ``readings``, ``transfer``, ``claims``); FileNotFoundError if one is missing."""
    d = Path(data_dir)
    names = {"points": POINTS_TABLE, "grids": GRIDS_TABLE, "readings": READINGS_TABLE,
             "transfer": TRANSFER_TABLE, "claims": CLAIMS_TABLE, "motions": MOTIONS_TABLE,
             "robustness": ROBUSTNESS_TABLE}
    out = {}
    for name, file in names.items():
        try:
            out[name] = pd.read_csv(d / file, keep_default_na=True).fillna(
                {"note": "", "point": "", "values": "", "own_point": ""})
        except pd.errors.EmptyDataError:
            out[name] = pd.DataFrame()
    return out


# ---------------------------------------------------------------------------------------------
# In words


def _ratio_text(row: Mapping[str, Any]) -> str:
    if not row.get("point") or not math.isfinite(row.get("vibration_ratio", math.nan)):
        return "no stable point within the budget"
    spread, seeds = "", int(row.get("seeds", 1))
    if seeds > 1:
        lo = row["vibration_p10_m"] / row["rigid_vibration_m"]
        hi = row["vibration_p90_m"] / row["rigid_vibration_m"]
        spread = f" (p10-p90 {lo:.2f}-{hi:.2f})"
    seeded = seeds > 1 or str(row.get("damper", "")) == CALIBRATED
    return (f"{value_text('vibration_ratio', row['vibration_ratio'], 2, seeds if seeded else None)}"
            f"{spread} at {row['point']}, "
            f"{value_text('error_ratio', row['error_ratio'], 2, seeds if seeded else None)}")


def carry_over_lines(transfer: pd.DataFrame) -> list[str]:
    """Per damper and budget: in how many of its transfers to another condition its tuned
    point carries over (:data:`CARRY_OVER`)."""
    if transfer.empty:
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
    """The contest's findings: per condition and budget each damper's vibration ratio to
    rigid-body control (:data:`VIBRATION_METRIC`) and its error ratio; the transfer; the claims'
    counts."""
    lines = [f"{metric_name('vibration_ratio')} = {VIBRATION_METRIC} / rigid-body control's "
             f"in the same condition", f"{metric_name('error_ratio')} = {ERROR_METRIC} / "
             f"rigid-body control's in the same condition"]
    for (cond, b), grp in readings.groupby(["condition", "budget"], sort=False):
        r0 = grp.iloc[0]
        lines.append(f"[{cond}] budget {b:g}x rigid's {metric_name('dynamic_error')} (rigid: "
                     f"{value_text('dynamic_error', r0.rigid_error_rad, 2)}; "
                     f"{value_text('residual_vibration', r0.rigid_vibration_m)}):")
        for row in grp.to_dict("records"):
            lines.append(f"  {row['damper']:<16} {_ratio_text(row)}")
    if not transfer.empty:
        lines.append(f"transfer ({metric_name('vibration_ratio')} in the condition run, the "
                     f"damper's own reading there in brackets; * = outside the budget there):")
        for row in transfer[transfer.tuned_in != transfer.run_in].to_dict("records"):
            mark = "" if row["within_budget"] else " *"
            lines.append(f"  {row['damper']} @ {row['budget']:g}x tuned in {row['tuned_in']} "
                         f"({row['point']}), run in {row['run_in']}: "
                         f"{row['vibration_ratio']:.2f}{mark} [{row['own_vibration_ratio']:.2f}]")
    for line in carry_over_lines(transfer):
        lines.append(line)
    lines += motion_lines(motions if motions is not None else pd.DataFrame())
    lines += robustness_lines(robustness if robustness is not None else pd.DataFrame())
    for row in claim_counts(claims).to_dict("records"):
        lines.append(f"claim {row['claim']} (NN {row['nn']}, budget {row['budget']:g}x): holds "
                     f"in {row['holds']} of {row['conditions']} conditions, fails in "
                     f"{row['fails']}, undecided in {row['undecided']}")
    return lines
