"""Experiments: files that name runs, and the runs themselves, stored once per configuration.

An experiment file (``experiments/fig7.toml`` ...) inherits the physical parameters and adds an
``[experiment]`` table (figure, title, and the simulated duration with its unit and source) and
``[[runs]]`` (label, damper, gains, optional trajectory and seed)::

    inherits = "base.toml"
    [experiment]
    figure = 7
    title = "..."
    trajectory = "T1-fast"
    duration = { value = 8.0, unit = "s", source = "assumed: ..." }
    [[runs]]
    label = "kdp8"
    damper = "pd"
    kdp = 8.0
    kdv = 0.0
    source = "paper Fig. 7 caption"

Data flow: file -> validated :class:`Experiment` -> one plain-dict config per run -> closed-loop
simulation (:func:`execute_run`, which needs nothing but that dict, so it runs in any worker
process) -> one Parquet file per run in the :class:`repro.store.RunStore`, keyed by the config
and the code version: an identical request reuses the stored run.
"""

from __future__ import annotations

import math
import time
import tomllib
from collections.abc import Callable, Mapping
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from repro.params import (
    EXPERIMENTS_DIR,
    MAX_DURATION,
    MAX_SEED,
    Params,
    ParamsError,
    load_params,
    load_params_from_dict,
    read_toml,
)
from repro.store import RunStore, StoredRun

DAMPER_NAMES = ("none", "pd", "nn")
_RUN_KEYS = {"label", "damper", "kdp", "kdv", "trajectory", "seed", "source"}
_EXPERIMENT_KEYS = {"figure", "title", "trajectory", "duration"}


@dataclass(frozen=True)
class RunSpec:
    """One run of an experiment."""

    label: str
    damper: str          # "none", "pd" (eq. 13) or "nn" (section III.A)
    kdp: float           # N m/[delta], eq. 13
    kdv: float           # N m s/[delta]
    trajectory: str      # "T1-fast", "T1-slow", "T2", "hold"
    duration: float      # s simulated
    seed: int            # sensor-noise seed
    source: str          # where the run's gains come from


@dataclass(frozen=True)
class Experiment:
    name: str
    path: Path
    figure: int
    title: str
    params: Params
    runs: tuple[RunSpec, ...]

    def run(self, label: str) -> RunSpec:
        for r in self.runs:
            if r.label == label:
                return r
        raise KeyError(f"{self.name}: no run labelled {label!r}")


def experiment_names() -> list[str]:
    """Experiments shipped in ``experiments/`` (every TOML file with an [experiment] table)."""
    names = []
    for path in sorted(EXPERIMENTS_DIR.glob("*.toml")):
        try:
            if "experiment" in tomllib.loads(path.read_text()):
                names.append(path.stem)
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
            continue
    return names


def _resolve(name_or_path: str | Path) -> Path:
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        return p
    candidate = EXPERIMENTS_DIR / f"{name_or_path}.toml"
    if not candidate.exists():
        known = ", ".join(experiment_names())
        raise ParamsError(f"{name_or_path}: unknown experiment (known: {known})")
    return candidate


def load_experiment(name_or_path: str | Path) -> Experiment:
    """Load and validate an experiment by name (``fig7``) or path; errors are one-line
    :class:`ParamsError` naming the file and the key."""
    path = _resolve(name_or_path)
    # validates the parameter groups, the inheritance chain and the trajectories
    params = load_params(path, experiment_tables=False)
    return experiment_from_tables(path, read_toml(path), params)


def experiment_from_tables(path: Path, data: Mapping[str, Any], params: Params) -> Experiment:
    """The :class:`Experiment` of a file's ``[experiment]`` and ``[[runs]]`` tables (``data``,
    the file's own TOML) on its validated ``params``; one-line :class:`ParamsError` naming the
    file and the key on any mistake (``repro params FILE`` runs these checks too)."""
    from repro.trajectories import TRAJECTORY_NAMES

    where = str(path)
    exp = data.get("experiment")
    if not isinstance(exp, dict):
        raise ParamsError(f"{where}: experiment: missing [experiment] table")
    for key in exp:
        if key not in _EXPERIMENT_KEYS:
            raise ParamsError(f"{where}: experiment.{key}: unknown key (known: "
                              f"{', '.join(sorted(_EXPERIMENT_KEYS))})")
    figure = exp.get("figure", 0)
    if isinstance(figure, bool) or not isinstance(figure, int) or not 0 <= figure <= 99:
        raise ParamsError(f"{where}: experiment.figure: expected an integer 0 .. 99")
    title = exp.get("title", path.stem)
    if not isinstance(title, str):
        raise ParamsError(f"{where}: experiment.title: expected a string")
    default_traj = exp.get("trajectory", "T1-fast")
    if default_traj not in TRAJECTORY_NAMES:
        raise ParamsError(f"{where}: experiment.trajectory: unknown trajectory "
                          f"{default_traj!r} (known: {', '.join(TRAJECTORY_NAMES)})")
    duration = _number_with_unit(exp.get("duration"), "s", f"{where}: experiment.duration")
    if duration > MAX_DURATION:
        raise ParamsError(f"{where}: experiment.duration: {duration:g} s is beyond the "
                          f"{MAX_DURATION:g} s a run may simulate (repro.params.MAX_DURATION)")
    runs_data = data.get("runs")
    if not isinstance(runs_data, list) or not runs_data:
        raise ParamsError(f"{where}: runs: expected at least one [[runs]] table")
    runs = []
    for i, r in enumerate(runs_data):
        at = f"{where}: runs[{i}]"
        if not isinstance(r, dict):
            raise ParamsError(f"{at}: expected a table")
        for key in r:
            if key not in _RUN_KEYS:
                raise ParamsError(f"{at}.{key}: unknown key (known: "
                                  f"{', '.join(sorted(_RUN_KEYS))})")
        label = r.get("label")
        if not isinstance(label, str) or not label.strip():
            raise ParamsError(f"{at}.label: missing (a non-empty string)")
        damper = r.get("damper", "none")
        if damper not in DAMPER_NAMES:
            raise ParamsError(f"{at}.damper: unknown controller {damper!r} "
                              f"(known: {', '.join(DAMPER_NAMES)})")
        traj = r.get("trajectory", default_traj)
        if traj not in TRAJECTORY_NAMES:
            raise ParamsError(f"{at}.trajectory: unknown trajectory {traj!r} "
                              f"(known: {', '.join(TRAJECTORY_NAMES)})")
        gains = []
        for key in ("kdp", "kdv"):
            v = r.get(key, 0.0)
            if (isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v)
                    or v < 0):
                raise ParamsError(f"{at}.{key}: expected a finite number >= 0, got {v!r}")
            gains.append(float(v))
        seed = r.get("seed", params.sensors.seed)
        if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
            raise ParamsError(f"{at}.seed: expected an integer 0 .. {MAX_SEED} (numpy's seed "
                              f"range)")
        source = r.get("source", where)
        if not isinstance(source, str):
            raise ParamsError(f"{at}.source: expected a string")
        runs.append(RunSpec(label=label, damper=damper, kdp=gains[0], kdv=gains[1],
                            trajectory=traj, duration=duration, seed=seed, source=source))
    labels = [r.label for r in runs]
    if len(set(labels)) != len(labels):
        dup = next(x for x in labels if labels.count(x) > 1)
        raise ParamsError(f"{where}: runs: labels must be unique ({dup!r} repeats)")
    return Experiment(name=path.stem, path=path, figure=figure, title=str(title),
                      params=params, runs=tuple(runs))


def _number_with_unit(entry: Any, unit: str, at: str) -> float:
    if isinstance(entry, dict):
        if entry.get("unit", unit) != unit:
            raise ParamsError(f"{at}: unit {entry.get('unit')!r} is not {unit!r}")
        if not isinstance(entry.get("source", ""), str) or not entry.get("source"):
            raise ParamsError(f"{at}: needs a source")
        entry = entry.get("value")
    if isinstance(entry, bool) or not isinstance(entry, int | float):
        raise ParamsError(f"{at}: expected a positive number of {unit}, got {entry!r:.40}")
    try:
        value = float(entry)
    except OverflowError:  # an integer beyond any float
        value = math.inf
    if not (math.isfinite(value) and value > 0):
        raise ParamsError(f"{at}: expected a finite positive number of {unit}")
    return value


# --------------------------------------------------------------------------------------------
# One run


def run_config(experiment: Experiment, run: RunSpec) -> dict[str, Any]:
    """The plain-dict configuration of a run: everything :func:`execute_run` needs, and what
    the store hashes (the resolved parameters with the run's gains and seed)."""
    from repro.trajectories import make_trajectory

    params = experiment.params.replace(**{"damper.kdp": run.kdp, "damper.kdv": run.kdv,
                                          "sensors.seed": run.seed})
    motion = make_trajectory(params, run.trajectory)
    return {"params": params.to_dict(),
            "run": {"label": run.label, "damper": run.damper, "kdp": run.kdp, "kdv": run.kdv,
                    "trajectory": run.trajectory, "duration": run.duration, "seed": run.seed,
                    "motion_time": float(motion.motion_time)}}


@dataclass
class RunOutcome:
    columns: dict[str, np.ndarray]
    status: str
    reason: str
    wall_time: float


def execute_run(config: Mapping[str, Any]) -> RunOutcome:
    """Simulate one run from its plain-dict config (builds everything itself: safe in a worker
    process). A run that raises is returned as status "failed" with the reason."""
    start = time.perf_counter()
    try:
        result = _simulate_config(config)
    except Exception as e:  # noqa: BLE001 - a failed point is recorded, the rest go on
        return RunOutcome({"t": np.zeros(0)}, "failed", f"{type(e).__name__}: {e}",
                          time.perf_counter() - start)
    columns = result_columns(result)
    return RunOutcome(columns, result.status, result.reason, time.perf_counter() - start)


def _simulate_config(config: Mapping[str, Any]):  # noqa: ANN202 - ClosedLoopResult
    from repro.control.factory import make_damper
    from repro.simulate import simulate
    from repro.trajectories import make_trajectory

    params = load_params_from_dict(config["params"])
    run = config["run"]
    motion = make_trajectory(params, run["trajectory"])
    return simulate(params, motion, run["duration"], damper=make_damper(params, run["damper"]))


def result_columns(result: Any) -> dict[str, np.ndarray]:
    """The store's columns (``repro.store.SIGNALS``) of a closed-loop result."""
    from repro.endpoint import desired_end_effector_world, end_effector_world
    from repro.plant import build_tree

    p = result.params
    cols: dict[str, np.ndarray] = {"t": result.t}

    def add(prefix: str, values: np.ndarray, names: tuple[str, ...] | None = None) -> None:
        for i in range(values.shape[1]):
            cols[names[i] if names else f"{prefix}{i + 1}"] = values[:, i]

    add("theta", result.theta)
    add("theta_dot", result.theta_dot)
    add("theta_des", result.theta_des)
    add("theta_dot_des", result.theta_dot_des)
    add("u_c", result.u_c)
    add("u_d", result.u_d)
    add("u", result.u)
    add("", result.delta, ("gamma", "alpha", "beta"))
    add("", result.delta_dot, ("gamma_dot", "alpha_dot", "beta_dot"))
    add("m", result.m)
    add("m_dot", result.m_dot)
    add("", result.delta_hat, ("gamma_hat", "alpha_hat", "beta_hat"))
    add("", result.delta_dot_hat, ("gamma_dot_hat", "alpha_dot_hat", "beta_dot_hat"))
    tree = build_tree(p)
    add("", end_effector_world(p, result.delta, result.theta, tree=tree).reshape(-1, 3),
        ("x_ee", "y_ee", "z_ee"))
    add("", desired_end_effector_world(p, result.theta_des).reshape(-1, 3),
        ("x_ee_des", "y_ee_des", "z_ee_des"))
    add("", end_effector_world(p, result.delta_hat, result.theta, tree=tree).reshape(-1, 3),
        ("x_ee_hat", "y_ee_hat", "z_ee_hat"))
    if "nn_weight_norm" in result.damper_state:
        cols["nn_weight_norm"] = result.damper_state["nn_weight_norm"]
    return cols


# --------------------------------------------------------------------------------------------
# Many runs

Progress = Callable[[int, int, str], None]


def run_configs(configs: Mapping[str, Mapping[str, Any]], store: RunStore, jobs: int = 1,
                force: bool = False, progress: Progress | None = None) -> dict[str, StoredRun]:
    """Ensure every config (by label) is stored; compute the missing ones (all with ``force``)
    on ``jobs`` processes. Returns the stored runs by label."""
    out: dict[str, StoredRun] = {}
    todo: dict[str, Mapping[str, Any]] = {}
    for label, config in configs.items():
        hit = None if force else store.get(config)
        if hit is not None:
            out[label] = hit
        else:
            todo[label] = config
    # identical configs under two labels are computed once
    unique: dict[str, list[str]] = {}
    for label, config in todo.items():
        unique.setdefault(store.key_for(config), []).append(label)
    total, done = len(unique), 0

    def finish(labels: list[str], outcome: RunOutcome) -> None:
        nonlocal done
        config = todo[labels[0]]
        store.put(config, outcome.columns, status=outcome.status, reason=outcome.reason,
                  wall_time=outcome.wall_time, label=labels[0])
        stored = store.get(config)
        assert stored is not None
        for label in labels:
            out[label] = stored
        done += 1
        if progress:
            progress(done, total, f"{labels[0]}: {outcome.status}")

    if jobs <= 1 or total <= 1:
        for labels in unique.values():
            finish(labels, execute_run(todo[labels[0]]))
    else:
        # spawn: each worker imports and builds its own Exudyn system
        with ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("spawn")) as pool:
            futures = {pool.submit(execute_run, dict(todo[labels[0]])): labels
                       for labels in unique.values()}
            for future in as_completed(futures):
                finish(futures[future], future.result())
    return out


def experiment_configs(experiment: Experiment) -> dict[str, dict[str, Any]]:
    return {r.label: run_config(experiment, r) for r in experiment.runs}


def run_experiment(experiment: Experiment, store: RunStore | None = None, jobs: int = 1,
                   force: bool = False, progress: Progress | None = None) -> dict[str, StoredRun]:
    """Run what is missing of an experiment; returns its stored runs by label."""
    store = store if store is not None else RunStore()
    return run_configs(experiment_configs(experiment), store, jobs=jobs, force=force,
                       progress=progress)


def experiment_runs(experiment: Experiment, store: RunStore) -> dict[str, StoredRun]:
    """The stored runs (data and metadata) of an experiment, by label (raises if missing)."""
    out = {}
    for label, config in experiment_configs(experiment).items():
        stored = store.get(config)
        if stored is None:
            raise LookupError(f"{experiment.name}: run {label!r} is not stored; run "
                              f"'repro run {experiment.name}' first")
        out[label] = stored
    return out


def experiment_frames(experiment: Experiment, store: RunStore) -> dict[str, pd.DataFrame]:
    """The stored data of every run of an experiment (raises if a run is missing)."""
    return {label: stored.frame() for label, stored in experiment_runs(experiment, store).items()}


def default_store(root: str | Path = "data") -> RunStore:
    return RunStore(root)
