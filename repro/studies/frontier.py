"""The achievable frontier (issue 13 section 1): what an optimal linear damper on joints 2 and 3
at 64 Hz achieves on this plant, and where the PD grid and the NN sit against it.

The LQR damper (``damper = "lqr"``, :mod:`repro.identify.lqr_design`) is swept over its weight
rho between vibration and tracking (``experiments/frontier.toml``), each point one stored
closed-loop run through the one runner (:func:`repro.runs.executors.run_points`); the PD grid is
the default sweep's (:func:`repro.studies.sweep.pd_gain_sweep`, stored runs re-read), the NN is
run over ``nn_seeds`` seeds of its initial weights, rigid-body control alone is the reference.
Every point is measured the same way: residual vibration
(the registry's ``residual_vibration``, m, after the motion) against the dynamic joint-2/3
error (``dynamic_error``, rad, over the run): :mod:`repro.analysis.metric_registry`.

The frontier is the Pareto set (none has both less vibration and less error than another) of the
LQR points and rigid-body control (u_d = 0, the LQR's limit of an infinite torque weight),
linearly interpolated; at a dynamic error e its vibration V*(e) is what the optimal
linear damper achieves with tracking no worse than e (flat beyond its least-vibration point).
A damper's share of the achievable reduction is (V_rigid - V) / (V_rigid - V*(e)) at its own e.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from repro.analysis.metric_registry import measure, seeds_text, value_text
from repro.analysis.metric_registry import name as metric_name
from repro.fileio import atomic_write_text
from repro.identify.signs import SignMatrices
from repro.model.params import EXPERIMENTS_DIR, Params, ParamsError
from repro.runs.executors import Executor, PointsReport, ProgressState, run_points
from repro.runs.experiment import Experiment, RunSpec, run_config, stored_signs
from repro.runs.store import RunStore, StoredRun
from repro.studies.study_file import number, read_study_file
from repro.studies.sweep import SweepSpec, load_sweep_spec, pd_gain_sweep

#: The frontier's study file.
FRONTIER_FILE = EXPERIMENTS_DIR / "frontier.toml"
#: The table's file name under the data directory.
TABLE_NAME = "frontier.csv"
#: Poses of the trajectory at which the rest-pose gain's stability is checked: this many
#: instants evenly over the motion (assumed: T1's out move, dwell and back move each get 3).
POSE_SAMPLES = 9

COLUMNS = ["damper", "label", "rho", "kdp", "kdv", "seed", "status", "reason", "vibration_m",
           "dynamic_error_rad", "joint_error_rad", "peak_ud2_Nm", "peak_ud3_Nm",
           "radius_rest", "radius_worst_pose", "wall_time_s", "key"]


@dataclass(frozen=True)
class FrontierSpec:
    """The LQR weights rho (-), the NN seeds, the trajectory and its simulated duration (s)."""

    params: Params
    trajectory: str
    duration: float
    rhos: tuple[float, ...]
    nn_seeds: tuple[int, ...]
    path: Path = FRONTIER_FILE


def rho_grid(low: float, high: float, points: int) -> tuple[float, ...]:
    """``points`` log-spaced weights from ``low`` to ``high`` (> 0), 3 significant digits."""
    if not (0 < low <= high) or points < 1:
        raise ParamsError(f"frontier: need 0 < rho_min <= rho_max and points >= 1, got "
                          f"{low:g} .. {high:g}, {points}")
    values = np.logspace(math.log10(low), math.log10(high), points)
    return tuple(sorted({float(f"{v:.3g}") for v in values}))


def load_frontier_spec(path: str | Path = FRONTIER_FILE, *, points: int | None = None,
                       seeds: int | None = None, duration: float | None = None,
                       rho_range: tuple[float, float] | None = None) -> FrontierSpec:
    """The study of a file (default ``experiments/frontier.toml``) with optional overrides."""
    from repro.loop.trajectories import TRAJECTORY_NAMES

    params, v, path = read_study_file(path, "frontier")
    where = f"{path}: frontier"
    traj = v.get("trajectory", "T1-fast")
    if traj not in TRAJECTORY_NAMES or traj == "hold":
        raise ParamsError(f"{where}.trajectory: unknown trajectory {traj!r}")
    lo, hi = rho_range or (number(v, "rho_min", where, 0), number(v, "rho_max", where, 0))
    n = points if points is not None else number(v, "points", where, 1, True)
    n_seeds = seeds if seeds is not None else number(v, "nn_seeds", where, 1, True)
    dur = duration if duration is not None else number(v, "duration", where, 0)
    if not dur > 0:
        raise ParamsError(f"{where}.duration: must be > 0")
    first = params.nn.seed
    return FrontierSpec(params=params, trajectory=traj, duration=float(dur),
                        rhos=rho_grid(lo, hi, int(n)),
                        nn_seeds=tuple(range(first, first + int(n_seeds))), path=path)


def frontier_configs(spec: FrontierSpec, signs: SignMatrices | None = None
                     ) -> dict[str, dict[str, Any]]:
    """Run configs by label: ``lqr/rho<r>`` for each weight, ``nn/seed<s>`` for each seed and
    ``none`` (rigid-body control), all on the spec's trajectory and the parameter set's
    sensor-noise seed (the points differ only in their damper)."""
    signs = signs if signs is not None else SignMatrices()

    def one(label: str, damper: str, params: Params) -> dict[str, Any]:
        exp = Experiment(name="frontier", path=spec.path, figure=0, title="LQR frontier",
                         params=params, runs=())
        run = RunSpec(label=label, damper=damper, kdp=0.0, kdv=0.0, trajectory=spec.trajectory,
                      duration=spec.duration, seed=params.sensors.seed,
                      source="repro frontier (issue 13)")
        return run_config(exp, run, signs)

    p = spec.params
    out = {f"lqr/rho{r:g}": one(f"lqr-rho{r:g}", "lqr", p.replace(**{"lqr.rho": r}))
           for r in spec.rhos}
    out.update({f"nn/seed{s}": one(f"nn-seed{s}", "nn", p.replace(**{"nn.seed": s}))
                for s in spec.nn_seeds})
    out["none"] = one("none", "none", p)
    return out


@dataclass
class FrontierResult:
    """The frontier's table (one row per point, :data:`COLUMNS`) and how its runs were got."""

    spec: FrontierSpec
    table: pd.DataFrame
    report: PointsReport
    sweep_report: PointsReport


def point_row(run: StoredRun, damper: str, label: str, **extra: Any) -> dict[str, Any]:
    """The measures of one stored run (NaN where undefined: a failed or unstable run)."""
    nan = math.nan
    row = {"damper": damper, "label": label, "rho": nan, "kdp": nan, "kdv": nan, "seed": nan,
           "status": run.status, "reason": run.reason, "vibration_m": nan,
           "dynamic_error_rad": nan, "joint_error_rad": nan, "peak_ud2_Nm": nan,
           "peak_ud3_Nm": nan, "radius_rest": nan, "radius_worst_pose": nan,
           "wall_time_s": float(run.metadata.get("wall_time", nan)), "key": run.key, **extra}
    if run.status == "ok":
        row["vibration_m"] = measure("residual_vibration", run)
        row["dynamic_error_rad"] = measure("dynamic_error", run)
        row["joint_error_rad"] = measure("joint_error", run)
        row["peak_ud2_Nm"] = float(np.max(np.abs(run.column("u_d2"))))
        row["peak_ud3_Nm"] = float(np.max(np.abs(run.column("u_d3"))))
    return row


def pose_radii(spec: FrontierSpec) -> dict[float, tuple[float, float]]:
    """rho -> (spectral radius of the rest-pose gain on the loop linearised at the rest pose,
    the largest over :data:`POSE_SAMPLES` poses of the trajectory's motion): below 1 at every
    pose means one gain holds over the trajectory (no gain schedule needed)."""
    from repro.identify.lqr_design import design_lqr, linearise, spectral_radius
    from repro.loop.trajectories import make_trajectory

    motion = make_trajectory(spec.params, spec.trajectory)
    times = np.linspace(0.0, motion.motion_time, POSE_SAMPLES)
    loops = [linearise(spec.params, motion(float(t)).theta) for t in times]
    out = {}
    for r in spec.rhos:
        d = design_lqr(spec.params.replace(**{"lqr.rho": r}))
        out[r] = (d.spectral_radius, max(spectral_radius(loop, d.gain) for loop in loops))
    return out


def run_frontier(spec: FrontierSpec | None = None, store: RunStore | None = None,
                 executor: Executor | None = None, *, sweep_spec: SweepSpec | None = None,
                 force: bool = False, retry_failed: bool = False,
                 progress: Callable[[ProgressState], None] | None = None,
                 sweep_progress: Callable[[ProgressState], None] | None = None
                 ) -> FrontierResult:
    """Run (what is not stored of) the frontier's points and the PD sweep on the spec's
    trajectory (``sweep_spec``: default ``experiments/sweep.toml`` at the spec's duration; one
    of another duration is refused), and tabulate them."""
    spec = spec if spec is not None else load_frontier_spec()
    store = store if store is not None else RunStore()
    # the PD points at the frontier's own duration: a --duration applies to every point drawn
    sweep_spec = sweep_spec if sweep_spec is not None else load_sweep_spec(
        trajectories=[spec.trajectory], duration=spec.duration)
    if sweep_spec.durations.get(spec.trajectory) != spec.duration:
        raise ParamsError(f"frontier: the PD sweep's {spec.trajectory} runs last "
                          f"{sweep_spec.durations.get(spec.trajectory)} s, the frontier's "
                          f"{spec.duration:g} s: points of different lengths are not comparable")
    report = run_points(frontier_configs(spec, stored_signs(store)), store, executor,
                        force=force, retry_failed=retry_failed, progress=progress)
    report.raise_if_lost("frontier")
    sweep = pd_gain_sweep(sweep_spec, store, executor, force=force, retry_failed=retry_failed,
                          progress=sweep_progress)
    radii = pose_radii(spec)
    rows = []
    for r in spec.rhos:
        rows.append(point_row(report.runs[f"lqr/rho{r:g}"], "lqr", f"rho{r:g}", rho=r,
                              radius_rest=radii[r][0], radius_worst_pose=radii[r][1]))
    for s in spec.nn_seeds:
        rows.append(point_row(report.runs[f"nn/seed{s}"], "nn", f"seed{s}", seed=s))
    rows.append(point_row(report.runs["none"], "none", "none"))
    grid = sweep.results[spec.trajectory]
    for p, v in zip(grid.table.kdp, grid.table.kdv, strict=True):
        label = f"kdp{p:g}-kdv{v:g}"
        rows.append(point_row(sweep.report.runs[f"{spec.trajectory}/{label}"], "pd", label,
                              kdp=float(p), kdv=float(v)))
    return FrontierResult(spec, pd.DataFrame(rows, columns=COLUMNS), report, sweep.report)


def write_frontier_table(result: FrontierResult, data_dir: str | Path) -> list[Path]:
    """``<data_dir>/frontier.csv`` (SI units), written atomically."""
    return [atomic_write_text(Path(data_dir) / TABLE_NAME, result.table.to_csv(index=False))]


def read_frontier_table(data_dir: str | Path) -> pd.DataFrame:
    """The table :func:`write_frontier_table` wrote (FileNotFoundError if absent)."""
    path = Path(data_dir) / TABLE_NAME
    table = pd.read_csv(path, dtype={"status": str, "reason": str, "key": str, "damper": str,
                                     "label": str})
    missing = sorted(set(COLUMNS) - set(table.columns))
    if missing:
        raise ValueError(f"{path}: missing column(s) {', '.join(missing)}")
    table["reason"] = table["reason"].fillna("")
    return table


# ---------------------------------------------------------------------------------------------
# Reading the frontier


def pareto_front(table: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """(dynamic error rad, vibration m) of the stable LQR points and rigid-body control (u_d = 0
    is a linear damper too: the LQR's limit of an infinite torque weight) that no other of them
    beats on both, by increasing error."""
    lqr = table[table.damper.isin(["lqr", "none"]) & (table.status == "ok")].dropna(
        subset=["vibration_m", "dynamic_error_rad"]).sort_values("dynamic_error_rad")
    errors, vibs, best = [], [], math.inf
    for e, v in zip(lqr.dynamic_error_rad, lqr.vibration_m, strict=True):
        if v < best:
            errors.append(float(e))
            vibs.append(float(v))
            best = v
    return np.array(errors), np.array(vibs)


def frontier_vibration(table: pd.DataFrame, error: float) -> float:
    """V*(error), m: the frontier's vibration at a dynamic error (rad) no worse than ``error``;
    NaN if every LQR point tracks worse (the frontier does not reach that far)."""
    errors, vibs = pareto_front(table)
    if not len(errors) or not math.isfinite(error) or error < errors[0]:
        return math.nan
    return float(np.interp(error, errors, vibs))


@dataclass(frozen=True)
class FrontierSummary:
    """The frontier's reading: rigid-body control, the NN over seeds (median, p10, p90), the
    best PD point and each one's share of the reduction V*(e) achieves at its own error."""

    rigid_vibration: float        # m
    rigid_error: float            # rad, dynamic
    nn_seeds: int
    nn_stable: int
    nn_vibration: tuple[float, float, float]   # m: median, p10, p90
    nn_error: tuple[float, float, float]       # rad
    nn_frontier: float            # V*(nn median error), m
    nn_share: float               # -, (V_rigid - V_nn) / (V_rigid - V*(e_nn))
    pd_label: str                 # the PD point with the least vibration
    pd_vibration: float
    pd_error: float
    pd_frontier: float
    pd_share: float
    lqr_best_vibration: float     # m, the frontier's least vibration
    lqr_best_error: float         # rad, at it


def _share(rigid: float, value: float, frontier: float) -> float:
    gain = rigid - frontier
    return (rigid - value) / gain if gain > 0 and math.isfinite(value) else math.nan


def frontier_summary(table: pd.DataFrame) -> FrontierSummary:
    """Read the frontier table (see :class:`FrontierSummary`)."""
    rigid = table[table.damper == "none"].iloc[0]
    nn = table[table.damper == "nn"]
    ok = nn[nn.status == "ok"]

    def spread(col: str) -> tuple[float, float, float]:
        if not len(ok):
            return (math.nan,) * 3
        x = ok[col].to_numpy(float)
        return (float(np.median(x)), float(np.percentile(x, 10)), float(np.percentile(x, 90)))

    nn_v, nn_e = spread("vibration_m"), spread("dynamic_error_rad")
    v0 = float(rigid.vibration_m)
    nn_star = frontier_vibration(table, nn_e[0])
    pd_ok = table[(table.damper == "pd") & (table.status == "ok")].dropna(subset=["vibration_m"])
    if len(pd_ok):
        best = pd_ok.loc[pd_ok.vibration_m.idxmin()]
        pd_label, pd_v = str(best.label), float(best.vibration_m)
        pd_e = float(best.dynamic_error_rad)
    else:
        pd_label, pd_v, pd_e = "", math.nan, math.nan
    pd_star = frontier_vibration(table, pd_e)
    errors, vibs = pareto_front(table)
    i = int(np.argmin(vibs)) if len(vibs) else -1
    return FrontierSummary(
        rigid_vibration=v0, rigid_error=float(rigid.dynamic_error_rad), nn_seeds=len(nn),
        nn_stable=len(ok), nn_vibration=nn_v, nn_error=nn_e, nn_frontier=nn_star,
        nn_share=_share(v0, nn_v[0], nn_star), pd_label=pd_label, pd_vibration=pd_v,
        pd_error=pd_e, pd_frontier=pd_star, pd_share=_share(v0, pd_v, pd_star),
        lqr_best_vibration=float(vibs[i]) if i >= 0 else math.nan,
        lqr_best_error=float(errors[i]) if i >= 0 else math.nan)


def summary_lines(table: pd.DataFrame) -> list[str]:
    """The frontier's findings in a few lines, each value beside its registered name
    (:mod:`repro.analysis.metric_registry`; lengths in mm, angles in mrad)."""
    s = frontier_summary(table)
    vib, err = metric_name("residual_vibration"), metric_name("dynamic_error")
    lines = []
    for row in table[table.damper == "lqr"].itertuples():
        lines.append(f"LQR rho = {row.rho:g}: {row.status}, "
                     f"{value_text('residual_vibration', row.vibration_m)}, "
                     f"{value_text('dynamic_error', row.dynamic_error_rad, 2)}, "
                     f"{metric_name('peak_damper_torque')} u_d2 {row.peak_ud2_Nm:.1f} "
                     f"N m; spectral radius {row.radius_rest:.4f} at rest, "
                     f"{row.radius_worst_pose:.4f} at worst over the motion's poses")
    lines.append(f"rigid-body control: {value_text('residual_vibration', s.rigid_vibration)}, "
                 f"{value_text('dynamic_error', s.rigid_error, 2)}")
    lines.append(f"NN {seeds_text(s.nn_seeds)} ({s.nn_stable} stable, medians over them): "
                 f"{vib} {1e3 * s.nn_vibration[0]:.4f} mm (p10-p90 "
                 f"{1e3 * s.nn_vibration[1]:.4f}-{1e3 * s.nn_vibration[2]:.4f}), "
                 f"{err} {1e3 * s.nn_error[0]:.2f} mrad ({1e3 * s.nn_error[1]:.2f}-"
                 f"{1e3 * s.nn_error[2]:.2f}); frontier's {vib} there "
                 f"{1e3 * s.nn_frontier:.4f} mm")
    lines.append(f"PD point of least {vib} {s.pd_label}: {1e3 * s.pd_vibration:.4f} mm at "
                 f"{err} {1e3 * s.pd_error:.2f} mrad; frontier's {vib} there "
                 f"{1e3 * s.pd_frontier:.4f} mm")
    lines.append(share_sentence(s))
    return lines


def share_sentence(s: FrontierSummary) -> str:
    """The issue's sentence, from the summary."""
    if not math.isfinite(s.nn_share):
        return ("the NN's share of the optimal linear damper's vibration reduction is "
                "undefined here (no LQR point tracks as well as the NN's median, or the LQR "
                "reduces nothing)")
    return (f"the NN reaches {100 * s.nn_share:.0f} % of the vibration reduction the optimal "
            f"linear damper achieves at equal tracking (median over {s.nn_stable} seeds; PD's "
            f"least-vibration point: {100 * s.pd_share:.0f} %)")
