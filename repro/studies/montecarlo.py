"""Robustness Monte Carlo (issue 7): the NN damper (section III.A), the best PD gains of eq. 13
(from the nominal sweep, :mod:`repro.studies.sweep`) and rigid-body control alone (u_d = 0), on
plants
perturbed about the assumed parameters.

Each sample draws (``experiments/montecarlo.toml``, every range with its reason): the platform's
spring rates (each +-20 %) and mass (+-20 %, inertia with it), a payload on the end effector
(0-1 kg at link 6's centre of mass, declared to the controller, whose model of it
has link 6's relative error), the controller model's link
masses (x 0.9-1.1 on links 2-6, the "uncertainties in the dynamic parameters" of section III),
the sensor noise level (x 0.5-2) and seeds (noise realisation, NN initial weights). The three
controllers run on the same perturbed plant with the same seeds, so their differences are
paired. Every run is a stored point (cache and resume as for the sweep).

Outputs: one row per (sample, controller) with its perturbations and measures
(:func:`repro.analysis.grid.point_metrics`), a summary per controller (stable fraction, median and
10-90 % range of residual vibration and joint error) and the paired comparisons (how often the
NN beats the best PD and rigid control, and the claims of ``experiments/claims_sweep.toml``
evaluated per sample).

A large study on a cluster: ``repro montecarlo --samples 500 --address tcp://SCHEDULER:8786``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from repro.analysis.claims import evaluate_claims, load_claims
from repro.analysis.grid import PointMetrics, SweepResult, point_metrics
from repro.analysis.metric_registry import label
from repro.analysis.metric_registry import name as metric_name
from repro.fileio import atomic_write_text
from repro.identify.signs import SignMatrices
from repro.model.params import EXPERIMENTS_DIR, Params, ParamsError
from repro.runs.executors import Executor, PointsReport, ProgressState, run_points
from repro.runs.experiment import Experiment, RunSpec, run_config, stored_signs
from repro.runs.store import RunStore
from repro.studies.study_file import read_study_file
from repro.studies.sweep import best_pd_gains, load_sweep_spec, pd_gain_sweep

MONTECARLO_FILE = EXPERIMENTS_DIR / "montecarlo.toml"
#: The controllers compared, in display order: damper name -> description.
CONTROLLERS = {"nn": "NN damper", "pd": "best PD (eq. 13)", "none": "rigid only"}


def pd_label(spec: MonteCarloSpec) -> str:
    """"best PD" when the PD gains are the nominal sweep's best point, "PD" when they were
    given (--kdp/--kdv or the study file's ``pd_gains``)."""
    return "best PD" if spec.pd_gains is None else "PD"


def controller_names(spec: MonteCarloSpec) -> dict[str, str]:
    """:data:`CONTROLLERS` with the PD controller named by :func:`pd_label`."""
    return {**CONTROLLERS, "pd": f"{pd_label(spec)} (eq. 13)"}
_RANGES = ("platform_stiffness_scale", "platform_mass_scale", "payload_mass",
           "model_mass_factor", "noise_scale")


@dataclass(frozen=True)
class MonteCarloSpec:
    """The study: nominal parameters, N samples from ``seed``, the trajectory and its simulated
    duration (s), the uniform ranges (``noise_scale`` log-uniform) and the PD gains (None: the
    best point of the nominal sweep)."""

    params: Params
    samples: int
    seed: int
    trajectory: str
    duration: float
    ranges: dict[str, tuple[float, float]]
    vary_nn_seed: bool = True
    pd_gains: tuple[float, float] | None = None
    path: Path = MONTECARLO_FILE


def load_montecarlo_spec(path: str | Path = MONTECARLO_FILE, *, samples: int | None = None,
                         seed: int | None = None, pd_gains: tuple[float, float] | None = None,
                         duration: float | None = None) -> MonteCarloSpec:
    """The study of a file (default ``experiments/montecarlo.toml``) with optional overrides."""
    params, v, path = read_study_file(path, "montecarlo")
    where = f"{path}: montecarlo"
    ranges = {}
    raw = v.get("ranges", {})
    for name in _RANGES:
        r = raw.get(name)
        if (not isinstance(r, list) or len(r) != 2
                or not all(isinstance(x, int | float) for x in r) or not 0 <= r[0] <= r[1]):
            raise ParamsError(f"{where}.ranges.{name}: expected [low, high] with 0 <= low <= "
                              f"high")
        ranges[name] = (float(r[0]), float(r[1]))
    if ranges["noise_scale"][0] <= 0:
        raise ParamsError(f"{where}.ranges.noise_scale: low must be > 0 (log-uniform)")
    n = samples if samples is not None else v.get("samples")
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ParamsError(f"{where}.samples: expected an integer >= 1, got {n!r}")
    s = seed if seed is not None else v.get("seed")
    if isinstance(s, bool) or not isinstance(s, int) or s < 0:
        raise ParamsError(f"{where}.seed: expected an integer >= 0, got {s!r}")
    gains = pd_gains
    if gains is None and v.get("pd_gains", "sweep") != "sweep":
        g = v["pd_gains"]
        if not (isinstance(g, list) and len(g) == 2):
            raise ParamsError(f"{where}.pd_gains: \"sweep\" or [kdp, kdv]")
        gains = (float(g[0]), float(g[1]))
    dur = duration if duration is not None else v.get("duration")
    if isinstance(dur, bool) or not isinstance(dur, int | float) or not dur > 0:
        raise ParamsError(f"{where}.duration: expected a positive number of s")
    return MonteCarloSpec(params=params, samples=n, seed=s,
                          trajectory=str(v.get("trajectory", "T1-fast")), duration=float(dur),
                          ranges=ranges, vary_nn_seed=bool(v.get("vary_nn_seed", True)),
                          pd_gains=gains, path=path)


# ---------------------------------------------------------------------------------------------
# Samples


def draw_sample(spec: MonteCarloSpec, i: int) -> dict[str, Any]:
    """The perturbations of sample ``i`` (from ``default_rng([seed, i])``, independent of N)."""
    rng = np.random.default_rng([spec.seed, i])
    r = spec.ranges

    def uniform(name: str, size: int | None = None) -> Any:
        lo, hi = r[name]
        return rng.uniform(lo, hi, size)

    lo, hi = r["noise_scale"]
    return {
        "sample": i,
        "stiffness_scale": uniform("platform_stiffness_scale", 3).tolist(),
        "mass_scale": float(uniform("platform_mass_scale")),
        "payload_kg": float(uniform("payload_mass")),
        "model_mass_factor": uniform("model_mass_factor", 5).tolist(),
        "noise_scale": float(math.exp(rng.uniform(math.log(lo), math.log(hi)))),
        "sensor_seed": int(rng.integers(0, 2**31 - 1)),
        "nn_seed": int(rng.integers(0, 2**31 - 1)),
    }


def perturbed_params(params: Params, draw: Mapping[str, Any], vary_nn_seed: bool = True
                     ) -> Params:
    """The nominal parameters with one sample's perturbations applied."""
    p = params
    mass = np.array(p.arm.mass, dtype=float)
    payload = float(draw["payload_kg"])
    scale = np.array(p.controller.model_mass_scale, dtype=float)
    scale[1:] = scale[1:] * np.asarray(draw["model_mass_factor"], dtype=float)
    # the payload is declared to the controller: its model carries it with link 6's relative
    # error (model mass = scale6 * (m6 + payload)); an undeclared payload of 1 kg already
    # sags the wrist (joint 5) beyond the instability bound under computed torque (servo
    # stiffness Kp M55 of about 0.3 N m/rad), a failure of eq. 2 unrelated to the dampers
    mass[5] += payload
    changes: dict[str, Any] = {
        "platform.stiffness": (np.asarray(p.platform.stiffness)
                               * np.asarray(draw["stiffness_scale"])).tolist(),
        "platform.mass": p.platform.mass * draw["mass_scale"],
        "platform.inertia": (np.asarray(p.platform.inertia) * draw["mass_scale"]).tolist(),
        "arm.mass": mass.tolist(),
        "controller.model_mass_scale": scale.tolist(),
        "sensors.position_noise_std": p.sensors.position_noise_std * draw["noise_scale"],
        "sensors.velocity_noise_std": p.sensors.velocity_noise_std * draw["noise_scale"],
        "sensors.seed": int(draw["sensor_seed"]),
    }
    if vary_nn_seed:
        changes["nn.seed"] = int(draw["nn_seed"])
    return p.replace(**changes)


def montecarlo_configs(spec: MonteCarloSpec, pd_gains: tuple[float, float],
                       signs: SignMatrices | None = None
                       ) -> tuple[dict[str, dict[str, Any]], list[dict[str, Any]]]:
    """The run configs (keys ``mc<i>/<controller>``) and the draws of every sample; ``signs``
    resolves each perturbed plant's sign matrix."""
    signs = signs if signs is not None else SignMatrices()
    configs: dict[str, dict[str, Any]] = {}
    draws = []
    for i in range(spec.samples):
        draw = draw_sample(spec, i)
        draws.append(draw)
        params = perturbed_params(spec.params, draw, spec.vary_nn_seed)
        exp = Experiment(name="montecarlo", path=spec.path, figure=0, title="Monte Carlo",
                         params=params, runs=())
        for ctrl in CONTROLLERS:
            kdp, kdv = pd_gains if ctrl == "pd" else (0.0, 0.0)
            run = RunSpec(label=f"mc{i}-{ctrl}", damper=ctrl, kdp=kdp, kdv=kdv,
                          trajectory=spec.trajectory, duration=spec.duration,
                          seed=int(draw["sensor_seed"]), source="repro montecarlo (issue 7)")
            configs[f"mc{i}/{ctrl}"] = run_config(exp, run, signs)
    return configs, draws


# ---------------------------------------------------------------------------------------------
# The study


@dataclass
class MonteCarloResult:
    """``samples``: one row per (sample, controller): perturbations, status, vibration (m),
    joint error (rad); ``summary``: one row per controller; ``paired``: one row per paired
    comparison or claim; ``pd_gains``: the PD point used."""

    spec: MonteCarloSpec
    pd_gains: tuple[float, float]
    samples: pd.DataFrame
    summary: pd.DataFrame
    paired: pd.DataFrame
    report: PointsReport


def run_montecarlo(spec: MonteCarloSpec | None = None, store: RunStore | None = None,
                   executor: Executor | None = None, *, force: bool = False,
                   retry_failed: bool = False,
                   progress: Callable[[ProgressState], None] | None = None,
                   sweep_progress: Callable[[ProgressState], None] | None = None
                   ) -> MonteCarloResult:
    """Run (what is not stored of) the study and summarise it. Without PD gains in ``spec``
    the nominal sweep on the study's trajectory is run (or read) first for its best point."""
    spec = spec if spec is not None else load_montecarlo_spec()
    store = store if store is not None else RunStore()
    gains = spec.pd_gains
    if gains is None:
        sweep = pd_gain_sweep(load_sweep_spec(trajectories=[spec.trajectory]), store,
                              executor, progress=sweep_progress)
        gains = best_pd_gains(sweep, spec.trajectory)
    configs, draws = montecarlo_configs(spec, gains, stored_signs(store))
    report = run_points(configs, store, executor, force=force, retry_failed=retry_failed,
                        progress=progress)
    report.raise_if_lost("study")
    rows = []
    for draw in draws:
        i = draw["sample"]
        for ctrl in CONTROLLERS:
            m = point_metrics(report.runs[f"mc{i}/{ctrl}"])
            rows.append({"sample": i, "controller": ctrl,
                         "stiffness_scale_gamma": draw["stiffness_scale"][0],
                         "stiffness_scale_alpha": draw["stiffness_scale"][1],
                         "stiffness_scale_beta": draw["stiffness_scale"][2],
                         "mass_scale": draw["mass_scale"], "payload_kg": draw["payload_kg"],
                         **{f"model_mass_factor_{j + 2}": f
                            for j, f in enumerate(draw["model_mass_factor"])},
                         "noise_scale": draw["noise_scale"],
                         "sensor_seed": draw["sensor_seed"], "nn_seed": draw["nn_seed"],
                         "status": m.status, "reason": m.reason, "vibration_m": m.vibration,
                         "joint_error_rad": m.joint_error, "noise_floor_m": m.noise_floor,
                         "key": m.key})
    samples = pd.DataFrame(rows)
    return MonteCarloResult(spec=spec, pd_gains=gains, samples=samples,
                            summary=summarise(samples, controller_names(spec)),
                            paired=paired(samples, spec, gains),
                            report=report)


def _q(x: pd.Series, q: float) -> float:
    x = x.dropna()
    return float(x.quantile(q)) if len(x) else math.nan


#: The quantiles of :func:`summarise`, by the word its columns use.
QUANTILES = {"median": 0.5, "p10": 0.1, "p90": 0.9}


def summary_column(key: str, quantile: str) -> str:
    """A column of :func:`summarise`: the quantile of a registered metric with its unit, e.g.
    "median of residual vibration m2+m3 to run end (noise removed) (mm)"."""
    return f"{quantile} of {label(key)}"


def summarise(samples: pd.DataFrame, names: dict[str, str] | None = None) -> pd.DataFrame:
    """Per controller (named by ``names``, default :data:`CONTROLLERS`): runs, stable
    fraction, vibration (mm) and joint error (mrad) median, 10 % and 90 % quantiles over the
    stable runs."""
    rows = []
    for ctrl, name in (names or CONTROLLERS).items():
        s = samples[samples.controller == ctrl]
        ok = s[s.status == "ok"]
        stops = (s[s.status != "ok"].reason.str.replace(r" at t = .*", "", regex=True)
                 .str.replace(r" [-+.\deE]+ rad", "", regex=True))
        rows.append({"controller": name, "runs": len(s),
                     "stable": f"{len(ok)}/{len(s)}",
                     "not stable": "; ".join(f"{n} x {why}" for why, n
                                             in stops.value_counts().items()),
                     **{summary_column("residual_vibration", q): 1e3 * _q(ok.vibration_m, x)
                        for q, x in QUANTILES.items()},
                     **{summary_column("joint_error", q): 1e3 * _q(ok.joint_error_rad, x)
                        for q, x in QUANTILES.items()}})
    return pd.DataFrame(rows)


def paired(samples: pd.DataFrame, spec: MonteCarloSpec, gains: tuple[float, float]
           ) -> pd.DataFrame:
    """Paired comparisons per sample and the sweep claims that need only these three runs
    (``nn-damps-vs-rigid``; ``nn-beats-best-pd`` with the fixed nominal best PD point as the
    grid): how many samples pass."""
    wide = samples.pivot(index="sample", columns="controller",
                         values=["vibration_m", "joint_error_rad", "status"])
    vib, err, st = wide["vibration_m"], wide["joint_error_rad"], wide["status"]
    both = (st["nn"] == "ok") & (st["pd"] == "ok") & (st["none"] == "ok")
    n = len(wide)
    rows = []
    tol = load_sweep_spec().tracking_tolerance

    def frac(mask: pd.Series, what: str, ratio: pd.Series) -> None:
        r = ratio[both]
        rows.append({"comparison": what, "samples": f"{int(mask[both].sum())}/{n}",
                     "fraction": float(mask[both].sum()) / n if n else math.nan,
                     "median ratio": float(r.median()) if len(r) else math.nan,
                     "p10 ratio": _q(r, 0.1), "p90 ratio": _q(r, 0.9)})

    pd_ = pd_label(spec)
    v, e = metric_name("residual_vibration"), metric_name("joint_error")
    frac(vib["nn"] < vib["pd"], f"{v}: NN < {pd_}", vib["nn"] / vib["pd"])
    frac(vib["nn"] < vib["none"], f"{v}: NN < rigid only", vib["nn"] / vib["none"])
    frac(vib["pd"] < vib["none"], f"{v}: {pd_} < rigid only", vib["pd"] / vib["none"])
    frac(err["nn"] <= err["none"] * tol, f"{e}: NN <= {tol:g}x rigid",
         err["nn"] / err["none"])
    # the claims, per sample, on a one-point "grid" (the fixed PD gains) and the references
    claims = [c for c in load_claims(evidence="grid") if c.kind != "gain-instability"]
    tally: dict[str, list[str]] = {c.id: [] for c in claims}
    for _, g in samples.groupby("sample"):
        r = _one_point_result(g, gains, spec.trajectory, tol)
        for v in evaluate_claims(claims, r):
            tally[v.id].append(v.verdict)
    for cid, verdicts in tally.items():
        passed = verdicts.count("pass")
        decided = passed + verdicts.count("fail")  # n/a: the sample cannot answer (failed runs)
        rows.append({"comparison": f"claim {cid} passes",
                     "samples": (f"{passed}/{decided}" + (f" ({n - decided} n/a)"
                                                          if decided < n else "")
                                 if decided else "n/a"),
                     "fraction": passed / decided if decided else math.nan,
                     "median ratio": math.nan, "p10 ratio": math.nan, "p90 ratio": math.nan})
    return pd.DataFrame(rows)


def _one_point_result(g: pd.DataFrame, gains: tuple[float, float], trajectory: str,
                      tolerance: float) -> SweepResult:
    def pm(ctrl: str) -> PointMetrics:
        row = g[g.controller == ctrl].iloc[0]
        return PointMetrics(row.status, row.reason, math.nan, math.nan, row.vibration_m,
                            row.noise_floor_m, row.joint_error_rad, math.nan, math.nan, row.key)

    pd_row = pm("pd")
    table = pd.DataFrame([{"kdp": gains[0], "kdv": gains[1], "status": pd_row.status,
                           "reason": pd_row.reason, "vibration_m": pd_row.vibration,
                           "residual_m2_m": math.nan, "residual_m3_m": math.nan,
                           "joint_error_rad": pd_row.joint_error, "stop_time_s": math.nan,
                           "wall_time_s": math.nan, "key": pd_row.key}])
    return SweepResult(trajectory=trajectory, kdp=np.array([gains[0]]),
                       kdv=np.array([gains[1]]), table=table, nn=pm("nn"), rigid=pm("none"),
                       tracking_tolerance=tolerance)


def write_montecarlo_tables(result: MonteCarloResult, data_dir: str | Path) -> list[Path]:
    """``montecarlo_samples.csv``, ``montecarlo_summary.csv`` and ``montecarlo_paired.csv``
    under ``data_dir`` (atomic)."""
    d = Path(data_dir)
    return [atomic_write_text(d / "montecarlo_samples.csv", result.samples.to_csv(index=False)),
            atomic_write_text(d / "montecarlo_summary.csv", result.summary.to_csv(index=False)),
            atomic_write_text(d / "montecarlo_paired.csv", result.paired.to_csv(index=False))]


def summary_lines(result: MonteCarloResult) -> list[str]:
    """A few lines for the terminal and the report."""
    s = result.spec
    lines = [f"{s.samples} samples (seed {s.seed}) on {s.trajectory}, {s.duration:g} s each; "
             + (f"best PD from the nominal sweep: K_dp = {result.pd_gains[0]:g}, "
                f"K_dv = {result.pd_gains[1]:g}" if s.pd_gains is None else
                f"PD gains as given (not from the sweep): K_dp = {result.pd_gains[0]:g}, "
                f"K_dv = {result.pd_gains[1]:g}")]
    for row in result.paired.to_dict("records"):
        med = row["median ratio"]
        extra = (f", median ratio {med:.2f} (p10 {row['p10 ratio']:.2f}, p90 "
                 f"{row['p90 ratio']:.2f})" if med == med else "")
        lines.append(f"{row['comparison']}: {row['samples']}{extra}")
    return lines


# ---------------------------------------------------------------------------------------------
# Reading the written tables back (repro.report: never simulates)


@dataclass(frozen=True)
class MonteCarloTables:
    """The tables :func:`write_montecarlo_tables` wrote, and what the stored runs tell about the
    study (None where the run files are not in the data dir): the PD gains used, trajectory
    and simulated duration (s)."""

    samples: pd.DataFrame
    summary: pd.DataFrame
    paired: pd.DataFrame
    pd_gains: tuple[float, float] | None = None
    trajectory: str | None = None
    duration: float | None = None

    @property
    def n_samples(self) -> int:
        return int(self.samples["sample"].nunique()) if len(self.samples) else 0


MONTECARLO_TABLES = ("montecarlo_samples.csv", "montecarlo_summary.csv",
                     "montecarlo_paired.csv")


def read_montecarlo_tables(data_dir: str | Path) -> MonteCarloTables:
    """The study's tables under ``data_dir``; the PD gains, trajectory and duration from the
    metadata of a stored PD run if its file is in ``data_dir`` (the run store). Raises
    ``FileNotFoundError`` if a table is missing."""
    from repro.studies.sweep import stored_run_config

    d = Path(data_dir)
    for name in MONTECARLO_TABLES:
        if not (d / name).is_file():
            raise FileNotFoundError(f"{d / name}: not found")
    samples = pd.read_csv(d / MONTECARLO_TABLES[0],
                          dtype={"controller": str, "status": str, "reason": str, "key": str})
    summary = pd.read_csv(d / MONTECARLO_TABLES[1], dtype={"controller": str, "stable": str,
                                                           "not stable": str})
    paired = pd.read_csv(d / MONTECARLO_TABLES[2], dtype={"comparison": str, "samples": str})
    for frame in (samples, summary, paired):
        for col in frame.columns:
            if not pd.api.types.is_numeric_dtype(frame[col]):
                frame[col] = frame[col].fillna("")
    gains, trajectory, duration = None, None, None
    rows = samples[samples.controller == "pd"] if "controller" in samples else samples[:0]
    for key in rows.get("key", []):
        config = stored_run_config(d, key)
        if config:
            run = config["run"]
            gains = (float(run["kdp"]), float(run["kdv"]))
            trajectory, duration = str(run["trajectory"]), float(run["duration"])
            break
    return MonteCarloTables(samples, summary, paired, gains, trajectory, duration)
