"""The units study (issue 13 section 3): under which units of delta do the paper's three
statements on the PD damper of eq. 13 hold together?

The paper gives K_dp and K_dv without units. In SI (delta in m and rad) its gains produce a tiny
fraction of the computed torque, so statements such as "K_dp = 8 is negligible" pass by
construction. This study runs the same statements at every scale of ``damper.delta_units``
(lengths m, cm, mm; angles rad, mrad, deg; :data:`repro.model.params.DELTA_UNITS`):

1. **negligible**: K_dp = 8, K_dv = 0 barely suppresses vibration on T1-fast (Fig. 7): the
   claims file's own criterion (``units.negligible_claim``, ``fig7-negligible``);
2. **best**: K_dp = 4, K_dv = 0.25 is the best combination (section III, Fig. 9, on T2): on a
   small grid of the paper's gain magnitudes it is stable and no stable point has a residual
   vibration below ``best_tolerance`` times its own;
3. **larger unstable**: some point with gains a few times larger (``units.larger``) is unstable
   on T1-fast (section V).

Choosing the units so that the paper's statements hold is a *reading* of the paper, not a
measurement: a scale where all three hold is the units under which the paper's text is
consistent with this model, not evidence that the authors used them.

Every point is a run through the one runner (:func:`repro.runs.executors.run_points`) with
configs built by :func:`repro.studies.sweep.grid_configs` (one per trajectory, the others
equal to its configs with the gains changed, :func:`with_gains`) or
:func:`repro.runs.experiment.run_config`. Points with K_dp = K_dv = 0 are run once, in SI: with
zero gains the units multiply nothing, so they are the same closed loop at every scale. The
study's numbers are in ``experiments/units.toml``.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from repro.analysis.claims import Claim, evaluate_claim, load_claims
from repro.analysis.grid import gain_label, point_metrics
from repro.analysis.metric_registry import name as metric_name
from repro.fileio import atomic_write_text
from repro.identify.signs import SignMatrices
from repro.model.params import (
    DELTA_UNITS,
    EXPERIMENTS_DIR,
    Params,
    ParamsError,
    delta_unit_scale,
)
from repro.runs.executors import Executor, PointsReport, ProgressState, run_points
from repro.runs.experiment import load_experiment, run_config, stored_signs
from repro.runs.store import RunStore, StoredRun
from repro.studies.study_file import number, read_study_file
from repro.studies.sweep import grid_configs

#: The units study's file.
UNITS_FILE = EXPERIMENTS_DIR / "units.toml"
#: The table the study writes under the data directory.
TABLE_NAME = "units_study.csv"
#: Verdict of a statement whose runs were not run (pruned).
NOT_RUN = "not run"
#: The units' names for the table: m-rad is spelled SI in damper.delta_units.
CANONICAL = {"SI": "m-rad"}

Gains = tuple[float, float]


# ---------------------------------------------------------------------------------------------
# The study file


@dataclass(frozen=True)
class UnitsSpec:
    """The study: scales (``damper.delta_units`` names), the three statements' settings
    (gains in N m/[delta] and N m s/[delta] of the scale), durations (s) per trajectory."""

    params: Params
    scales: tuple[str, ...]
    negligible_claim: str
    best_trajectory: str
    best_kdp: tuple[float, ...]
    best_kdv: tuple[float, ...]
    best_point: Gains
    best_tolerance: float
    larger: tuple[Gains, ...]
    larger_trajectory: str
    durations: dict[str, float]
    prune: bool
    path: Path = UNITS_FILE

    def claim(self) -> Claim:
        """Statement (1)'s claim from the claims file."""
        for c in load_claims(evidence="runs"):
            if c.id == self.negligible_claim:
                return c
        raise ParamsError(f"{self.path}: units.negligible_claim: no claim "
                          f"{self.negligible_claim!r} checked on runs in the claims file")


def load_units_spec(path: str | Path = UNITS_FILE, *, scales: Sequence[str] | None = None,
                    best_kdp: Sequence[float] | None = None,
                    best_kdv: Sequence[float] | None = None,
                    larger: Sequence[Gains] | None = None,
                    durations: Mapping[str, float] | None = None,
                    prune: bool | None = None) -> UnitsSpec:
    """The study of a study file (default ``experiments/units.toml``) with optional overrides
    (the tests' tiny subsets). Errors are one-line :class:`ParamsError`."""
    from repro.loop.trajectories import TRAJECTORY_NAMES

    params, v, path = read_study_file(path, "units")
    where = f"{path}: units"

    def floats(key: str, given: Sequence[float] | None) -> tuple[float, ...]:
        raw = given if given is not None else v.get(key)
        if not isinstance(raw, list | tuple) or not raw:
            raise ParamsError(f"{where}.{key}: expected a non-empty list of gains")
        return tuple(number({key: x}, key, where, 0.0) for x in raw)

    names = tuple(scales if scales is not None else v.get("scales", ()))
    if not names:
        raise ParamsError(f"{where}.scales: expected a non-empty list")
    for s in names:
        if s not in DELTA_UNITS:
            raise ParamsError(f"{where}.scales: unknown units {s!r} (known: "
                              f"{', '.join(DELTA_UNITS)})")
    pairs = larger if larger is not None else v.get("larger")
    if not isinstance(pairs, list | tuple) or not pairs or any(
            not isinstance(p, list | tuple) or len(p) != 2 for p in pairs):
        raise ParamsError(f"{where}.larger: expected a list of [K_dp, K_dv] pairs")
    best = v.get("best_point")
    if not isinstance(best, list | tuple) or len(best) != 2:
        raise ParamsError(f"{where}.best_point: expected [K_dp, K_dv]")
    spec_best = (number({"k": best[0]}, "k", where, 0.0), number({"k": best[1]}, "k", where, 0.0))
    kdp, kdv = floats("best_kdp", best_kdp), floats("best_kdv", best_kdv)
    if spec_best[0] not in kdp or spec_best[1] not in kdv:
        raise ParamsError(f"{where}.best_point: {spec_best} is not on the grid")
    trajs = {}
    for key in ("best_trajectory", "larger_trajectory"):
        t = v.get(key)
        if t not in TRAJECTORY_NAMES or t == "hold":
            raise ParamsError(f"{where}.{key}: unknown trajectory {t!r}")
        trajs[key] = str(t)
    dur = dict(durations) if durations is not None else {
        k: float(x) for k, x in dict(v.get("duration", {})).items()}
    for t in trajs.values():
        if not dur.get(t, 0) > 0:
            raise ParamsError(f"{where}.duration.{t}: missing or not > 0")
    spec = UnitsSpec(params=params, scales=names,
                     negligible_claim=str(v.get("negligible_claim", "")),
                     best_trajectory=trajs["best_trajectory"], best_kdp=kdp, best_kdv=kdv,
                     best_point=spec_best,
                     best_tolerance=number(v, "best_tolerance", where, 0.0),
                     larger=tuple((float(p), float(q)) for p, q in pairs),
                     larger_trajectory=trajs["larger_trajectory"], durations=dur,
                     prune=bool(v.get("prune", False) if prune is None else prune), path=path)
    spec.claim()  # fails early on an unknown claim
    return spec


# ---------------------------------------------------------------------------------------------
# The statements, evaluated on runs (never simulate)


@dataclass(frozen=True)
class Statement:
    """One statement at one scale: verdict ("pass", "fail", "n/a", "not run"), its main number
    (``value``) and the measurement in words."""

    verdict: str
    value: float = math.nan
    text: str = ""

    @property
    def holds(self) -> bool:
        return self.verdict == "pass"


def negligible_statement(claim: Claim, runs: Mapping[str, StoredRun]) -> Statement:
    """Statement (1): the claims file's criterion ``claim`` on its experiment's ``runs`` by
    label; value = the least ratio over its signals."""
    result = evaluate_claim(claim, {claim.experiment: dict(runs)})
    value = min(result.values.values()) if result.values else math.nan
    return Statement(result.verdict, value, f"{result.measured()} ({claim.op} "
                                            f"{claim.threshold_text()})")


def best_statement(points: Mapping[Gains, StoredRun], best: Gains, tolerance: float
                   ) -> Statement:
    """Statement (2) on a grid of runs by (K_dp, K_dv): ``best`` is stable and no stable point's
    residual vibration (:func:`repro.analysis.grid.point_metrics`) is below ``tolerance`` times
    its own. value = least stable vibration / best's (>= ``tolerance``: holds)."""
    metrics = {g: point_metrics(r) for g, r in points.items()}
    m = metrics[best]
    if not m.stable:
        return Statement("fail", 0.0, f"{gain_label(*best)} is {m.status}")
    ok = {g: x.vibration for g, x in metrics.items() if x.stable and math.isfinite(x.vibration)}
    if best not in ok or not ok[best] > 0:
        return Statement("n/a", math.nan, f"{gain_label(*best)}'s vibration is not defined")
    least = min(ok, key=lambda g: (ok[g], g))
    ratio = ok[least] / ok[best]
    unstable = sum(not x.stable for x in metrics.values())
    verdict = "pass" if ratio >= tolerance else "fail"
    return Statement(verdict, ratio, f"{metric_name('residual_vibration')}: least "
                                     f"{gain_label(*least)} {1e3 * ok[least]:.4g} mm / "
                                     f"{gain_label(*best)} {1e3 * ok[best]:.4g} mm = "
                                     f"{ratio:.3g} (>= {tolerance:g}); {unstable} of "
                                     f"{len(metrics)} points unstable")


def larger_statement(points: Mapping[Gains, StoredRun]) -> Statement:
    """Statement (3): at least one of the larger-gain runs is unstable. value = how many."""
    status = {g: r.status for g, r in points.items()}
    bad = [g for g, s in status.items() if s == "unstable"]
    failed = [g for g, s in status.items() if s == "failed"]
    text = (f"{len(bad)} of {len(status)} unstable"
            + (f" ({', '.join(gain_label(*g) for g in bad)})" if bad else ""))
    if failed:
        text += f"; {len(failed)} failed"
    if bad:
        return Statement("pass", float(len(bad)), text)
    return Statement("n/a" if failed else "fail", 0.0, text)


def all_three(statements: Sequence[Statement]) -> str:
    """The three together: pass if all pass, fail if one fails, else n/a (or not run)."""
    verdicts = [s.verdict for s in statements]
    if all(v == "pass" for v in verdicts):
        return "pass"
    if "fail" in verdicts:
        return "fail"
    return NOT_RUN if NOT_RUN in verdicts else "n/a"


# ---------------------------------------------------------------------------------------------
# The runs


def at_units(params: Params, units: str, kdp: float = 1.0, kdv: float = 1.0) -> Params:
    """``params`` with the gains acting in ``units``; SI for zero gains (the units multiply
    nothing there, so one SI run stands for every scale)."""
    return params.replace(**{"damper.delta_units": "SI" if kdp == kdv == 0 else units})


def with_gains(template: Mapping[str, Any], units: str, kdp: float, kdv: float
               ) -> dict[str, Any]:
    """A PD run's config: ``template`` (a :func:`repro.studies.sweep.grid_configs` config of the
    same trajectory and parameters) with the gains ``kdp``, ``kdv`` acting in ``units`` (SI for
    zero gains, :func:`at_units`). Equal to what ``grid_configs`` builds for that point (tested),
    without rebuilding the trajectory for every point (T2's costs about 0.3 s)."""
    config = copy.deepcopy(dict(template))
    config["params"]["damper"].update(kdp=float(kdp), kdv=float(kdv),
                                      delta_units="SI" if kdp == kdv == 0 else units)
    config["run"].update(label=gain_label(kdp, kdv), kdp=float(kdp), kdv=float(kdv))
    return config


def template_config(params: Params, trajectory: str, duration: float, signs: SignMatrices
                    ) -> dict[str, Any]:
    """The K_dp = K_dv = 0 config of ``grid_configs`` on ``trajectory`` (the template of
    :func:`with_gains`)."""
    return grid_configs(params, trajectory, duration, [0.0], [0.0], signs=signs)[
        f"{trajectory}/{gain_label(0.0, 0.0)}"]


def point_configs(template: Mapping[str, Any], units: str, gains: Sequence[Gains],
                  prefix: str = "") -> dict[Gains, tuple[str, dict[str, Any]]]:
    """PD runs at ``gains`` in ``units`` (:func:`with_gains`), by gains: their key
    ``<prefix><trajectory>/<label>`` and config."""
    trajectory = template["run"]["trajectory"]
    return {(p, v): (f"{prefix}{trajectory}/{gain_label(p, v)}",
                     with_gains(template, units, p, v)) for p, v in gains}


def negligible_configs(claim: Claim, units: str, signs: SignMatrices
                       ) -> dict[str, tuple[str, dict[str, Any]]]:
    """The runs statement (1)'s claim needs, from its experiment (``experiments/fig7.toml``)
    with the gains in ``units``: by label, their key and config."""
    exp = load_experiment(claim.experiment)
    out = {}
    for label in claim.runs_needed():
        run = exp.run(label)
        e = dataclasses.replace(exp, params=at_units(exp.params, units, run.kdp, run.kdv))
        out[label] = (f"{units}/{exp.name}/{label}", run_config(e, run, signs))
    return out


@dataclass
class ScaleResult:
    """The three statements at one scale."""

    units: str
    negligible: Statement
    best: Statement
    larger: Statement

    @property
    def verdict(self) -> str:
        return all_three([self.negligible, self.best, self.larger])

    @property
    def count(self) -> int:
        """How many of the three hold."""
        return sum(s.holds for s in (self.negligible, self.best, self.larger))


@dataclass
class UnitsStudy:
    """The study's result: one row per scale, the runs (``runs[units]["fig7"|"fig9"]`` by
    figure label, for the alternative panels), run counts and time (s)."""

    spec: UnitsSpec
    scales: list[ScaleResult]
    runs: dict[str, dict[str, dict[str, StoredRun]]] = field(default_factory=dict)
    computed: int = 0
    cached: int = 0
    points: int = 0
    failed: int = 0  # distinct points whose stored run is "failed"
    elapsed: float = 0.0

    def passing(self) -> list[str]:
        """The scales where all three statements hold."""
        return [s.units for s in self.scales if s.verdict == "pass"]


def _first_stage(spec: UnitsSpec, signs: SignMatrices) -> tuple[dict[str, Any], ...]:
    """Stage 1's configs: the templates by trajectory, and by scale the runs of statement 1
    (label -> (run label, config)) and of statement 3 (gains -> (run label, config))."""
    templates = {t: template_config(spec.params, t, spec.durations[t], signs)
                 for t in (spec.larger_trajectory, spec.best_trajectory)}
    claim = spec.claim()
    neg = {u: negligible_configs(claim, u, signs) for u in spec.scales}
    big = {u: point_configs(templates[spec.larger_trajectory], u, spec.larger, prefix=f"{u}/")
           for u in spec.scales}
    return templates, neg, big


def _first_stage_configs(spec: UnitsSpec, neg: dict[str, Any],
                         big: dict[str, Any]) -> dict[str, dict[str, Any]]:
    return {k: c for u in spec.scales for k, c in [*neg[u].values(), *big[u].values()]}


def first_stage_configs(spec: UnitsSpec, signs: SignMatrices) -> dict[str, dict[str, Any]]:
    """The configs :func:`units_study` computes first (statements 1 and 3 at every scale), by
    run label: known before any run is done, so they can be computed ahead."""
    _, neg, big = _first_stage(spec, signs)
    return _first_stage_configs(spec, neg, big)


#: The run label of Fig. 9's NN run in the study's second stage.
_NN_KEY = "SI/fig9/nn"


def _second_stage(spec: UnitsSpec, claim: Claim, signs: SignMatrices,
                  templates: dict[str, Any], neg: dict[str, Any], big: dict[str, Any],
                  runs1: Mapping[str, StoredRun]) -> tuple[dict[str, Statement],
                                                           dict[str, Statement],
                                                           dict[str, Any], dict[str, Any]]:
    """From the first stage's runs: statements 1 and 3 by scale, statement 2's grid by scale
    (gains -> (run label, config); with ``spec.prune`` only where 1 and 3 hold) and the second
    stage's configs by run label (the grids and Fig. 9's NN run)."""
    s1 = {u: negligible_statement(claim, {lb: runs1[k] for lb, (k, _) in neg[u].items()})
          for u in spec.scales}
    s3 = {u: larger_statement({g: runs1[k] for g, (k, _) in big[u].items()})
          for u in spec.scales}
    gridded = [u for u in spec.scales if not spec.prune or (s1[u].holds and s3[u].holds)]
    grid_gains = [(p, v) for p in spec.best_kdp for v in spec.best_kdv]
    grid = {u: point_configs(templates[spec.best_trajectory], u, grid_gains, prefix=f"{u}/")
            for u in gridded}
    stage2 = {k: c for u in gridded for k, c in grid[u].values()}
    fig9 = load_experiment("fig9")
    stage2[_NN_KEY] = run_config(fig9, fig9.run("nn"), signs)
    return s1, s3, grid, stage2


def prefetch_second_stage(spec: UnitsSpec, store: RunStore, executor: Executor) -> int:
    """Take the first stage's runs now (from the store, or from the executor's workers if they
    were handed there ahead, :func:`first_stage_configs`; computing what is missing) and hand
    the second stage's missing points to ``executor`` ahead of its turn; how many were handed
    (0 if the executor does not prefetch or a first-stage point was lost: the study's turn
    then runs and reports them as usual). :func:`units_study` finds the first stage stored."""
    if not executor.prefetches:
        return 0
    from repro.runs.executors import prefetch_points

    signs = stored_signs(store)
    templates, neg, big = _first_stage(spec, signs)
    report = run_points(_first_stage_configs(spec, neg, big), store, executor)
    if report.lost:
        return 0
    stage2 = _second_stage(spec, spec.claim(), signs, templates, neg, big, report.runs)[3]
    return prefetch_points(stage2, store, executor)


def units_study(spec: UnitsSpec | None = None, store: RunStore | None = None,
                executor: Executor | None = None, *, force: bool = False,
                retry_failed: bool = False,
                progress: Callable[[ProgressState], None] | None = None) -> UnitsStudy:
    """Run (what is not stored of) the units study and evaluate the three statements at every
    scale. Stage 1: statements (1) and (3) at every scale; stage 2: statement (2)'s grid at
    every scale (with ``spec.prune``: only where (1) and (3) hold), plus the NN run of Fig. 9
    for the alternative panels. Raises ``LookupError`` if some points were lost."""
    spec = spec if spec is not None else load_units_spec()
    store = store if store is not None else RunStore()
    signs = stored_signs(store)
    claim = spec.claim()
    start = time.perf_counter()
    reports: list[PointsReport] = []

    def run(configs: dict[str, dict[str, Any]], what: str) -> dict[str, StoredRun]:
        report = run_points(configs, store, executor, force=force, retry_failed=retry_failed,
                            progress=progress)
        report.raise_if_lost(f"units study ({what})")
        reports.append(report)
        return report.runs

    templates, neg, big = _first_stage(spec, signs)
    stage1 = _first_stage_configs(spec, neg, big)
    runs1 = run(stage1, "statements 1 and 3")
    s1, s3, grid, stage2 = _second_stage(spec, claim, signs, templates, neg, big, runs1)
    runs2 = run(stage2, "statement 2")

    out = UnitsStudy(spec, [])
    for u in spec.scales:
        s2 = (best_statement({g: runs2[k] for g, (k, _) in grid[u].items()}, spec.best_point,
                             spec.best_tolerance)
              if u in grid else Statement(NOT_RUN, math.nan, "pruned: (1) or (3) fails"))
        out.scales.append(ScaleResult(u, s1[u], s2, s3[u]))
        fig7_runs = {lb: runs1[k] for lb, (k, _) in neg[u].items()}
        out.runs[u] = {"fig7": fig7_runs}
        best_run = f"{gain_label(*spec.best_point)}"
        if u in grid:
            out.runs[u]["fig9"] = {"nn": runs2[_NN_KEY],
                                   best_run: runs2[grid[u][spec.best_point][0]]}
    configs = {**stage1, **stage2}

    def distinct(labels: Sequence[str]) -> int:
        return len({store.key_for(configs[lb]) for lb in labels})

    out.computed = distinct([lb for r in reports for lb in r.computed])
    out.cached = distinct([lb for r in reports for lb in r.cached])
    out.points = distinct(list(configs))
    out.failed = distinct([lb for r in reports for lb in r.failed])
    out.elapsed = time.perf_counter() - start
    return out


# ---------------------------------------------------------------------------------------------
# The table


#: The table's columns.
TABLE_COLUMNS = ["scale", "delta_units", "length_factor", "angle_factor",
                 "negligible_value", "negligible_verdict", "negligible_text",
                 "best_value", "best_verdict", "best_text",
                 "larger_value", "larger_verdict", "larger_text", "holding", "all_three"]


def study_table(study: UnitsStudy) -> pd.DataFrame:
    """One row per scale: its factors from SI, each statement's value, verdict and
    measurement, how many hold, and the verdict of the three together."""
    rows = []
    for s in study.scales:
        length, angle, _ = delta_unit_scale(s.units)
        row: dict[str, Any] = {"scale": CANONICAL.get(s.units, s.units), "delta_units": s.units,
                               "length_factor": length, "angle_factor": angle}
        for name, st in (("negligible", s.negligible), ("best", s.best),
                         ("larger", s.larger)):
            row.update({f"{name}_value": st.value, f"{name}_verdict": st.verdict,
                        f"{name}_text": st.text})
        row.update(holding=s.count, all_three=s.verdict)
        rows.append(row)
    return pd.DataFrame(rows, columns=TABLE_COLUMNS)


def write_units_table(study: UnitsStudy, data_dir: str | Path) -> Path:
    """``<data_dir>/units_study.csv`` (written atomically)."""
    return atomic_write_text(Path(data_dir) / TABLE_NAME, study_table(study).to_csv(index=False))


def read_units_table(data_dir: str | Path) -> pd.DataFrame:
    """The table :func:`write_units_table` wrote (``FileNotFoundError`` if absent,
    ``ValueError`` if a column is missing)."""
    path = Path(data_dir) / TABLE_NAME
    t = pd.read_csv(path, keep_default_na=False, na_values=["nan", "NaN", ""],
                    dtype={c: str for c in TABLE_COLUMNS if c.endswith(("_text", "_verdict"))
                           or c in ("scale", "delta_units", "all_three")})
    missing = sorted(set(TABLE_COLUMNS) - set(t.columns))
    if missing:
        raise ValueError(f"{path}: missing column(s) {', '.join(missing)}")
    for c in TABLE_COLUMNS:
        if c.endswith("_text"):
            t[c] = t[c].fillna("")
    return t


def summary_lines(study: UnitsStudy) -> list[str]:
    """The study's answer in a few lines."""
    lines = [f"{s.units:8s} (1) {s.negligible.verdict:7s} {s.negligible.text}; "
             f"(2) {s.best.verdict:7s} {s.best.text}; (3) {s.larger.verdict:7s} "
             f"{s.larger.text}; all three: {s.verdict}" for s in study.scales]
    ok = study.passing()
    lines.append("all three hold at: " + (", ".join(ok) if ok else "no scale"))
    lines.append(f"{study.points} runs ({study.computed} computed, {study.cached} stored "
                 f"before) in {study.elapsed:.1f} s")
    return lines
