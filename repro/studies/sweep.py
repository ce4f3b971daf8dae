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

import contextlib
import math
import statistics
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from repro.analysis.claims import ClaimResult, GridClaim, evaluate_claims, load_claims
from repro.analysis.grid import (
    TABLE_COLUMNS,
    PointMetrics,
    SweepResult,
    gain_label,
    sweep_result,
)
from repro.analysis.metric_registry import name as metric_name
from repro.analysis.metric_registry import seeds_text, value_text
from repro.analysis.metrics import reading_noise_rms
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
from repro.runs.store import RunStore
from repro.studies.study_file import number, read_study_file

#: The sweep's study file.
SWEEP_FILE = EXPERIMENTS_DIR / "sweep.toml"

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
    pd_ = per_decade if per_decade is not None else number(v, "per_decade", where, 1, True)
    lo_p, hi_p = kdp_range or (number(v, "kdp_min", where, 0), number(v, "kdp_max", where, 0))
    lo_v, hi_v = kdv_range or (number(v, "kdv_min", where, 0), number(v, "kdv_max", where, 0))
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
                     tracking_tolerance=number(v, "tracking_tolerance", where, 1.0), path=path)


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
    claims = load_claims(evidence="grid")
    results = {}
    for traj in spec.trajectories:
        r = sweep_result(traj, spec.kdp, spec.kdv, report.runs, spec.tracking_tolerance,
                         delta_units=spec.params.damper.delta_units)
        r.claims = evaluate_claims(claims, r)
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
                         "measured": c.measured(), "threshold": c.threshold(),
                         "quote": c.claim.sentence}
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
        vib, err = metric_name("residual_vibration"), metric_name("joint_error")
        crit = (f"least {vib} among stable points with {err} <= {r.tracking_tolerance:g}x "
                f"rigid's; {value_text('noise_floor', r.rigid.noise_floor)}")
        if best is None:
            lines.append(f"[{traj}] best PD: none qualifies ({crit})")
        else:
            lines.append(f"[{traj}] best PD: K_dp = {best.kdp:g}, K_dv = {best.kdv:g}: "
                         f"{value_text('residual_vibration', best.vibration_m)}, "
                         f"{value_text('joint_error', best.joint_error_rad, 2)} ({crit})")
        lines.append(f"[{traj}] NN {seeds_text(1)}: {r.nn.status}, "
                     f"{value_text('residual_vibration', r.nn.vibration)}, "
                     f"{value_text('joint_error', r.nn.joint_error, 2)}; rigid only: "
                     f"{value_text('residual_vibration', r.rigid.vibration)}, "
                     f"{value_text('joint_error', r.rigid.joint_error, 2)}")
        for c in r.claims:
            lines.append(f"[{traj}] claim {c.id}: {c.verdict.upper()}: {c.measured()}")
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
    # s per point of the closed loop alone in each in-process repeat, timed on that repeat's
    # points right before them (the machine's speed drifts: pairs taken in turn compare)
    loop_times: tuple[float, ...] = ()

    @property
    def loop_time(self) -> float:
        """Median s per point of the closed loop alone (plant, trajectory and damper built
        beforehand, nothing stored): what the point would cost with no per-point setup."""
        return statistics.median(self.loop_times)

    @property
    def point_time(self) -> float:
        """Median s per point in process, everything included (setup, end points, store)."""
        return 1.0 / statistics.median(self.serial_rates)

    @property
    def loop_share(self) -> float:
        """The closed loop's share of a point in process: the median over the repeats of the
        loop alone over the whole point, each pair timed in turn."""
        return statistics.median(loop * rate for loop, rate in zip(self.loop_times,
                                                                   self.serial_rates,
                                                                   strict=True))

    @property
    def overhead(self) -> float:
        """s per point beyond the closed loop (setup, the columns, the store): the median over
        the repeats of the whole point minus the loop alone."""
        return statistics.median(1.0 / rate - loop for loop, rate in zip(self.loop_times,
                                                                         self.serial_rates,
                                                                         strict=True))

    def median(self, workers: int) -> float:
        return statistics.median(self.rates[workers])

    @property
    def speedup(self) -> float:
        """Rate with the most workers over that with 1 worker: the median over the repeats,
        each a pair of the two pools timed in turn."""
        most = max(self.rates)
        return statistics.median(a / b for a, b in zip(self.rates[most], self.rates[1],
                                                       strict=True))


def bench_sweep(params: Params | None = None, workers: Sequence[int] = (1, 2), points: int = 8,
                repeats: int = 3, duration: float = 8.0,
                progress: Callable[[str], None] | None = None) -> SweepBench:
    """Time ``points`` sweep points (distinct small PD gains on T1-fast, all stable, so every
    point costs the same) on process pools of each size in ``workers``, workers started and
    warmed before timing, results stored as in a real sweep; plus in-process (serial)."""
    params = params if params is not None else load_params()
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

    loop_times: list[float] = []

    def timed(executor: Executor, with_loops: bool = False,
              which: Sequence[int] = range(repeats)) -> tuple[float, ...]:
        out = []
        for i in which:
            configs = fresh(points, duration)
            if with_loops:  # the same points' loops alone, right before them
                loop_times.append(sum(_loop_time(c, repeats=1) for c in configs.values())
                                  / len(configs))
            with tempfile.TemporaryDirectory() as tmp:
                start = time.perf_counter()
                run_points(configs, RunStore(tmp), executor, force=True)
                out.append(points / (time.perf_counter() - start))
            if progress:
                loop = (f" (closed loop alone {loop_times[-1]:.3f} s per point)" if with_loops
                        else "")
                progress(f"{executor.describe()}: repeat {i + 1}/{repeats}: "
                         f"{out[-1]:.2f} points/s{loop}")
        return tuple(out)

    serial = SerialExecutor()
    with tempfile.TemporaryDirectory() as tmp:
        run_points(fresh(1, 0.25), RunStore(tmp), serial, force=True)
    serial_rates = timed(serial, with_loops=True)
    with contextlib.ExitStack() as pools:
        executors = {}
        for n in workers:
            start = time.perf_counter()
            executors[n] = pools.enter_context(ProcessExecutor(n))
            with tempfile.TemporaryDirectory() as tmp:
                # short warm-up points (2 per worker): imports, Exudyn
                run_points(fresh(2 * n, 0.25), RunStore(tmp), executors[n], force=True)
            startup[n] = time.perf_counter() - start
        # the pools' repeats in turn (an idle pool's workers cost nothing): the machine's
        # speed drifts, and each speed-up is taken between repeats timed side by side
        per_repeat: dict[int, list[float]] = {n: [] for n in workers}
        for i in range(repeats):
            for n in workers:
                per_repeat[n] += timed(executors[n], which=[i])
        rates = {n: tuple(r) for n, r in per_repeat.items()}
    return SweepBench(points=points, repeats=repeats, duration=duration, rates=rates,
                      serial_rates=serial_rates, startup=startup, loop_times=tuple(loop_times))


def _loop_time(config: dict[str, Any], repeats: int = 3) -> float:
    """Median wall time (s) of a point's closed loop alone: :func:`simulate` with the plant,
    the trajectory and the damper of its config built beforehand (as ``repro bench`` times)."""
    from repro.control.registry import make_damper
    from repro.loop.simulate import simulate
    from repro.loop.trajectories import make_trajectory
    from repro.model.params import load_params_from_dict
    from repro.model.plant import ExudynPlant

    params = load_params_from_dict(config["params"])
    run = config["run"]
    motion = make_trajectory(params, run["trajectory"])
    signs = np.array(config["design"]["sign_matrix"])
    plant = ExudynPlant(params)
    walls = []
    for _ in range(repeats):
        damper = make_damper(params, run["damper"], signs)
        start = time.perf_counter()
        simulate(params, motion, run["duration"], damper=damper, plant=plant)
        walls.append(time.perf_counter() - start)
    return statistics.median(walls)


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
                      claims_file: str | Path | None = None) -> dict[str, SweepResult]:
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
    known = {c.id: c for c in load_claims(claims_file, evidence="grid")}
    text = {"status": str, "reason": str, "key": str, "damper": str}
    claims_path = data_dir / f"sweep_pd_claims{'_' + tag if tag else ''}.csv"
    claims = (pd.read_csv(claims_path, dtype=str, keep_default_na=False)
              if claims_path.is_file() and claims_path.stat().st_size > 1 else pd.DataFrame())
    out = {}
    for traj, path in paths.items():
        t = pd.read_csv(path, dtype=text)
        missing = sorted((set(TABLE_COLUMNS) | {"damper"}) - set(t.columns))
        if missing:
            raise ValueError(f"{path}: missing column(s) {', '.join(missing)}")
        t["reason"] = t["reason"].fillna("")
        grid = t[t.damper == "pd"][TABLE_COLUMNS].reset_index(drop=True)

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
        # the gains' units: the NN's run holds them (it reads them; rigid-body control not)
        config = stored_run_config(data_dir, nn.key)
        units = (str(config["params"].get("damper", {}).get("delta_units", "SI")) if config
                 else "SI")
        r = SweepResult(trajectory=traj, kdp=np.array(sorted(grid.kdp.unique()), float),
                        kdv=np.array(sorted(grid.kdv.unique()), float), table=grid, nn=nn,
                        rigid=rigid, tracking_tolerance=tol, delta_units=units)
        if len(claims):
            for c in claims[claims.trajectory == traj].to_dict("records"):
                claim = known.get(c["id"]) or GridClaim(
                    id=c["id"], kind="", figure=0, section="", sentence=c.get("quote", ""),
                    criterion_text="", trajectory=traj, thresholds={})
                r.claims.append(ClaimResult(claim, verdict=c["verdict"],
                                            measured_text=c["measured"],
                                            threshold_text=c["threshold"], trajectory=traj))
        out[traj] = r
    return out
