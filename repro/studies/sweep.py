"""PD gain sweep (issue 7): a grid over (K_dp, K_dv) of eq. 13, its stability boundary, the best
PD point, the NN on the same axes, and the claims of sections III.A and V checked on it.

Each grid point is one closed-loop run in the run store (same store, same cache as the
experiments, :func:`repro.runs.experiment.run_config` dicts with ``damper.kdp``/``kdv`` set), so a
sweep that is interrupted resumes where it stopped, and a sweep already run is only re-read.
Unstable points stop early (``repro.loop.simulate``) and are mapped as unstable; a point whose run
raises is stored as failed with its reason (:func:`repro.runs.executors.run_points`).

The gains act on the deflections in ``damper.delta_units`` (SI by default, where the paper's
K_dp = 4 or 8 and K_dv = 0.25 are tiny), hence a log-spaced grid from 0.1 to 1e4 plus 0. The
study's numbers are in ``experiments/sweep.toml``; the claims in
``experiments/claims_sweep.toml``.

Measures of one run (:func:`point_metrics`; local to the studies until ``repro.analysis.metrics`` is
merged): residual vibration of rope sensors m2 and m3 (eq. 8) after the motion, RMS about their
mean, combined and with the sensor-noise floor removed (m); RMS joint-2/3 tracking error over
the run (rad); status.

A big sweep on a cluster (see :mod:`repro.runs.executors` for starting the workers)::

    repro sweep pd-gains --per-decade 4 --trajectory T1-fast --trajectory T2 \\
        --address tcp://SCHEDULER:8786

runs 2 x (22 x 22 + 2) = 972 points; only points not yet stored are sent to the workers.
"""

from __future__ import annotations

import math
import statistics
import tempfile
import time
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from repro.analysis.metrics import reading_noise_rms, residual_vibration, window_mask
from repro.fileio import atomic_write_text
from repro.identify.signs import SignMatrices
from repro.model.params import EXPERIMENTS_DIR, Params, ParamsError, load_params
from repro.runs.executors import (
    Executor,
    PointsReport,
    ProcessExecutor,
    ProgressState,
    SerialExecutor,
    run_points,
)
from repro.runs.experiment import Experiment, RunSpec, run_config, stored_signs
from repro.runs.store import RunStore, StoredRun

#: The sweep's study file and the claims checked on it.
SWEEP_FILE = EXPERIMENTS_DIR / "sweep.toml"
CLAIMS_FILE = EXPERIMENTS_DIR / "claims_sweep.toml"

# ---------------------------------------------------------------------------------------------
# Study files (shared by repro.studies.montecarlo and repro.studies.sensitivity)


def read_study_file(path: str | Path, table: str) -> tuple[Params, dict[str, Any], Path]:
    """A study file: ``params = "<parameter file>"`` (relative to it) and a ``[table]`` of
    entries ``{ value, unit, source }`` (or plain values). Returns the parameters, the table's
    plain values (sub-tables kept as dicts of plain values) and the path. Errors are one-line
    :class:`ParamsError`."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ParamsError(f"{path}: file not found") from None
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise ParamsError(f"{path}: cannot read ({e})") from None
    ref = data.get("params", "base.toml")
    if not isinstance(ref, str):
        raise ParamsError(f"{path}: params: must be a parameter file name")
    params = load_params(path.parent / ref)
    body = data.get(table)
    if not isinstance(body, dict):
        raise ParamsError(f"{path}: missing [{table}] table")
    return params, _plain_values(body, f"{path}: {table}"), path


def _plain_values(body: Mapping[str, Any], where: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, entry in body.items():
        if isinstance(entry, dict) and "value" in entry:
            if not isinstance(entry.get("source", entry.get("reason", "")), str):
                raise ParamsError(f"{where}.{key}: source must be a string")
            out[key] = entry["value"]
        elif isinstance(entry, dict):
            out[key] = _plain_values(entry, f"{where}.{key}")
        else:
            out[key] = entry
    return out


def _number(values: Mapping[str, Any], key: str, where: str, minimum: float | None = None,
            integer: bool = False) -> float:
    v = values.get(key)
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ParamsError(f"{where}.{key}: expected a number, got {v!r}")
    if integer and int(v) != v:
        raise ParamsError(f"{where}.{key}: expected an integer, got {v!r}")
    if minimum is not None and v < minimum:
        raise ParamsError(f"{where}.{key}: must be >= {minimum:g}, got {v!r}")
    return int(v) if integer else float(v)


# ---------------------------------------------------------------------------------------------
# The grid


def log_grid(low: float, high: float, per_decade: int, include_zero: bool = True) -> np.ndarray:
    """Gains from ``low`` to ``high`` (both > 0) with ``per_decade`` points per decade
    (rounded to 3 significant digits, so labels are exact), preceded by 0 if asked."""
    if not (low > 0 and high >= low):
        raise ParamsError(f"gain grid: need 0 < min <= max, got {low:g} .. {high:g}")
    if per_decade < 1:
        raise ParamsError("gain grid: per_decade must be >= 1")
    n = int(round(math.log10(high / low) * per_decade)) + 1
    values = [float(f"{v:.3g}") for v in np.logspace(math.log10(low), math.log10(high), n)]
    values = sorted(set(values))
    return np.array(([0.0] if include_zero else []) + values)


@dataclass(frozen=True)
class SweepSpec:
    """What to sweep: gains (in ``damper.delta_units`` of ``params``), trajectories and their
    simulated durations (s), and the best-point criterion's tracking tolerance (-)."""

    params: Params
    kdp: tuple[float, ...]
    kdv: tuple[float, ...]
    trajectories: tuple[str, ...]
    durations: dict[str, float]
    tracking_tolerance: float = 1.5
    path: Path = SWEEP_FILE

    def duration(self, trajectory: str) -> float:
        if trajectory not in self.durations:
            raise ParamsError(f"{self.path}: sweep.duration: no duration for {trajectory!r}")
        return self.durations[trajectory]

    @property
    def points(self) -> int:
        """Runs the sweep needs: the grid plus NN and rigid references, per trajectory."""
        return (len(self.kdp) * len(self.kdv) + 2) * len(self.trajectories)


def load_sweep_spec(path: str | Path = SWEEP_FILE, *, per_decade: int | None = None,
                    kdp_range: tuple[float, float] | None = None,
                    kdv_range: tuple[float, float] | None = None,
                    trajectories: Sequence[str] | None = None,
                    duration: float | None = None, params: Params | None = None) -> SweepSpec:
    """The sweep of a study file (default ``experiments/sweep.toml``) with optional overrides
    (``duration`` s replaces every trajectory's)."""
    from repro.loop.trajectories import TRAJECTORY_NAMES

    file_params, v, path = read_study_file(path, "sweep")
    where = f"{path}: sweep"
    pd_ = per_decade if per_decade is not None else _number(v, "per_decade", where, 1, True)
    lo_p, hi_p = kdp_range or (_number(v, "kdp_min", where, 0), _number(v, "kdp_max", where, 0))
    lo_v, hi_v = kdv_range or (_number(v, "kdv_min", where, 0), _number(v, "kdv_max", where, 0))
    zero = bool(v.get("include_zero", True))
    trajs = tuple(trajectories or v.get("trajectories", ["T1-fast"]))
    for t in trajs:
        if t not in TRAJECTORY_NAMES or t == "hold":
            raise ParamsError(f"{where}.trajectories: unknown trajectory {t!r} (known: "
                              f"{', '.join(n for n in TRAJECTORY_NAMES if n != 'hold')})")
    durations = {k: float(x) for k, x in dict(v.get("duration", {})).items()}
    if duration is not None:
        durations = {t: float(duration) for t in trajs}
    for t in trajs:
        if not durations.get(t, 0) > 0:
            raise ParamsError(f"{where}.duration.{t}: missing or not > 0")
    return SweepSpec(params=params or file_params,
                     kdp=tuple(log_grid(lo_p, hi_p, int(pd_), zero)),
                     kdv=tuple(log_grid(lo_v, hi_v, int(pd_), zero)),
                     trajectories=trajs, durations=durations,
                     tracking_tolerance=_number(v, "tracking_tolerance", where, 1.0), path=path)


def gain_label(kdp: float, kdv: float) -> str:
    """Run label of a grid point, e.g. ``kdp1000-kdv10`` (the pattern of fig9's
    ``kdp4-kdv0.25``)."""
    return f"kdp{kdp:g}-kdv{kdv:g}"


def grid_configs(params: Params, trajectory: str, duration: float, kdp: Sequence[float],
                 kdv: Sequence[float], prefix: str = "", signs: SignMatrices | None = None
                 ) -> dict[str, dict[str, Any]]:
    """The run configs of one sweep: every (K_dp, K_dv) with the PD damper (eq. 13), and the NN
    damper and rigid-body control alone ("none") as references; keys ``<prefix><trajectory>/
    <label>``. Seeds are the parameter set's (``sensors.seed``), identical for every point so
    the points differ only in their gains."""
    exp = Experiment(name="pd-gains", path=SWEEP_FILE, figure=0, title="PD gain sweep",
                     params=params, runs=())
    seed = params.sensors.seed
    signs = signs if signs is not None else SignMatrices()  # the grid shares one plant

    def spec(label: str, damper: str, p: float = 0.0, v: float = 0.0) -> RunSpec:
        return RunSpec(label=label, damper=damper, kdp=float(p), kdv=float(v),
                       trajectory=trajectory, duration=float(duration), seed=seed,
                       source="repro sweep pd-gains (issue 7)")

    out: dict[str, dict[str, Any]] = {}
    for p in kdp:
        for v in kdv:
            label = gain_label(p, v)
            out[f"{prefix}{trajectory}/{label}"] = run_config(exp, spec(label, "pd", p, v), signs)
    out[f"{prefix}{trajectory}/nn"] = run_config(exp, spec("nn", "nn"), signs)
    out[f"{prefix}{trajectory}/none"] = run_config(exp, spec("none", "none"), signs)
    return out


def sweep_configs(spec: SweepSpec, signs: SignMatrices | None = None
                  ) -> dict[str, dict[str, Any]]:
    """Every run config of a sweep, over its trajectories."""
    signs = signs if signs is not None else SignMatrices()
    out: dict[str, dict[str, Any]] = {}
    for traj in spec.trajectories:
        out.update(grid_configs(spec.params, traj, spec.duration(traj), spec.kdp, spec.kdv,
                                signs=signs))
    return out


# ---------------------------------------------------------------------------------------------
# Measures of one run


@dataclass(frozen=True)
class PointMetrics:
    """Measures of one stored run. Lengths m, angles rad, times s; NaN where undefined (e.g. no
    sample after the motion in an unstable run)."""

    status: str
    reason: str
    residual_m2: float      # RMS of m2 about its mean after the motion, m
    residual_m3: float
    vibration: float        # sqrt((r2^2 + r3^2) / 2 - noise^2), m
    noise_floor: float      # std of one reading's noise and quantisation, m
    joint_error: float      # RMS of theta_des - theta over joints 2 and 3 and the run, rad
    stop_time: float        # last sample, s
    wall_time: float        # s
    key: str

    @property
    def stable(self) -> bool:
        return self.status == "ok"


_COLUMNS = ["t", "m2", "m3", "theta2", "theta3", "theta_des2", "theta_des3"]


def point_metrics(stored: StoredRun) -> PointMetrics:
    """The measures of one stored run (reads only the columns it needs):
    :func:`repro.analysis.metrics.residual_vibration` after the motion and the RMS joint-2/3
    error over the run."""
    floor = reading_noise_rms(stored.config)
    status, reason = stored.status, stored.reason
    wall = float(stored.metadata.get("wall_time", math.nan))
    nan = math.nan
    if status == "failed":
        return PointMetrics(status, reason, nan, nan, nan, floor, nan, nan, wall, stored.key)
    run = stored.replaced(frame=stored.to_pandas(columns=_COLUMNS))
    t = run.t
    after = window_mask(t, stored.motion_time, math.inf)
    if status != "ok" or after.sum() < 2:
        r2 = r3 = vib = nan
    else:
        vib, r2, r3 = residual_vibration(run, stored.motion_time, math.inf)
    errors = np.concatenate([run.column(f"theta_des{j}") - run.column(f"theta{j}")
                             for j in (2, 3)])
    err = float(np.sqrt(np.mean(errors**2))) if len(errors) else nan
    return PointMetrics(status, reason, r2, r3, vib, floor, err,
                        float(t[-1]) if len(t) else nan, wall, stored.key)


# ---------------------------------------------------------------------------------------------
# One sweep's result


@dataclass
class SweepResult:
    """The grid of one trajectory. ``table``: one row per (kdp, kdv) with ``status``,
    ``reason``, ``vibration_m``, ``residual_m2_m``, ``residual_m3_m``, ``joint_error_rad``,
    ``stop_time_s``, ``wall_time_s``, ``key``; ``nn``/``rigid``: the reference runs."""

    trajectory: str
    kdp: np.ndarray
    kdv: np.ndarray
    table: pd.DataFrame
    nn: PointMetrics
    rigid: PointMetrics
    tracking_tolerance: float
    delta_units: str = "SI"
    claims: list[ClaimVerdict] = field(default_factory=list)

    def grid(self, column: str) -> np.ndarray:
        """``column`` as a (len(kdv), len(kdp)) array: rows K_dv, columns K_dp."""
        numeric = pd.api.types.is_numeric_dtype(self.table[column])
        out = np.full((len(self.kdv), len(self.kdp)), np.nan if numeric else "",
                      dtype=float if numeric else object)
        ip = {v: i for i, v in enumerate(self.kdp)}
        iv = {v: i for i, v in enumerate(self.kdv)}
        for _, row in self.table.iterrows():
            out[iv[row["kdv"]], ip[row["kdp"]]] = row[column]
        return out

    @property
    def zero_gain_error(self) -> float:
        """RMS joint error (rad) at K_dp = K_dv = 0 (the rigid run if 0 is not on the grid)."""
        z = self.table[(self.table.kdp == 0) & (self.table.kdv == 0)]
        return float(z.joint_error_rad.iloc[0]) if len(z) else self.rigid.joint_error

    @property
    def tracking_limit(self) -> float:
        """Largest RMS joint error (rad) the best point may have."""
        return self.tracking_tolerance * self.rigid.joint_error

    def best(self, constrained: bool = True) -> pd.Series | None:
        """The best PD point: least vibration among stable points (with ``constrained``: whose
        RMS joint error is within ``tracking_tolerance`` x rigid's); ties to less joint error."""
        ok = self.table[(self.table.status == "ok") & self.table.vibration_m.notna()]
        if constrained:
            ok = ok[ok.joint_error_rad <= self.tracking_limit]
        if not len(ok):
            return None
        return ok.sort_values(["vibration_m", "joint_error_rad"]).iloc[0]

    def boundary(self) -> dict[str, list[tuple[float, float | None]]]:
        """The stability boundary: for every K_dv the smallest unstable K_dp (None: all
        stable), and for every K_dp the smallest unstable K_dv."""
        bad = self.table[self.table.status == "unstable"]
        by_kdv = [(float(v), _min_or_none(bad[bad.kdv == v].kdp)) for v in self.kdv]
        by_kdp = [(float(p), _min_or_none(bad[bad.kdp == p].kdv)) for p in self.kdp]
        return {"kdp_at_kdv": by_kdv, "kdv_at_kdp": by_kdp}

    def boundary_text(self) -> str:
        """One line: where instability starts along each axis and the largest stable gains."""
        b = self.boundary()
        at_zero_v = dict(b["kdp_at_kdv"]).get(0.0, "n/a")
        at_zero_p = dict(b["kdv_at_kdp"]).get(0.0, "n/a")
        st = self.table[self.table.status == "ok"]

        def largest_stable(axis: str, other: str) -> str:
            sel = st[st[other] == 0.0][axis]
            return f"{sel.max():g}" if len(sel) else "none"

        def fmt(v: Any) -> str:
            return "none on the grid" if v is None else (v if isinstance(v, str) else f"{v:g}")

        n_bad = int((self.table.status == "unstable").sum())
        return (f"{n_bad} of {len(self.table)} points unstable; at K_dv = 0 unstable from "
                f"K_dp = {fmt(at_zero_v)} (largest stable {largest_stable('kdp', 'kdv')}); "
                f"at K_dp = 0 unstable from K_dv = {fmt(at_zero_p)} (largest stable "
                f"{largest_stable('kdv', 'kdp')}) [{self.delta_units} units]")


def _min_or_none(values: pd.Series) -> float | None:
    return float(values.min()) if len(values) else None


_TABLE = ["kdp", "kdv", "status", "reason", "vibration_m", "residual_m2_m", "residual_m3_m",
          "joint_error_rad", "stop_time_s", "wall_time_s", "key"]


def sweep_result(trajectory: str, kdp: Sequence[float], kdv: Sequence[float],
                 runs: Mapping[str, StoredRun], tracking_tolerance: float, prefix: str = "",
                 delta_units: str = "SI") -> SweepResult:
    """Assemble a :class:`SweepResult` from stored runs keyed as :func:`grid_configs` does."""
    rows = []
    for p in kdp:
        for v in kdv:
            m = point_metrics(runs[f"{prefix}{trajectory}/{gain_label(p, v)}"])
            rows.append({"kdp": float(p), "kdv": float(v), "status": m.status,
                         "reason": m.reason, "vibration_m": m.vibration,
                         "residual_m2_m": m.residual_m2, "residual_m3_m": m.residual_m3,
                         "joint_error_rad": m.joint_error, "stop_time_s": m.stop_time,
                         "wall_time_s": m.wall_time, "key": m.key})
    return SweepResult(trajectory=trajectory, kdp=np.array(kdp, float),
                       kdv=np.array(kdv, float), table=pd.DataFrame(rows, columns=_TABLE),
                       nn=point_metrics(runs[f"{prefix}{trajectory}/nn"]),
                       rigid=point_metrics(runs[f"{prefix}{trajectory}/none"]),
                       tracking_tolerance=tracking_tolerance, delta_units=delta_units)


# ---------------------------------------------------------------------------------------------
# Claims (experiments/claims_sweep.toml)


@dataclass(frozen=True)
class ClaimVerdict:
    """A claim checked on a sweep: ``verdict`` "pass", "fail" or "n/a" (cannot be evaluated,
    e.g. no stable PD point); ``measured`` and ``threshold`` as text with units."""

    id: str
    section: str
    quote: str
    criterion: str
    trajectory: str
    measured: str
    threshold: str
    verdict: str
    value: float = math.nan   # the claim's main number (for maps): see each evaluator

    @property
    def holds(self) -> bool | None:
        return {"pass": True, "fail": False}.get(self.verdict)


def load_sweep_claims(path: str | Path = CLAIMS_FILE) -> list[dict[str, Any]]:
    """The claims of ``experiments/claims_sweep.toml`` (thresholds as plain numbers)."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise ParamsError(f"{path}: cannot read ({e})") from None
    claims = []
    for i, c in enumerate(data.get("claims", [])):
        if c.get("id") not in _EVALUATORS:
            raise ParamsError(f"{path}: claims[{i}].id: unknown claim {c.get('id')!r} (known: "
                              f"{', '.join(_EVALUATORS)})")
        claims.append(_plain_values(c, f"{path}: claims[{i}]"))
    return claims


def _verdict(ok: bool | None) -> str:
    return "n/a" if ok is None else ("pass" if ok else "fail")


def _eval_unstable(r: SweepResult, c: Mapping[str, Any]) -> tuple[str, str, bool | None, float]:
    t = r.table
    bad = t[t.status == "unstable"]
    status = {(row.kdp, row.kdv): row.status for row in t.itertuples()}
    monotone = 0
    for row in bad.itertuples():
        above = [s for (p, v), s in status.items() if p >= row.kdp and v >= row.kdv]
        monotone += all(s == "unstable" for s in above)
    frac = monotone / len(bad) if len(bad) else math.nan
    stable = t[t.status == "ok"]
    base = r.zero_gain_error
    growth = float(stable.joint_error_rad.max() / base) if len(stable) and base > 0 else math.nan
    if len(stable):
        worst = stable.loc[stable.joint_error_rad.idxmax()]
        where = f" at K_dp = {worst.kdp:g}, K_dv = {worst.kdv:g}"
    else:
        where = ""
    need_f, need_g = float(c["monotone_fraction"]), float(c["error_growth"])
    measured = (f"{len(bad)} unstable of {len(t)}; {frac:.2f} of them monotone; joint error "
                f"up to {growth:.2f}x the K_d = 0 value{where}")
    threshold = f"unstable points exist, monotone >= {need_f:g}, growth >= {need_g:g}x"
    if not len(stable):
        return measured, threshold, None, growth
    ok = bool(len(bad)) and frac >= need_f and growth >= need_g
    return measured, threshold, ok, growth


def _eval_nn_best(r: SweepResult, c: Mapping[str, Any]) -> tuple[str, str, bool | None, float]:
    best = r.best()
    limit = float(c["max_ratio"])
    threshold = (f"NN stable, NN joint error <= {r.tracking_tolerance:g}x rigid, "
                 f"NN / best PD < {limit:g}")
    if best is None:
        return "no stable PD point within the tracking tolerance", threshold, None, math.nan
    ratio = _ratio(r.nn.vibration, best.vibration_m)
    nn_track = r.nn.joint_error <= r.tracking_limit
    measured = (f"NN {_mm(r.nn.vibration)} vs best PD {_mm(best.vibration_m)} mm at "
                f"K_dp = {best.kdp:g}, K_dv = {best.kdv:g} (ratio {ratio:.2f}); NN joint error "
                f"{r.nn.joint_error / r.rigid.joint_error:.2f}x rigid")
    if not r.nn.stable:
        return f"NN run {r.nn.status}", threshold, False, math.nan
    return measured, threshold, bool(nn_track and ratio < limit), ratio


def _eval_nn_rigid(r: SweepResult, c: Mapping[str, Any]) -> tuple[str, str, bool | None, float]:
    limit = float(c["max_ratio"])
    threshold = f"NN stable, NN / rigid <= {limit:g}"
    if not r.rigid.stable:
        return f"rigid run {r.rigid.status}", threshold, None, math.nan
    if not r.nn.stable:
        return f"NN run {r.nn.status}", threshold, False, math.nan
    ratio = _ratio(r.nn.vibration, r.rigid.vibration)
    measured = (f"NN {_mm(r.nn.vibration)} vs rigid {_mm(r.rigid.vibration)} mm "
                f"(ratio {ratio:.2f})")
    return measured, threshold, bool(ratio <= limit), ratio


def _ratio(a: float, b: float) -> float:
    if b > 0:
        return float(a / b)
    return 1.0 if a == b == 0 else math.inf


def _mm(x: float) -> str:
    return f"{1e3 * x:.4f}" if x == x else "nan"


_EVALUATORS: dict[str, Callable[[SweepResult, Mapping[str, Any]],
                                tuple[str, str, bool | None, float]]] = {
    "pd-gains-unstable": _eval_unstable,
    "nn-beats-best-pd": _eval_nn_best,
    "nn-damps-vs-rigid": _eval_nn_rigid,
}


def evaluate_sweep_claims(result: SweepResult,
                          claims: Sequence[Mapping[str, Any]] | None = None
                          ) -> list[ClaimVerdict]:
    """Check the claims of ``experiments/claims_sweep.toml`` on one sweep. Claims are evaluated
    on any trajectory swept; the claims file names the trajectory the paper states them for."""
    claims = load_sweep_claims() if claims is None else claims
    out = []
    for c in claims:
        measured, threshold, ok, value = _EVALUATORS[c["id"]](result, c)
        out.append(ClaimVerdict(id=c["id"], section=str(c.get("section", "")),
                                quote=c.get("quote", ""), criterion=c.get("criterion", ""),
                                trajectory=result.trajectory, measured=measured,
                                threshold=threshold, verdict=_verdict(ok), value=value))
    return out


# ---------------------------------------------------------------------------------------------
# The study


@dataclass
class SweepStudy:
    """A sweep over its trajectories and how its points were obtained."""

    spec: SweepSpec
    results: dict[str, SweepResult]
    report: PointsReport


def pd_gain_sweep(spec: SweepSpec | None = None, store: RunStore | None = None,
                  executor: Executor | None = None, *, force: bool = False,
                  retry_failed: bool = False,
                  progress: Callable[[ProgressState], None] | None = None) -> SweepStudy:
    """Run (what is not stored of) the PD gain sweep and assemble its maps and claims.

    Raises :class:`LookupError` if some points could not be computed (lost workers): they are
    not stored, so running the sweep again computes them."""
    spec = spec if spec is not None else load_sweep_spec()
    store = store if store is not None else RunStore()
    configs = sweep_configs(spec, stored_signs(store))
    report = run_points(configs, store, executor, force=force, retry_failed=retry_failed,
                        progress=progress)
    report.raise_if_lost("sweep")
    claims = load_sweep_claims()
    results = {}
    for traj in spec.trajectories:
        r = sweep_result(traj, spec.kdp, spec.kdv, report.runs, spec.tracking_tolerance,
                         delta_units=spec.params.damper.delta_units)
        r.claims = evaluate_sweep_claims(r, claims)
        results[traj] = r
    return SweepStudy(spec, results, report)


def best_pd_gains(study: SweepStudy, trajectory: str | None = None) -> tuple[float, float]:
    """(K_dp, K_dv) of the best PD point of a sweep (first trajectory by default); (0, 0) if no
    point qualifies (then PD can do no better than rigid-body control)."""
    r = study.results[trajectory or study.spec.trajectories[0]]
    best = r.best()
    return (0.0, 0.0) if best is None else (float(best.kdp), float(best.kdv))


def write_sweep_tables(study: SweepStudy, data_dir: str | Path, tag: str = "") -> list[Path]:
    """``<data_dir>/sweep_pd_<trajectory>[_<tag>].csv`` (one row per grid point, SI units, plus
    the nn and rigid rows) and ``sweep_pd_claims[_<tag>].csv``; written atomically."""
    suffix = f"_{tag}" if tag else ""
    data_dir = Path(data_dir)
    paths = []
    claims_rows = []
    for traj, r in study.results.items():
        refs = []
        for name, m in (("nn", r.nn), ("none", r.rigid)):
            refs.append({"kdp": math.nan, "kdv": math.nan, "damper": name, "status": m.status,
                         "reason": m.reason, "vibration_m": m.vibration,
                         "residual_m2_m": m.residual_m2, "residual_m3_m": m.residual_m3,
                         "joint_error_rad": m.joint_error, "stop_time_s": m.stop_time,
                         "wall_time_s": m.wall_time, "key": m.key})
        table = pd.concat([r.table.assign(damper="pd"), pd.DataFrame(refs)], ignore_index=True)
        best = r.best()
        table["best"] = False
        if best is not None:
            table.loc[(table.kdp == best.kdp) & (table.kdv == best.kdv)
                      & (table.damper == "pd"), "best"] = True
        paths.append(atomic_write_text(data_dir / f"sweep_pd_{traj}{suffix}.csv",
                                       table.to_csv(index=False)))
        claims_rows += [{"id": c.id, "trajectory": c.trajectory, "verdict": c.verdict,
                         "measured": c.measured, "threshold": c.threshold, "quote": c.quote}
                        for c in r.claims]
    paths.append(atomic_write_text(data_dir / f"sweep_pd_claims{suffix}.csv",
                                   pd.DataFrame(claims_rows).to_csv(index=False)))
    return paths


def summary_lines(study: SweepStudy) -> list[str]:
    """The sweep's findings in a few lines: boundary, best point, NN, claims."""
    lines = []
    for traj, r in study.results.items():
        lines.append(f"[{traj}] stability: {r.boundary_text()}")
        best = r.best()
        crit = (f"least vibration (m2/m3 RMS after the motion, noise floor "
                f"{1e3 * r.rigid.noise_floor:.4f} mm removed) among stable points with RMS "
                f"joint-2/3 error <= {r.tracking_tolerance:g}x rigid's "
                f"{1e3 * r.rigid.joint_error:.2f} mrad")
        if best is None:
            lines.append(f"[{traj}] best PD: none qualifies ({crit})")
        else:
            lines.append(f"[{traj}] best PD: K_dp = {best.kdp:g}, K_dv = {best.kdv:g}: "
                         f"vibration {_mm(best.vibration_m)} mm, joint error "
                         f"{1e3 * best.joint_error_rad:.2f} mrad ({crit})")
        lines.append(f"[{traj}] NN: {r.nn.status}, vibration {_mm(r.nn.vibration)} mm, joint "
                     f"error {1e3 * r.nn.joint_error:.2f} mrad; rigid only: vibration "
                     f"{_mm(r.rigid.vibration)} mm, joint error "
                     f"{1e3 * r.rigid.joint_error:.2f} mrad")
        for c in r.claims:
            lines.append(f"[{traj}] claim {c.id}: {c.verdict.upper()}: {c.measured}")
    return lines


# ---------------------------------------------------------------------------------------------
# Scaling benchmark (repro bench --sweep)


@dataclass(frozen=True)
class SweepBench:
    """Points per second of sweep points (T1-fast, stored into a scratch store) for each
    worker count, warm workers, median of ``repeats``."""

    points: int
    repeats: int
    duration: float                       # s simulated per point
    rates: dict[int, tuple[float, ...]]   # workers -> points/s of each repeat
    serial_rates: tuple[float, ...]       # in-process, points/s
    startup: dict[int, float]             # workers -> s to start the pool

    def median(self, workers: int) -> float:
        return statistics.median(self.rates[workers])

    @property
    def speedup(self) -> float:
        """Median rate with the most workers over that with 1 worker."""
        most = max(self.rates)
        return self.median(most) / self.median(1)


def bench_sweep(params: Params | None = None, workers: Sequence[int] = (1, 2), points: int = 8,
                repeats: int = 3, duration: float = 8.0,
                progress: Callable[[str], None] | None = None) -> SweepBench:
    """Time ``points`` sweep points (distinct small PD gains on T1-fast, all stable, so every
    point costs the same) on process pools of each size in ``workers``, workers started and
    warmed before timing, results stored as in a real sweep; plus in-process (serial)."""
    params = params if params is not None else load_params()
    rates: dict[int, tuple[float, ...]] = {}
    startup: dict[int, float] = {}
    batch = iter(range(10**6))
    signs = SignMatrices()  # one plant: identified once, before any timing

    def fresh(n: int, seconds: float) -> dict[str, dict[str, Any]]:
        # new gains every time: no stored run and no worker has seen them, as for the points
        # of a real sweep
        b = next(batch)
        kdp = [round(0.5 * i + 1e-3 * b, 6) for i in range(n)]
        configs = grid_configs(params, "T1-fast", seconds, kdp, [0.0], signs=signs)
        return {k: c for k, c in configs.items() if not k.endswith(("/nn", "/none"))}

    def timed(executor: Executor) -> tuple[float, ...]:
        out = []
        for i in range(repeats):
            configs = fresh(points, duration)
            with tempfile.TemporaryDirectory() as tmp:
                start = time.perf_counter()
                run_points(configs, RunStore(tmp), executor, force=True)
                out.append(points / (time.perf_counter() - start))
            if progress:
                progress(f"{executor.describe()}: repeat {i + 1}/{repeats}: "
                         f"{out[-1]:.2f} points/s")
        return tuple(out)

    serial = SerialExecutor()
    with tempfile.TemporaryDirectory() as tmp:
        run_points(fresh(1, 0.25), RunStore(tmp), serial, force=True)
    serial_rates = timed(serial)
    for n in workers:
        start = time.perf_counter()
        with ProcessExecutor(n) as pool:
            with tempfile.TemporaryDirectory() as tmp:
                # short warm-up points (2 per worker): imports, Exudyn
                run_points(fresh(2 * n, 0.25), RunStore(tmp), pool, force=True)
            startup[n] = time.perf_counter() - start
            rates[n] = timed(pool)
    return SweepBench(points=points, repeats=repeats, duration=duration, rates=rates,
                      serial_rates=serial_rates, startup=startup)


# ---------------------------------------------------------------------------------------------
# Reading the written tables back (repro.report: never simulates)


def _table_stem(path: Path) -> tuple[str, str]:
    """(trajectory or "claims", tag) of a ``sweep_pd_<trajectory>[_<tag>].csv`` file."""
    name, _, tag = path.stem[len("sweep_pd_"):].partition("_")
    return name, tag


def sweep_tags(data_dir: str | Path) -> list[str]:
    """Tags of the sweeps whose tables :func:`write_sweep_tables` wrote under ``data_dir``
    ("" for the untagged default), the default first."""
    tags = {tag for name, tag in map(_table_stem, Path(data_dir).glob("sweep_pd_*.csv"))
            if name != "claims"}
    return sorted(tags, key=lambda t: (t != "", t))


def sweep_table_paths(data_dir: str | Path, tag: str = "") -> dict[str, Path]:
    """``{trajectory: path}`` of the per-trajectory tables of one sweep under ``data_dir``."""
    out = {}
    for path in sorted(Path(data_dir).glob("sweep_pd_*.csv")):
        name, t = _table_stem(path)
        if name != "claims" and t == tag:
            out[name] = path
    return out


def stored_run_config(data_dir: str | Path, key: Any) -> dict[str, Any] | None:
    """The config of the stored run ``<data_dir>/<key>.parquet`` (metadata only), or None if
    that run file is not there or unreadable."""
    from repro.runs.store import StoreError, read_metadata

    path = Path(data_dir) / f"{key}.parquet"
    if not isinstance(key, str) or not key or not path.is_file():
        return None
    try:
        return read_metadata(path).get("config")
    except StoreError:
        return None


def read_sweep_tables(data_dir: str | Path, tag: str = "", *,
                      tracking_tolerance: float | None = None,
                      claims_file: str | Path = CLAIMS_FILE) -> dict[str, SweepResult]:
    """The :class:`SweepResult` of each trajectory of the sweep :func:`write_sweep_tables`
    wrote under ``data_dir`` (with ``tag``), with its claims from ``sweep_pd_claims[_<tag>].csv``
    (criterion and section from ``claims_file``; ``value`` is NaN). Reads only the tables and,
    where the run files are in ``data_dir`` (the run store), the references' metadata for the
    noise floor and ``damper.delta_units`` (else NaN and "SI"). ``tracking_tolerance``: the best
    point's criterion (default: ``experiments/sweep.toml``'s). Raises ``FileNotFoundError`` if no
    table is there, ``ValueError`` if a table lacks its columns or reference rows."""
    data_dir = Path(data_dir)
    paths = sweep_table_paths(data_dir, tag)
    if not paths:
        raise FileNotFoundError(f"no sweep_pd_<trajectory>{'_' + tag if tag else ''}.csv in "
                                f"{data_dir}")
    tol = (tracking_tolerance if tracking_tolerance is not None
           else load_sweep_spec().tracking_tolerance)
    known = {c["id"]: c for c in load_sweep_claims(claims_file)}
    text = {"status": str, "reason": str, "key": str, "damper": str}
    claims_path = data_dir / f"sweep_pd_claims{'_' + tag if tag else ''}.csv"
    claims = (pd.read_csv(claims_path, dtype=str, keep_default_na=False)
              if claims_path.is_file() and claims_path.stat().st_size > 1 else pd.DataFrame())
    out = {}
    for traj, path in paths.items():
        t = pd.read_csv(path, dtype=text)
        missing = sorted((set(_TABLE) | {"damper"}) - set(t.columns))
        if missing:
            raise ValueError(f"{path}: missing column(s) {', '.join(missing)}")
        t["reason"] = t["reason"].fillna("")
        grid = t[t.damper == "pd"][_TABLE].reset_index(drop=True)

        def ref(name: str, where: Path = path, table: pd.DataFrame = t) -> PointMetrics:
            rows = table[table.damper == name]
            if not len(rows):
                raise ValueError(f"{where}: no {name!r} reference row")
            row = rows.iloc[0]
            config = stored_run_config(data_dir, row["key"])
            floor = reading_noise_rms(config) if config else math.nan
            return PointMetrics(row["status"], row["reason"], float(row["residual_m2_m"]),
                                float(row["residual_m3_m"]), float(row["vibration_m"]),
                                floor, float(row["joint_error_rad"]),
                                float(row["stop_time_s"]), float(row["wall_time_s"]),
                                str(row["key"]))

        nn, rigid = ref("nn"), ref("none")
        config = stored_run_config(data_dir, rigid.key)
        units = str(config["params"]["damper"].get("delta_units", "SI")) if config else "SI"
        r = SweepResult(trajectory=traj, kdp=np.array(sorted(grid.kdp.unique()), float),
                        kdv=np.array(sorted(grid.kdv.unique()), float), table=grid, nn=nn,
                        rigid=rigid, tracking_tolerance=tol, delta_units=units)
        if len(claims):
            for c in claims[claims.trajectory == traj].to_dict("records"):
                spec = known.get(c["id"], {})
                r.claims.append(ClaimVerdict(
                    id=c["id"], section=str(spec.get("section", "")),
                    quote=c.get("quote", "") or str(spec.get("quote", "")),
                    criterion=str(spec.get("criterion", "")), trajectory=traj,
                    measured=c["measured"], threshold=c["threshold"], verdict=c["verdict"]))
        out[traj] = r
    return out
