"""The contest's study file (``experiments/contest.toml``): its operating conditions, motion
variants, dampers, the tuning rule's numbers and the claims it judges; errors are one-line
:class:`repro.model.params.ParamsError` naming the file and the key."""

from __future__ import annotations

import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from repro.control.registry import damper_kind, resolve_damper_name
from repro.model.params import (
    EXPERIMENTS_DIR,
    MAX_DURATION,
    Params,
    ParamsError,
    check_one_sample,
)
from repro.studies.study_file import number, read_study_file

#: The contest's study file.
CONTEST_FILE = EXPERIMENTS_DIR / "contest.toml"
#: The cap on realisations per point (a typo of 5000 would cost hours before any output).
MAX_REALISATIONS = 100
#: The rule's numbers where a study file leaves them out (the shipped file's, with its reasons).
DEFAULTS = {"realisations": 5, "holdout": 10, "refine_rounds": 12}
#: The cap on refinement rounds (a search with no new point to try stops by itself; 20 rounds
#: of halvings are 1e-6 of a decade, far below the 3 significant digits of a parameter).
MAX_ROUNDS = 20
#: The cap on a damper's first grid in a condition (the product of its tunables' axis
#: lengths). The built-ins' largest at the finest 20 a decade is the PD's 62 x 62 = 3844 (the
#: LQG's 101 x 21 = 2121); each point runs `realisations` (5) runs of ~1 s of computing, so
#: 10,000 points are ~14 h on one core before the search refines: a larger grid is a typo (a
#: user's range of many decades, too many tunables), refused before anything runs.
MAX_GRID_POINTS = 10_000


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
    """What the contest runs (see ``experiments/contest.toml`` for each number's reason).

    ``realisations`` (R): every evaluated point runs on realisations 0 .. R-1 (realisation i =
    sensor-noise seed ``sensors.seed + i`` and, for a seeded damper, network seed ``nn.seed +
    i``); ``holdout`` (H): each chosen point is read again on realisations R .. R+H-1, which
    the search never saw; ``refine_rounds``: the cap on the search's refinement rounds, the
    same for every damper; ``check``: whether the convergence check runs (one more round at
    doubled effort after the search stopped)."""

    params: Params
    conditions: tuple[Condition, ...]
    dampers: tuple[str, ...]
    per_decade: int
    max_extensions: int
    realisations: int
    holdout: int
    refine_rounds: int
    budgets: tuple[float, ...]
    deflection_reference: str
    claims: dict[str, str]
    path: Path = CONTEST_FILE
    motions: tuple[Motion, ...] = ()
    motions_in: tuple[str, ...] = ()   # the conditions whose motion is varied
    robustness_plants: int = 0         # Monte Carlo plants the motion variants also run on
    check: bool = True
    contains: dict[str, tuple[str, ...]] | None = None  # a bound's family members' dampers

    def condition(self, name: str) -> Condition:
        for c in self.conditions:
            if c.name == name:
                return c
        raise KeyError(name)

    @property
    def search_realisations(self) -> tuple[int, ...]:
        return tuple(range(self.realisations))

    @property
    def holdout_realisations(self) -> tuple[int, ...]:
        return tuple(range(self.realisations, self.realisations + self.holdout))

    def members(self, damper: str) -> tuple[str, ...]:
        """The contest's dampers whose every point is also a point of ``damper``'s family
        (the PD's gains are static gains on the same signal: ``sof`` contains ``pd``)."""
        return tuple(d for d in (self.contains or {}).get(damper, ()) if d in self.dampers)


def _duration(entry: Any, where: str) -> float:
    value = entry.get("value") if isinstance(entry, dict) else entry
    if isinstance(value, bool) or not isinstance(value, int | float) or not (
            0 < value <= MAX_DURATION):
        raise ParamsError(f"{where}: expected a duration in s, 0 < d <= {MAX_DURATION:g}")
    return float(value)


CONDITION_KEYS = ("deflection_reference", "duration", "name", "overrides", "trajectory", "why")


def _condition(e: Any, at: str, params: Params) -> Condition:
    """One ``[[conditions]]`` table."""
    from repro.loop.trajectories import TRAJECTORY_NAMES

    if not isinstance(e, dict):
        raise ParamsError(f"{at}: expected a table")
    unknown = set(e) - set(CONDITION_KEYS)
    if unknown:
        raise ParamsError(f"{at}.{sorted(unknown)[0]}: unknown key (known: "
                          f"{', '.join(CONDITION_KEYS)})")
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
    duration = _duration(e.get("duration"), f"{at}.duration")
    check_one_sample(duration, cparams, f"{at}.duration")
    return Condition(name=name, trajectory=traj, duration=duration,
                     overrides=dict(overrides), params=cparams, why=str(e.get("why", "")),
                     deflection_reference=cref)


def _conditions(raw: dict[str, Any], path: Path, params: Params,
                only: Sequence[str] | None) -> list[Condition]:
    entries = raw.get("conditions")
    if not isinstance(entries, list) or not entries:
        raise ParamsError(f"{path}: conditions: expected at least one [[conditions]] table")
    conds = [_condition(e, f"{path}: conditions[{i}]", params) for i, e in enumerate(entries)]
    names = [c.name for c in conds]
    if len(set(names)) != len(names):
        raise ParamsError(f"{path}: conditions: names must be unique")
    if only:
        missing = [c for c in only if c not in names]
        if missing:
            raise ParamsError(f"{path}: no condition {missing[0]!r} (known: {', '.join(names)})")
        conds = [c for c in conds if c.name in only]
    return conds


def _motions(raw: dict[str, Any], path: Path, params: Params) -> list[Motion]:
    motions = []
    for i, e in enumerate(raw.get("motions", [])):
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
    return motions


def _dampers(v: dict[str, Any], where: str, path: Path,
             dampers: Sequence[str] | None) -> tuple[str, ...]:
    # a user's file damper is relative to the study file (or, given here, to the working
    # directory), made absolute as the experiments' runs are
    names = tuple(resolve_damper_name(d) for d in dampers) if dampers else tuple(
        resolve_damper_name(d, Path(path).parent) for d in v.get("dampers", ["pd", "nn"]))
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        given = "--damper" if dampers else f"{where}.dampers"
        raise ParamsError(f"{given}: {twice[0]!r} is named twice (each damper once)")
    for d in names:
        try:
            kind = damper_kind(d)
        except ValueError as err:
            raise ParamsError(f"{where}.dampers: {err}") from None
        if kind.build is None:
            raise ParamsError(f"{where}.dampers: {d!r} is rigid-body control, every "
                              f"condition's reference already")
    return names


def _check_grids(dampers: Sequence[str], per_decade: int, where: str) -> None:
    """Every damper's first grid at ``per_decade`` at most :data:`MAX_GRID_POINTS` points."""
    from repro.studies.contest.search import axis_values

    for d in dampers:
        tunables = damper_kind(d).tunables
        sizes = [len(axis_values(t, per_decade)) for t in tunables]
        if math.prod(sizes) > MAX_GRID_POINTS:
            axes = " x ".join(f"{t.symbol} {n}" for t, n in zip(tunables, sizes, strict=True))
            raise ParamsError(f"{where}.dampers: {d}: its grid at {per_decade} a decade is "
                              f"{axes} = {math.prod(sizes)} points, more than "
                              f"{MAX_GRID_POINTS} (fewer tunables, narrower ranges or a "
                              f"smaller per_decade)")


def _rule_numbers(v: dict[str, Any], where: str) -> dict[str, Any]:
    """The tuning rule's numbers and the budgets, checked."""
    budgets = v.get("budgets", [1.0, 1.5])
    if (not isinstance(budgets, list) or not budgets
            or not all(isinstance(b, int | float) and not isinstance(b, bool) and b > 0
                       for b in budgets)):
        raise ParamsError(f"{where}.budgets: expected a list of positive numbers")
    ref = v.get("deflection_reference", "high-pass")
    if ref not in ("high-pass", "initial-rest"):
        raise ParamsError(f"{where}.deflection_reference: 'high-pass' or 'initial-rest'")
    claims = {str(k): str(x) for k, x in dict(v.get("claims", {})).items()}
    for cid, against in claims.items():
        if against not in ("rigid", "pd"):
            raise ParamsError(f"{where}.claims.{cid}: 'rigid' or 'pd', got {against!r}")
    contains = {str(k): tuple(str(x) for x in (xs if isinstance(xs, list) else [xs]))
                for k, xs in dict(v.get("contains", {})).items()}
    return {"budgets": tuple(sorted(float(b) for b in budgets)), "deflection_reference": ref,
            "claims": claims, "contains": contains}


def _count(v: dict[str, Any], key: str, where: str, given: int | None, low: int, high: int,
           default: int | None = None) -> int:
    if given is not None:
        value = given
    elif key not in v and default is not None:
        value = default
    else:
        value = int(number(v, key, where, low, True))
    if not low <= value <= high:
        raise ParamsError(f"{where}.{key}: expected an integer in {low} .. {high}, got {value}")
    return int(value)


def load_contest_spec(path: str | Path = CONTEST_FILE, *, per_decade: int | None = None,
                      realisations: int | None = None, holdout: int | None = None,
                      refine_rounds: int | None = None, check: bool | None = None,
                      conditions: Sequence[str] | None = None,
                      dampers: Sequence[str] | None = None,
                      with_motions: bool = True,
                      robustness_plants: int | None = None) -> ContestSpec:
    """The contest of a study file (default ``experiments/contest.toml``), with optional
    overrides (``with_motions=False``: without its motion variants)."""
    params, v, path = read_study_file(path, "contest")
    where = f"{path}: contest"
    raw = tomllib.loads(Path(path).read_text())
    conds = _conditions(raw, Path(path), params, conditions)
    names_d = _dampers(v, where, Path(path), dampers)
    motions = _motions(raw, Path(path), params) if with_motions else []
    motions_in = tuple(v.get("motions_in", [])) if motions else ()
    unknown = [c for c in motions_in if c not in [x.name for x in conds]]
    if unknown:
        motions_in = tuple(c for c in motions_in if c not in unknown)
        if conditions is None:
            raise ParamsError(f"{where}.motions_in: no condition {unknown[0]!r}")
    _check_grids(names_d, _count(v, "per_decade", where, per_decade, 1, 20, 1), where)
    plants = robustness_plants if robustness_plants is not None else int(
        number(v, "robustness_plants", where, 0, True)) if "robustness_plants" in v else 0
    return ContestSpec(
        params=params, conditions=tuple(conds), dampers=names_d,
        per_decade=_count(v, "per_decade", where, per_decade, 1, 20, 1),
        max_extensions=_count(v, "max_extensions", where, None, 0, 10, 0),
        realisations=_count(v, "realisations", where, realisations, 1, MAX_REALISATIONS,
                            DEFAULTS["realisations"]),
        holdout=_count(v, "holdout", where, holdout, 1, MAX_REALISATIONS, DEFAULTS["holdout"]),
        refine_rounds=_count(v, "refine_rounds", where, refine_rounds, 0, MAX_ROUNDS,
                             DEFAULTS["refine_rounds"]),
        check=bool(v.get("check", True)) if check is None else bool(check),
        path=Path(path), motions=tuple(motions), motions_in=motions_in,
        robustness_plants=int(plants), **_rule_numbers(v, where))
